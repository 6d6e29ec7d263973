"""Benchmark of the posture IK against scipy.optimize.least_squares with a finite-difference Jacobian.

Both solve the same problems in the same run: the same weighted residual (targets and placement weighted
1/sqrt(eps) against the stance tier), the same variables (free-flyer tangent, joint angles, free segment
factors), the same bounds and the same first guess. pedcert uses exact Pinocchio Jacobians and its own
bounded Levenberg-Marquardt; the peer uses ``least_squares(method="trf", jac="2-point")``.

Run: ``.venv/bin/python benchmarks/bench_posture.py [--repeat 3] [--peer-max-nfev 60]``. The peer gets an
iteration budget (it needs about 4700 iterations, some 150 s per row, to converge on this problem); rows
where it stops outside tolerance are flagged. Goal: at most 20 ms per row, all 14 rows
in under 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from pedcert.posture import SCALE_GROUPS, Pedestrian, posture_table, solve_posture
from pedcert.posture.levenberg_marquardt import CONSTRAINT_EPS
from pedcert.posture.residuals import PostureProblem
from pedcert.posture.result import PostureResult
from pedcert.posture.solver import SolverOptions, _initial_guess


def peer_solve(pedestrian: Pedestrian, targets, max_nfev: int) -> tuple[float, PostureResult, int]:
    """Solve with scipy least_squares (trf, 2-point finite differences); return (seconds, result, nfev)."""
    start = time.perf_counter()
    options = SolverOptions()
    problem = PostureProblem(pedestrian, targets, tuple(SCALE_GROUPS), options.regularization)
    q0 = _initial_guess(pedestrian, targets, pedestrian.neutral())
    nv, nc = problem.nv, problem.n_constraints
    weights = np.ones(len(problem.evaluate(q0, np.ones(len(SCALE_GROUPS)), jacobian=False)[0]))
    weights[:nc] = 1.0 / np.sqrt(CONSTRAINT_EPS)
    lo_s, hi_s = options.scale_bounds

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return pin.integrate(problem.model, q0, x[:nv]), x[nv:]

    def fun(x: np.ndarray) -> np.ndarray:
        q, scales = unpack(x)
        return weights * problem.evaluate(q, scales, jacobian=False)[0]

    lower = np.concatenate(
        [np.full(6, -np.inf), problem.lower[6:] - q0[7:], np.full(len(SCALE_GROUPS), lo_s)]
    )
    upper = np.concatenate([np.full(6, np.inf), problem.upper[6:] - q0[7:], np.full(len(SCALE_GROUPS), hi_s)])
    x0 = np.concatenate([np.zeros(nv), np.ones(len(SCALE_GROUPS))])
    x0 = np.clip(x0, lower + 1e-12, upper - 1e-12)
    solution = least_squares(fun, x0, bounds=(lower, upper), jac="2-point", method="trf", max_nfev=max_nfev)
    q, scales = unpack(solution.x)
    solved = pedestrian.with_scale_factors(dict(zip(SCALE_GROUPS, scales.tolist(), strict=True)))
    elapsed = time.perf_counter() - start
    return elapsed, PostureResult.build(targets, solved, q, iterations=solution.nfev), solution.nfev


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--repeat", type=int, default=3, help="timed repeats per row (median reported, and the minimum)"
    )
    parser.add_argument(
        "--peer-max-nfev",
        type=int,
        default=60,
        help="iteration budget of the peer (it needs thousands to converge: about 150 s per row)",
    )
    args = parser.parse_args()
    pedestrian = Pedestrian.load()
    rows = posture_table()
    solve_posture(rows[0], pedestrian)  # warm-up (imports, caches)
    print(
        f"{'row':<18} {'pedcert ms':>10} {'min ms':>7} {'iter':>5} {'worst mm/deg':>14}   "
        f"{'scipy ms':>9} {'nfev':>6} {'worst mm/deg':>14} {'ratio':>6}"
    )
    ours_total, peer_total = [], []
    for row in rows:
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            ours = solve_posture(row, pedestrian)
            times.append(time.perf_counter() - start)
        t_ours = statistics.median(times)
        t_peer, peer, nfev = peer_solve(pedestrian, row, args.peer_max_nfev)
        ours_total.append(t_ours)
        peer_total.append(t_peer)
        print(
            f"{row.label:<18} {t_ours * 1000:>10.1f} {min(times) * 1000:>7.1f} {ours.iterations:>5d} "
            f"{ours.worst_length_mm:>7.3f}/{ours.worst_angle_deg:<6.3f}   {t_peer * 1000:>9.1f} {nfev:>6d} "
            f"{peer.worst_length_mm:>7.3f}/{peer.worst_angle_deg:<6.3f} {t_peer / t_ours:>6.1f}"
            f"{'' if peer.ok else '  (peer misses tolerance)'}"
        )
    total_ours, total_peer = sum(ours_total), sum(peer_total)
    print(
        f"median per row: pedcert {statistics.median(ours_total) * 1000:.1f} ms (goal <= 20 ms), "
        f"scipy {statistics.median(peer_total) * 1000:.1f} ms"
    )
    print(
        f"all 14 rows: pedcert {total_ours:.3f} s (goal < 0.5 s), scipy {total_peer:.3f} s; "
        f"ratio scipy/pedcert = {total_peer / total_ours:.1f}"
    )


if __name__ == "__main__":
    main()
