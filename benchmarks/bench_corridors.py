"""Benchmark: GV foam fits of all five regions, pedcert (CasADi + IPOPT) against a named peer, same run.

Peer: ``scipy.optimize.least_squares`` (trust-region reflective, bounds) with a 2-point finite-difference
Jacobian on the same problem: the same layer model (pedcert's generated numpy code), the same data, the same
starts (the cvxpy pre-fit and its deterministic restarts, with the same policy: no restart once a
converged start lies inside the corridor), and the same cost

    J(x) = sum_i w_i r_i(x)^2 + W sum_i w_i v_i(x)^2 + rho |x - x_prefit|^2,

where r_i is the scaled distance to the median and v_i the scaled distance outside the corridor (the optimal
slack of pedcert's soft constraints). E1 < E2 is kept by the peer through E2 = E1 + gap, gap >= 0.02.

Targets: the synthetic demo fleet for spoiler, bumper, bonnet leading edge and bonnet (CL and BC together);
the grill has no load case in the procedure, so its target is the noise-free response of its published set
on the bumper_CL impactor test (a recovery fit). Run: ``python benchmarks/bench_corridors.py``.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from pedcert.corridors import (
    REGION_LOAD_CASES,
    REGIONS,
    ForceDeflectionCurve,
    build_corridors,
    demo_fleet_curves,
    fit_region,
    layer_force,
    published_parameters,
)
from pedcert.corridors.fit import (
    BOUNDS,
    FREE_PARAMETERS,
    MIN_STRAIN_GAP,
    REGULARIZATION,
    SLACK_WEIGHT,
    _from_variables,
    _to_variables,
    start_sets,
)
from pedcert.corridors.fit_result import CORRIDOR_TOLERANCE, _points

E1, E2 = FREE_PARAMETERS.index("e1"), FREE_PARAMETERS.index("e2")


def grill_corridors():
    params = published_parameters("grill")
    d = np.append(np.arange(0.0, 0.07, 0.5e-3), 0.07)
    back = 0.07 - 0.25e-3 * np.arange(1, 41)
    force = np.concatenate([layer_force(params, d, d), layer_force(params, back, 0.07)])
    curves = [ForceDeflectionCurve(n, "bumper_CL", np.concatenate([d, back]), force) for n in "abc"]
    return build_corridors(curves)


class Cost:
    """The fit cost J(x) as residuals for least_squares, with pedcert's data and weights."""

    def __init__(self, corridors, template, reference):
        blocks = [(_points(c), max(c.peak_median_force, 1.0)) for c in corridors]
        self.d = np.concatenate([b[0][0] for b in blocks])
        self.d_max = np.concatenate([b[0][1] for b in blocks])
        self.median, self.lower, self.upper = (np.concatenate([b[0][k] for b in blocks]) for k in (2, 3, 4))
        self.scale = np.concatenate([np.full(b[0][0].size, b[1]) for b in blocks])
        self.weight = np.full(self.d.size, 1.0 / self.d.size)
        self.template, self.reference = template, reference

    def residuals(self, x):
        force = layer_force(_from_variables(x, self.template), self.d, self.d_max)
        r = (force - self.median) / self.scale
        v = np.maximum(np.maximum(force - self.upper, self.lower - force) / self.scale, 0.0)
        return np.concatenate(
            [
                np.sqrt(self.weight) * r,
                np.sqrt(SLACK_WEIGHT * self.weight) * v,
                np.sqrt(REGULARIZATION) * (x - self.reference),
            ]
        )

    def excess(self, x):
        """Largest scaled excess of the model over the corridor [-] (0 inside)."""
        force = layer_force(_from_variables(x, self.template), self.d, self.d_max)
        return float(np.max(np.maximum(force - self.upper, self.lower - force) / self.scale))

    def __call__(self, x):
        return float(np.sum(self.residuals(x) ** 2))


def peer_fit(corridors, template, starts):
    cost = Cost(corridors, template, _to_variables(starts[0]))

    def to_x(z):  # z = x with e2 replaced by the gap e2 - e1
        x = z.copy()
        x[E2] = z[E1] + z[E2]
        return x

    low = np.array(
        [
            np.log(BOUNDS[n][0]) if n in ("t1", "t2", "t3", "thickness") else BOUNDS[n][0]
            for n in FREE_PARAMETERS
        ]
    )
    high = np.array(
        [
            np.log(BOUNDS[n][1]) if n in ("t1", "t2", "t3", "thickness") else BOUNDS[n][1]
            for n in FREE_PARAMETERS
        ]
    )
    low[E2], high[E2] = MIN_STRAIN_GAP, BOUNDS["e2"][1] - BOUNDS["e1"][0]
    best = None
    for start in starts:
        z0 = _to_variables(start)
        z0[E2] = max(z0[E2] - z0[E1], MIN_STRAIN_GAP)
        z0 = np.clip(z0, low + 1e-9, high - 1e-9)
        solution = least_squares(
            lambda z: cost.residuals(to_x(z)),
            z0,
            jac="2-point",
            bounds=(low, high),
            x_scale="jac",
            max_nfev=2000,
        )
        value = cost(to_x(solution.x))
        if best is None or value < best[0]:
            best = (value, to_x(solution.x), solution.nfev)
            if solution.status > 0 and cost.excess(best[1]) <= CORRIDOR_TOLERANCE:
                break  # the same restart policy as fit_region: none once a converged start is inside
    return best, cost


def main() -> int:
    demo = build_corridors(demo_fleet_curves())
    targets = {
        region: [demo[c] for c in REGION_LOAD_CASES[region]]
        for region in REGIONS
        if REGION_LOAD_CASES[region]
    }
    targets["grill"] = list(grill_corridors().values())
    targets = {region: targets[region] for region in REGIONS}
    start = time.perf_counter()
    for region, corridors in targets.items():  # build and cache each problem's NLP (one-time cost)
        fit_region(region, corridors, restarts=0, identifiability=False)
    print(f"one-time NLP construction (all problem sizes): {time.perf_counter() - start:.2f} s")
    print(
        f"{'region':22}{'pedcert s':>10}{'peer s':>9}{'time ratio':>11}{'cost':>12}{'peer cost':>12}"
        f"{'cost ratio':>11}{'RMS/peak':>9}{'inside':>8}"
    )
    total_ours = total_peer = 0.0
    for region, corridors in targets.items():
        template = published_parameters(region)
        t0 = time.perf_counter()
        # The peer solves the free least-squares fit, so pedcert's fit is timed without the identifiability
        # assessment and refit (timed separately below): the same problem on both sides.
        ours = fit_region(region, corridors, identifiability=False)
        t_ours = time.perf_counter() - t0
        t0 = time.perf_counter()
        starts = start_sets(corridors, replace(template), 2)
        (peer_cost, _, _), cost = peer_fit(corridors, template, starts)
        t_peer = time.perf_counter() - t0
        our_cost = cost(_to_variables(ours.parameters))
        total_ours += t_ours
        total_peer += t_peer
        print(
            f"{region:22}{t_ours:>10.3f}{t_peer:>9.3f}{t_peer / t_ours:>10.1f}x{our_cost:>12.4e}"
            f"{peer_cost:>12.4e}{our_cost / peer_cost:>11.4f}{ours.rms_relative:>9.2%}"
            f"{ours.inside_fraction:>8.0%}"
        )
    print(f"{'all five regions':22}{total_ours:>10.3f}{total_peer:>9.3f}{total_peer / total_ours:>10.1f}x")
    t0 = time.perf_counter()
    for region, corridors in targets.items():
        fit_region(region, corridors)
    print(f"with the identifiability assessment and refit (the default): {time.perf_counter() - t0:.3f} s")
    print(
        "time ratio = peer / pedcert (higher is better); cost ratio = pedcert / peer (<= 1: pedcert as good)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
