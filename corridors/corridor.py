"""Stiffness corridors: per load case, the median and the min/max band of many vehicles' curves.

Policy (procedure section 1): each curve is split at its maximum deflection into a loading and an unloading
branch, and both are resampled by linear interpolation on a grid of multiples of ``step`` (2.5 mm by
default). A vehicle covers a grid point only inside its own branch's deflection range (no extrapolation): a
vehicle whose curve ends earlier stops counting. At every grid point the median, the minimum and the maximum
are taken over the covering vehicles (with, on the unloading branch, the median of their maximum
deflections: where they turned); grid points covered by fewer than ``min_count`` vehicles (default: half
of the vehicles, rounded up, at least 1) are left out, so the corridor ends where too few vehicles remain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pedcert.arrays import read_only
from pedcert.atomic import atomic_write
from pedcert.corridors.curves import ForceDeflectionCurve, _cell, _number, _rows
from pedcert.corridors.errors import CorridorInputError
from pedcert.corridors.parameters import LOAD_CASES

__all__ = [
    "DEFAULT_STEP",
    "Band",
    "Containment",
    "Corridor",
    "build_corridor",
    "build_corridors",
    "read_corridors_csv",
    "write_corridors_csv",
]

#: Deflection step of the resampling grid [m] (procedure: 2.5 mm).
DEFAULT_STEP = 2.5e-3


@dataclass(frozen=True)
class Band:
    """One branch of a corridor on its grid; every array is read-only and of one length.

    Attributes
    ----------
    deflection
        Grid deflections [m], increasing.
    median, lower, upper
        Median, minimum and maximum force of the covering vehicles [N].
    count
        Number of vehicles covering each grid point [-].
    turn
        Median maximum deflection of the covering vehicles [m]: where they turned from loading to
        unloading (on the loading branch, the grid deflection itself). A model is compared with an
        unloading point by unloading it from there.
    """

    deflection: np.ndarray
    median: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    count: np.ndarray
    turn: np.ndarray

    def __post_init__(self) -> None:
        names = ("deflection", "median", "lower", "upper", "count", "turn")
        for name in names:
            object.__setattr__(self, name, read_only(getattr(self, name)))
        shapes = {getattr(self, n).shape for n in names}
        if len(shapes) != 1:
            raise CorridorInputError("band arrays differ in length", value=shapes, fix="give one value each")


@dataclass(frozen=True)
class Containment:
    """How well a curve stays inside a corridor.

    Attributes
    ----------
    fraction
        Fraction of the corridor's grid points the curve covers that lie inside the band [-].
    worst_violation
        Largest distance outside the band [N] (0 when inside everywhere).
    points
        Number of grid points compared.
    """

    fraction: float
    worst_violation: float
    points: int


@dataclass(frozen=True)
class Corridor:
    """Median and min/max corridor of one load case.

    Attributes
    ----------
    load_case
        One of :data:`pedcert.corridors.LOAD_CASES`.
    loading, unloading
        The two branches on the resampling grid.
    step
        Grid step [m].
    min_count
        Minimum number of covering vehicles of a grid point [-].
    max_deflection
        Median of the vehicles' maximum deflections [m], where the GV model turns to unloading in a fit.
    vehicles
        Names of the vehicles, sorted.
    """

    load_case: str
    loading: Band
    unloading: Band
    step: float
    min_count: int
    max_deflection: float
    vehicles: tuple[str, ...]

    @property
    def peak_median_force(self) -> float:
        """Largest median force of the loading branch [N]."""
        return float(self.loading.median.max())

    def contains(self, curve: ForceDeflectionCurve) -> Containment:
        """Compare ``curve`` with the corridor on the grid points both cover (loading and unloading)."""
        inside, violation, points = 0, 0.0, 0
        for band, (d, f) in zip((self.loading, self.unloading), curve.split(), strict=True):
            order = np.argsort(d)
            d, f = d[order], f[order]
            covered = (band.deflection >= d[0]) & (band.deflection <= d[-1])
            if not np.any(covered):
                continue
            values = np.interp(band.deflection[covered], d, f)
            excess = np.maximum(values - band.upper[covered], band.lower[covered] - values)
            inside += int(np.sum(excess <= 1e-9 * (1.0 + np.abs(values))))
            violation = max(violation, float(np.max(excess, initial=0.0)))
            points += int(covered.sum())
        if points == 0:
            raise CorridorInputError(
                f"curve of {curve.vehicle!r} covers no grid point of the {self.load_case} corridor",
                value=curve.max_deflection,
                fix="compare curves of the same load case and deflection range",
            )
        return Containment(fraction=inside / points, worst_violation=max(violation, 0.0), points=points)


def _grid_values(
    branches: Sequence[tuple[np.ndarray, np.ndarray]], step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Resample branches on multiples of ``step``: (grid [m], values [vehicles x grid] with NaN outside)."""
    top = max(float(d.max()) for d, _ in branches)
    grid = np.arange(0, math.floor(top / step + 1e-9) + 1) * step
    values = np.full((len(branches), grid.size), np.nan)
    for i, (d, f) in enumerate(branches):
        order = np.argsort(d, kind="stable")
        d, f = d[order], f[order]
        covered = (grid >= d[0] - 1e-12) & (grid <= d[-1] + 1e-12)
        values[i, covered] = np.interp(grid[covered], d, f)
    return grid, values


def _band(
    branches: Sequence[tuple[np.ndarray, np.ndarray]], step: float, min_count: int, loading: bool
) -> Band:
    grid, values = _grid_values(branches, step)
    count = np.sum(np.isfinite(values), axis=0)
    keep = count >= min_count
    if not np.any(keep):
        return Band(*(np.empty(0) for _ in range(6)))
    kept = values[:, keep]
    if loading:
        turn = grid[keep]
    else:
        turns = np.array([float(d.max()) for d, _ in branches])[:, None]
        turn = np.nanmedian(np.where(np.isfinite(kept), turns, np.nan), axis=0)
    return Band(
        deflection=grid[keep],
        median=np.nanmedian(kept, axis=0),
        lower=np.nanmin(kept, axis=0),
        upper=np.nanmax(kept, axis=0),
        count=count[keep].astype(float),
        turn=turn,
    )


def build_corridor(
    curves: Sequence[ForceDeflectionCurve], step: float = DEFAULT_STEP, min_count: int | None = None
) -> Corridor:
    """Build the corridor of one load case from its vehicles' curves (see the module policy)."""
    if not curves:
        raise CorridorInputError("no curves for the corridor", value=0, fix="pass at least one curve")
    cases = sorted({c.load_case for c in curves})
    if len(cases) != 1:
        raise CorridorInputError(
            "curves of several load cases in one corridor", value=cases, fix="use build_corridors()"
        )
    if not (math.isfinite(step) and 1e-5 <= step <= 0.05):
        raise CorridorInputError(
            "grid step out of range [m]", value=step, fix="pass a step between 0.01 and 50 mm, e.g. 2.5e-3"
        )
    names = [c.vehicle for c in curves]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        first = next(c for c in curves if c.vehicle == duplicates[0])
        raise CorridorInputError(
            f"duplicate vehicle at {cases[0]}",
            value=duplicates,
            fix="give each vehicle once per load case",
            file=first.source or None,
        )
    if min_count is None:
        min_count = max(1, math.ceil(len(curves) / 2))
    if not 1 <= min_count <= len(curves):
        raise CorridorInputError(
            f"min_count must lie between 1 and the number of vehicles ({len(curves)})",
            value=min_count,
            fix="lower --min-count or add vehicles",
        )
    # Sort by vehicle so the result does not depend on the order the curves came in.
    ordered = sorted(curves, key=lambda c: c.vehicle)
    split = [c.split() for c in ordered]
    loading = _band([s[0] for s in split], step, min_count, loading=True)
    unloading = _band([s[1] for s in split], step, min_count, loading=False)
    if loading.deflection.size < 2:
        raise CorridorInputError(
            f"the {cases[0]} corridor has fewer than 2 loading grid points with {min_count} vehicles",
            value=loading.deflection.size,
            fix="use a smaller step or min_count, or longer curves",
        )
    return Corridor(
        load_case=cases[0],
        loading=loading,
        unloading=unloading,
        step=float(step),
        min_count=int(min_count),
        max_deflection=float(np.median([c.max_deflection for c in ordered])),
        vehicles=tuple(c.vehicle for c in ordered),
    )


def build_corridors(
    curves: Sequence[ForceDeflectionCurve], step: float = DEFAULT_STEP, min_count: int | None = None
) -> dict[str, Corridor]:
    """Build one corridor per load case present in ``curves``, in :data:`LOAD_CASES` order."""
    cases = [case for case in LOAD_CASES if any(c.load_case == case for c in curves)]
    return {
        case: build_corridor([c for c in curves if c.load_case == case], step, min_count) for case in cases
    }


_COLUMNS = (
    "load_case",
    "branch",
    "deflection_mm",
    "median_kN",
    "lower_kN",
    "upper_kN",
    "vehicles_count",
    "turn_mm",
)


def write_corridors_csv(path: str | Path, corridors: dict[str, Corridor], note: str = "") -> Path:
    """Write corridors as one long CSV table (mm, kN), atomically; ``note`` becomes a comment line."""
    lines = ["# pedcert stiffness corridors (median and min/max over vehicles); deflection mm, force kN"]
    if note:
        lines.append(f"# note: {note}")
    for case, c in corridors.items():
        lines.append(
            f"# corridor: {case} step_mm={c.step * 1e3:.6g} min_count={c.min_count} "
            f"max_deflection_mm={c.max_deflection * 1e3:.6g} vehicles={' '.join(c.vehicles)}"
        )
    lines.append(",".join(_COLUMNS))
    for case, c in corridors.items():
        for branch, band in (("loading", c.loading), ("unloading", c.unloading)):
            for i in range(band.deflection.size):
                lines.append(
                    f"{case},{branch},{band.deflection[i] * 1e3:.6g},{band.median[i] * 1e-3:.9g},"
                    f"{band.lower[i] * 1e-3:.9g},{band.upper[i] * 1e-3:.9g},{int(band.count[i])},"
                    f"{band.turn[i] * 1e3:.6g}"
                )
    with atomic_write(path) as stream:
        stream.write("\n".join(lines) + "\n")
    return Path(path)


def read_corridors_csv(path: str | Path) -> dict[str, Corridor]:
    """Read corridors written by :func:`write_corridors_csv` (``pedcert corridors build -o``)."""
    path = Path(path)
    header, rows, _ = _rows(path)
    missing = [c for c in _COLUMNS if c not in header]
    if missing:
        raise CorridorInputError(
            f"not a corridors file: missing column(s) {', '.join(missing)}",
            value=",".join(header),
            fix="write it with 'pedcert corridors build CURVES -o corridors.csv'",
            file=path,
        )
    meta: dict[str, dict[str, str]] = {}
    for text in path.read_text(encoding="utf-8").splitlines():
        if text.startswith("# corridor:"):
            case, *pairs = text.split(":", 1)[1].split()
            meta[case] = dict(p.split("=", 1) for p in pairs if "=" in p)
            meta[case]["vehicles"] = text.split("vehicles=", 1)[1] if "vehicles=" in text else ""
    index = {name: header.index(name) for name in _COLUMNS}
    data: dict[tuple[str, str], list[list[float]]] = {}
    for number, cells in rows:
        case, branch = cells[index["load_case"]], cells[index["branch"]]
        if case not in LOAD_CASES or branch not in ("loading", "unloading"):
            raise CorridorInputError(
                "unknown load case or branch",
                value=(case, branch),
                fix=f"load_case in {LOAD_CASES}, branch loading or unloading",
                file=path,
                line=number,
            )
        values = [_number(_cell(cells, index[n], n, path, number), n, path, number) for n in _COLUMNS[2:]]
        data.setdefault((case, branch), []).append(values)
    corridors = {}
    for case in LOAD_CASES:
        if (case, "loading") not in data:
            continue
        bands = []
        for branch in ("loading", "unloading"):
            table = np.array(data.get((case, branch), np.empty((0, 6))), dtype=float).reshape(-1, 6)
            bands.append(
                Band(
                    deflection=table[:, 0] * 1e-3,
                    median=table[:, 1] * 1e3,
                    lower=table[:, 2] * 1e3,
                    upper=table[:, 3] * 1e3,
                    count=table[:, 4],
                    turn=table[:, 5] * 1e-3,
                )
            )
        info = meta.get(case, {})
        corridors[case] = Corridor(
            load_case=case,
            loading=bands[0],
            unloading=bands[1],
            step=float(info.get("step_mm", DEFAULT_STEP * 1e3)) * 1e-3,
            min_count=int(info.get("min_count", 1)),
            max_deflection=float(info.get("max_deflection_mm", bands[0].deflection[-1] * 1e3)) * 1e-3,
            vehicles=tuple(info.get("vehicles", "").split()),
        )
    if not corridors:
        raise CorridorInputError("no corridor in the file", value=str(path), fix="check the file", file=path)
    return corridors
