"""Objective comparison of two models (procedure section 5): HCT, head position, trajectories, forces.

The two models may be two HBMs, one HBM in two codes, or pedcert against a full-FE run. Each side is a
:class:`ModelResponse` (time histories in SI units, trajectories in the stationary-vehicle view), built from

- a pedcert run folder (:func:`load_response` on a folder with ``summary.json``),
- an FE result exported to CSV (:func:`read_response_csv`, schema below),
- an ISO-MME data set (:func:`read_response_isomme`: the channel mapping of :mod:`pedcert.impact.isomme`;
  needs ``pyisomme``).

:func:`compare_responses` gives the HCT difference; the distance between the head positions at head impact,
absolute and as a percentage of the reference head's path length up to its head impact, flagged against the
15 % corridor SAE J2868 proposes; per-sensor trajectory distances; ISO/TS 18571 ratings (``objective-rating-
metrics``) of the sensor trajectories and of the total contact force. :func:`plot_overlays` draws both.

:func:`hct_from_time_histories` applies the procedure's HCT definition to any time histories: C is the first
increase of the bumper contact force; H the first increase of the resultant head acceleration that leads to
its maximum (head impact), or, where that is not clear, the first non-zero head-vehicle contact force. It is
the one implementation of :mod:`pedcert.impact.hct`, which ``simulate`` uses too (re-exported here with
:class:`HctEstimate`).

CSV schema of an imported response (one file per case; UTF-8; ``#`` lines before the header are metadata
``# key: value``, for example ``# model: THUMS v4.1`` and ``# code: LS-DYNA R13``)::

    time_ms | time_s                               required, strictly increasing
    <SENSOR>_<x|y|z>_<mm|m>                        sensor trajectories, stationary-vehicle view, e.g. HC_x_mm
    force_<region>_<kN|N>                          contact force per vehicle region, e.g. force_bumper_kN
    force_total_<kN|N>                             optional; default: the sum of the region forces
    force_head_<kN|N>                              head-vehicle contact force (not added to the total)
    head_acc_<g|m_s2>  or  head_a<x|y|z>_<g|m_s2>  resultant or components of the head acceleration

Sensor names are those of :mod:`pedcert.posture` (HC, C1, C7, T12, AC, KR, KL, MR, ML, ...). Every sensor
needs at least x and z. Only sensors present in both responses are compared.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pedcert.impact.errors import ComparisonInputError
from pedcert.impact.hct import HctEstimate, check_signal, hct_from_time_histories

__all__ = [
    "ISO_SAMPLE_TIME",
    "SAE_J2868_CORRIDOR",
    "ComparisonInputError",
    "HctEstimate",
    "Iso18571Rating",
    "ModelComparison",
    "ModelResponse",
    "compare_responses",
    "compare_sources",
    "comparison_table",
    "hct_from_time_histories",
    "head_impact_distance",
    "iso18571_rating",
    "load_response",
    "open_source",
    "path_length",
    "plot_overlays",
    "read_response_csv",
    "read_response_isomme",
    "shift_time",
    "trajectory_distances",
    "write_response_csv",
]

#: SAE J2868: the head position at head impact should lie within 15 % of the head path length.
SAE_J2868_CORRIDOR = 0.15
#: ISO/TS 18571 rates signals sampled at 10 kHz [s].
ISO_SAMPLE_TIME = 1e-4
G0 = 9.80665  # standard gravity [m/s^2]


# ----------------------------------------------------------------------------------------------------------
# Responses and their import
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModelResponse:
    """One model's time histories, SI units, trajectories in the stationary-vehicle view.

    Attributes
    ----------
    name : str
        Label of the model in tables and plots (``"pedcert"``, ``"THUMS LS-DYNA"``).
    time : np.ndarray (n,)
        Sample times [s], from the start of the impact.
    trajectories : Mapping[str, np.ndarray]
        Sensor name -> positions (n, 3) [m], x along the driving direction with the vehicle's x-displacement
        subtracted, y left, z up; a component the source does not give is NaN (y of a side-view export).
    forces : Mapping[str, np.ndarray]
        Contact force (n,) [N] per vehicle region, with ``"total"`` (all regions; computed as their sum when
        not given). A ``"ground"`` entry (ground reaction) is kept but is not a vehicle region.
    head_contact_force : np.ndarray | None
        Head-vehicle contact force (n,) [N].
    head_acceleration : np.ndarray | None
        Resultant head acceleration (n,) [m/s^2].
    hct : HctEstimate | None
        The procedure's HCT; computed from the time histories when not given.
    metadata : Mapping[str, str]
        Where the response came from (file, model, code, ...).
    outline : np.ndarray | None
        Vehicle midsection (m, 2) (x, z) [m] in the same frame as the trajectories, for plots.
    """

    name: str
    time: np.ndarray
    trajectories: Mapping[str, np.ndarray]
    forces: Mapping[str, np.ndarray]
    head_contact_force: np.ndarray | None = None
    head_acceleration: np.ndarray | None = None
    hct: HctEstimate | None = None
    metadata: Mapping[str, str] = field(default_factory=dict)
    outline: np.ndarray | None = None

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float)
        n = time.size
        trajectories = {}
        for sensor, positions in self.trajectories.items():
            positions = np.asarray(positions, dtype=float)
            if positions.shape != (n, 3):
                raise ComparisonInputError(
                    f"{self.name}: trajectory of {sensor} has shape {positions.shape}, expected ({n}, 3)"
                )
            trajectories[sensor] = positions
        forces = {
            key: check_signal(f"{self.name}: force {key}", value, n) for key, value in self.forces.items()
        }
        regions = [f for key, f in forces.items() if key != "ground"]
        if "total" not in forces and regions:
            forces["total"] = np.sum(regions, axis=0)
        head_force = self.head_contact_force
        head_acc = self.head_acceleration
        head_force = None if head_force is None else check_signal("head contact force", head_force, n)
        head_acc = None if head_acc is None else check_signal("head acceleration", head_acc, n)
        for array in (time, *trajectories.values(), *forces.values(), head_force, head_acc):
            if array is not None:
                array.setflags(write=False)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "trajectories", trajectories)
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "head_contact_force", head_force)
        object.__setattr__(self, "head_acceleration", head_acc)
        object.__setattr__(self, "metadata", dict(self.metadata))
        if self.hct is None and "bumper" in forces and (head_force is not None or head_acc is not None):
            object.__setattr__(
                self, "hct", hct_from_time_histories(time, forces["bumper"], head_acc, head_force)
            )

    def head_position_at_impact(self) -> np.ndarray | None:
        """Head centre position at head impact H (3,) [m], None without head impact or HC trajectory."""
        if self.hct is None or self.hct.h_time is None or "HC" not in self.trajectories:
            return None
        return _interp_rows(self.time, self.trajectories["HC"], self.hct.h_time)


def load_response(folder: str | Path, name: str | None = None) -> ModelResponse:
    """Read a pedcert run folder (``ImpactResult.save``) as a :class:`ModelResponse`.

    The HCT is the run's own (C from the bumper force, H from the first head-vehicle contact force, the
    H from the head acceleration reported beside it), so a comparison shows what ``pedcert impact`` printed.
    """
    from pedcert.impact.result import load_run

    run = load_run(folder)
    hct = None
    if run.c_time is not None:
        hct = HctEstimate(
            run.c_time,
            run.h_time,
            run.hct,
            "head_contact_force" if run.h_time is not None else None,
            run.h_time_acceleration,
            run.h_time,
            "as reported by the pedcert run",
        )
    forces = {region: run.force(region) for region in run.regions}
    forces["total"] = run.total_force
    forces["ground"] = run.ground_force
    return ModelResponse(
        name or f"pedcert {run.vehicle} {run.speed * 3.6:g} km/h {run.posture}",
        run.time,
        {sensor: run.sensor(sensor) for sensor in run.sensors},
        forces,
        head_contact_force=run.head_force,
        head_acceleration=run.head_acceleration,
        hct=hct,
        metadata={"source": str(folder), "code": "pedcert", "posture": run.posture},
        outline=run.outline,
    )


def _interp_rows(time: np.ndarray, values: np.ndarray, at: float | np.ndarray) -> np.ndarray:
    at_array = np.atleast_1d(np.asarray(at, dtype=float))
    out = np.column_stack([np.interp(at_array, time, values[:, k]) for k in range(values.shape[1])])
    return out[0] if np.ndim(at) == 0 else out


_UNITS = {"mm": 1e-3, "m": 1.0, "ms": 1e-3, "s": 1.0, "kN": 1e3, "N": 1.0, "g": G0, "m_s2": 1.0}
_TIME = re.compile(r"^time_(ms|s)$")
_TRAJECTORY = re.compile(r"^([A-Za-z][A-Za-z0-9]*(?:_[RL])?)_([xyz])_(mm|m)$")
_FORCE = re.compile(r"^force_([a-z][a-z0-9_]*?)_(kN|N)$")
_HEAD_ACC = re.compile(r"^head_(acc|ax|ay|az)_(g|m_s2)$")
_SCHEMA_HELP = (
    "columns are time_ms (or time_s), <SENSOR>_<x|y|z>_<mm|m> (e.g. HC_x_mm), force_<region>_<kN|N> (e.g. "
    "force_bumper_kN, force_head_kN), head_acc_<g|m_s2> or head_a<x|y|z>_<g|m_s2>"
)


def read_response_csv(path: str | Path, name: str | None = None) -> ModelResponse:
    """Read an FE result exported to CSV (schema in the module docstring) into a :class:`ModelResponse`.

    Parameters
    ----------
    path : path
        The CSV file.
    name : str, optional
        Label of the model; default: the ``# model:`` metadata line, else the file name.

    Raises
    ------
    ComparisonInputError
        With the file, the line and the fix: unknown or repeated column, missing time column, a cell that is
        not a number, a short row, time not increasing, a sensor without x or z, fewer than 3 rows.
    """
    path = Path(path)
    if not path.is_file():
        raise ComparisonInputError(f"{path}: no such file: give the path of an exported CSV response")
    metadata: dict[str, str] = {"source": str(path)}
    try:
        with open(path, encoding="utf-8-sig", newline="") as stream:
            lines = stream.read().splitlines()
    except UnicodeDecodeError as error:
        raise ComparisonInputError(
            f"{path} is not UTF-8 text (byte {error.start}: {error.reason}): export the CSV as UTF-8"
        ) from None
    except OSError as error:
        raise ComparisonInputError(f"{path} cannot be read ({error.strerror}): check the path") from None
    line_no = 0
    while line_no < len(lines) and (not lines[line_no].strip() or lines[line_no].lstrip().startswith("#")):
        text = lines[line_no].lstrip().lstrip("#").strip()
        if ":" in text:
            key, value = text.split(":", 1)
            metadata[key.strip().lower()] = value.strip()
        line_no += 1
    if line_no == len(lines):
        raise ComparisonInputError(
            f"{path}: no header line found: the first non-# line must name the columns"
        )
    reader = csv.reader(lines[line_no:])
    header = [h.strip() for h in next(reader)]
    header_line = line_no + 1

    def fail(line: int, message: str) -> ComparisonInputError:
        return ComparisonInputError(f"{path}, line {line}: {message}")

    seen: set[str] = set()
    for column in header:
        if column in seen:
            raise fail(header_line, f"column {column!r} appears twice: remove or rename one of them")
        seen.add(column)
        if not (
            _TIME.match(column)
            or _TRAJECTORY.match(column)
            or _FORCE.match(column)
            or _HEAD_ACC.match(column)
        ):
            raise fail(header_line, f"column {column!r} is not recognised: {_SCHEMA_HELP}")
    time_columns = [c for c in header if _TIME.match(c)]
    if len(time_columns) != 1:
        raise fail(
            header_line,
            f"expected exactly one time column (time_ms or time_s), found {time_columns or 'none'}",
        )
    axes_of: dict[str, set[str]] = {}
    for c in header:
        if (match := _TRAJECTORY.match(c)) is not None:
            axes_of.setdefault(match.group(1), set()).add(match.group(2))
    for sensor, axes in axes_of.items():
        missing = [axis for axis in "xz" if axis not in axes]
        if missing:
            raise fail(
                header_line,
                f"sensor {sensor} has no {' or '.join(missing)} column: add {sensor}_{missing[0]}_mm "
                "(x and z are required, y is optional)",
            )

    rows: list[list[float]] = []
    for offset, row in enumerate(reader):
        line = header_line + 1 + offset
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise fail(line, f"{len(row)} cells, the header has {len(header)}: fill every column of this row")
        values = []
        for column, cell in zip(header, row, strict=True):
            try:
                value = float(cell)
            except ValueError:
                raise fail(line, f"{column} = {cell.strip()!r} is not a number: fix the cell") from None
            if not math.isfinite(value):
                raise fail(line, f"{column} = {cell.strip()!r} is not finite: repair or drop this row")
            values.append(value)
        if rows and values[header.index(time_columns[0])] <= rows[-1][header.index(time_columns[0])]:
            raise fail(
                line,
                f"{time_columns[0]} = {values[header.index(time_columns[0])]} does not increase "
                f"(previous row {rows[-1][header.index(time_columns[0])]}): sort the rows by time and drop "
                "repeated samples",
            )
        rows.append(values)
    if len(rows) < 3:
        raise ComparisonInputError(f"{path}: {len(rows)} data rows, need at least 3 samples")
    data = np.array(rows)
    column = {
        c: data[:, k] * _UNITS[c.rsplit("_", 1)[-1] if not c.endswith("m_s2") else "m_s2"]
        for k, c in enumerate(header)
    }

    time = column[time_columns[0]]
    components: dict[str, dict[str, np.ndarray]] = {}
    forces: dict[str, np.ndarray] = {}
    head_force = None
    acc_parts: dict[str, np.ndarray] = {}
    for c in header:
        if (match := _TRAJECTORY.match(c)) is not None:
            components.setdefault(match.group(1), {})[match.group(2)] = column[c]
        elif (match := _FORCE.match(c)) is not None:
            if match.group(1) == "head":
                head_force = column[c]
            else:
                forces[match.group(1)] = column[c]
        elif (match := _HEAD_ACC.match(c)) is not None:
            acc_parts[match.group(1)] = column[c]
    trajectories = {}
    for sensor, parts in components.items():
        nan = np.full(time.size, np.nan)
        trajectories[sensor] = np.column_stack([parts["x"], parts.get("y", nan), parts["z"]])
    head_acc = None
    if "acc" in acc_parts:
        head_acc = np.abs(acc_parts["acc"])
    elif acc_parts:
        if set(acc_parts) != {"ax", "ay", "az"}:
            raise fail(
                header_line,
                f"head acceleration components {sorted(acc_parts)} incomplete: give ax, ay "
                "and az, or the resultant head_acc_g",
            )
        head_acc = np.linalg.norm(np.column_stack([acc_parts[k] for k in ("ax", "ay", "az")]), axis=1)
    label = name or metadata.get("model") or path.stem
    return ModelResponse(label, time, trajectories, forces, head_force, head_acc, metadata=metadata)


def write_response_csv(response: ModelResponse, path: str | Path) -> Path:
    """Write a response in the CSV schema :func:`read_response_csv` reads (mm, ms, kN, g), atomically.

    Metadata become ``# key: value`` lines; a y component that is NaN throughout is left out.
    """
    from pedcert.atomic import atomic_write

    columns: list[tuple[str, np.ndarray]] = [("time_ms", 1e3 * response.time)]
    for sensor, p in response.trajectories.items():
        for k, axis in enumerate("xyz"):
            if np.all(np.isfinite(p[:, k])):
                columns.append((f"{sensor}_{axis}_mm", 1e3 * p[:, k]))
    for region, f in response.forces.items():
        columns.append((f"force_{region}_kN", 1e-3 * f))
    if response.head_contact_force is not None:
        columns.append(("force_head_kN", 1e-3 * response.head_contact_force))
    if response.head_acceleration is not None:
        columns.append(("head_acc_g", response.head_acceleration / G0))
    with atomic_write(path) as stream:
        stream.write(f"# model: {response.name}\n")
        for key, value in response.metadata.items():
            if key not in ("model", "source"):
                stream.write(f"# {key}: {value}\n")
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow([name for name, _ in columns])
        data = np.column_stack([values for _, values in columns])
        writer.writerows([[repr(float(v)) for v in row] for row in data])
    return Path(path)


# ----------------------------------------------------------------------------------------------------------
# Metrics on arrays
# ----------------------------------------------------------------------------------------------------------


def path_length(positions: Any) -> float:
    """Length of a polyline (n, d) [m]: the sum of its segment lengths (NaN components are ignored)."""
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2:
        raise ComparisonInputError(f"positions must have shape (n >= 2, d), got {p.shape}")
    columns = np.all(np.isfinite(p), axis=0)
    return float(np.sum(np.linalg.norm(np.diff(p[:, columns], axis=0), axis=1)))


def _common_axes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(a), axis=0) & np.all(np.isfinite(b), axis=0)


@dataclass(frozen=True)
class HeadImpactDistance:
    """Head position at head impact, comparison against the reference (SAE J2868 corridor).

    Attributes
    ----------
    distance : float
        Distance between the two head centre positions, each at its own head impact H [m].
    path_length : float
        The reference head's path length from t = 0 to its head impact [m].
    percent_of_path : float
        ``100 * distance / path_length`` [%].
    within_corridor : bool
        ``percent_of_path <= 100 * corridor``.
    axes : str
        The position components compared (``"xz"`` when a side view lacks y).
    """

    distance: float
    path_length: float
    percent_of_path: float
    within_corridor: bool
    axes: str


def head_impact_distance(
    reference: ModelResponse, other: ModelResponse, corridor: float = SAE_J2868_CORRIDOR
) -> HeadImpactDistance | None:
    """Distance of the head positions at head impact, absolute and as % of the reference head path length.

    Returns None when either response has no head impact or no head centre (HC) trajectory.
    """
    pa, pb = reference.head_position_at_impact(), other.head_position_at_impact()
    if pa is None or pb is None:
        return None
    axes = _common_axes(pa[None, :], pb[None, :])
    distance = float(np.linalg.norm(pa[axes] - pb[axes]))
    hc = reference.trajectories["HC"]
    t_h = reference.hct.h_time  # type: ignore[union-attr]
    up_to = reference.time <= t_h
    path = np.vstack([hc[up_to][:, axes], pa[axes][None, :]])
    length = path_length(path)
    percent = 100.0 * distance / length if length > 0 else math.inf
    return HeadImpactDistance(distance, length, percent, percent <= 100.0 * corridor, _axes_name(axes))


def _axes_name(mask: np.ndarray) -> str:
    return "".join(axis for axis, used in zip("xyz", mask, strict=True) if used)


def _common_grid(a: ModelResponse, b: ModelResponse, dt: float = ISO_SAMPLE_TIME) -> np.ndarray:
    start, end = max(a.time[0], b.time[0]), min(a.time[-1], b.time[-1])
    if end - start < 10 * dt:
        raise ComparisonInputError(
            f"{a.name} ({a.time[0]:.4f}-{a.time[-1]:.4f} s) and "
            f"{b.name} ({b.time[0]:.4f}-{b.time[-1]:.4f} s) "
            "overlap by less than 10 samples: compare responses over the same time window"
        )
    n = math.floor((end - start) / dt + 1e-9) + 1
    return start + dt * np.arange(n)


@dataclass(frozen=True)
class TrajectoryDistance:
    """Distance between two models' trajectories of one sensor on a common time grid [m].

    Attributes
    ----------
    sensor : str
        Sensor name.
    mean, rms, max : float
        Mean, root-mean-square and largest distance over the common time window [m].
    at_end : float
        Distance at the end of the common time window [m].
    axes : str
        The components compared.
    """

    sensor: str
    mean: float
    rms: float
    max: float
    at_end: float
    axes: str


def trajectory_distances(reference: ModelResponse, other: ModelResponse) -> tuple[TrajectoryDistance, ...]:
    """Per-sensor distances between the trajectories of the sensors both responses hold."""
    grid = _common_grid(reference, other)
    out = []
    for sensor in [s for s in reference.trajectories if s in other.trajectories]:
        a = _interp_rows(reference.time, reference.trajectories[sensor], grid)
        b = _interp_rows(other.time, other.trajectories[sensor], grid)
        axes = _common_axes(a, b)
        d = np.linalg.norm(a[:, axes] - b[:, axes], axis=1)
        out.append(
            TrajectoryDistance(
                sensor,
                float(d.mean()),
                float(np.sqrt(np.mean(d**2))),
                float(d.max()),
                float(d[-1]),
                _axes_name(axes),
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class Iso18571Rating:
    """ISO/TS 18571 ratings of one signal (0 = no correlation, 1 = identical).

    Attributes
    ----------
    signal : str
        What was rated (``"HC_x"``, ``"force_total"``).
    overall, corridor, phase, magnitude, slope : float
        The weighted overall rating and its four parts (weights 0.4, 0.2, 0.2, 0.2).
    grade : str
        ISO/TS 18571 grade: excellent (> 0.94), good (> 0.8), fair (> 0.58), poor.
    """

    signal: str
    overall: float
    corridor: float
    phase: float
    magnitude: float
    slope: float

    @property
    def grade(self) -> str:
        """The ISO/TS 18571 grade of the overall rating."""
        if self.overall > 0.94:
            return "excellent"
        if self.overall > 0.8:
            return "good"
        if self.overall > 0.58:
            return "fair"
        return "poor"


def iso18571_rating(time: Any, reference: Any, comparison: Any, signal: str = "signal") -> Iso18571Rating:
    """Rate ``comparison`` against ``reference`` by ISO/TS 18571 (``objective_rating_metrics``).

    Parameters
    ----------
    time : array (n,)
        Common sample times [s], uniformly spaced at 0.1 ms (10 kHz, as the standard requires).
    reference, comparison : array (n,)
        The two signals, same units.
    signal : str
        Name of the rated signal (for tables).

    Notes
    -----
    The first call in a process takes several seconds: the library's dynamic time warping is compiled by
    numba.
    """
    from objective_rating_metrics.rating import ISO18571

    t = np.asarray(time, dtype=float)
    ref = check_signal(f"reference {signal}", reference, t.size)
    cmp = check_signal(f"comparison {signal}", comparison, t.size)
    if t.size < 10 or not np.allclose(np.diff(t), ISO_SAMPLE_TIME, rtol=1e-6, atol=1e-9):
        raise ComparisonInputError(
            f"ISO/TS 18571 needs at least 10 samples 0.1 ms apart (10 kHz); {signal} has {t.size} samples "
            "resample onto a 0.1 ms grid first"
        )
    if np.ptp(ref) == 0:
        raise ComparisonInputError(f"reference {signal} is constant; ISO/TS 18571 cannot rate a flat signal")
    rating = ISO18571(np.column_stack([t, ref]), np.column_stack([t, cmp]), dt=ISO_SAMPLE_TIME)
    parts = [
        rating.corridor_rating(-1),
        rating.phase_rating(-1),
        rating.magnitude_rating(-1),
        rating.slope_rating(-1),
    ]
    corridor, phase, magnitude, slope = (float(p) for p in parts)
    overall = 0.4 * corridor + 0.2 * phase + 0.2 * magnitude + 0.2 * slope
    return Iso18571Rating(signal, overall, corridor, phase, magnitude, slope)


# ----------------------------------------------------------------------------------------------------------
# Comparison of two responses
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModelComparison:
    """Everything procedure section 5 compares between a reference and another model.

    Attributes
    ----------
    reference, other : str
        The two models' names.
    hct_reference, hct_other : float | None
        HCT of each [s].
    hct_difference : float | None
        ``hct_other - hct_reference`` [s].
    head : HeadImpactDistance | None
        Head positions at head impact.
    distances : tuple[TrajectoryDistance, ...]
        Per-sensor trajectory distances.
    ratings : tuple[Iso18571Rating, ...]
        ISO/TS 18571 ratings of the x and z trajectories and of the total contact force.
    sensors_only_in_one : tuple[str, ...]
        Sensors one response has and the other lacks (not compared).
    """

    reference: str
    other: str
    hct_reference: float | None
    hct_other: float | None
    hct_difference: float | None
    head: HeadImpactDistance | None
    distances: tuple[TrajectoryDistance, ...]
    ratings: tuple[Iso18571Rating, ...]
    sensors_only_in_one: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        """Return a JSON-able summary in edge units (ms, mm, %)."""

        def ms(value: float | None) -> float | None:
            return None if value is None else round(1e3 * value, 3)

        head = None
        if self.head is not None:
            head = {
                "distance_mm": round(1e3 * self.head.distance, 2),
                "head_path_length_mm": round(1e3 * self.head.path_length, 1),
                "percent_of_path": round(self.head.percent_of_path, 2),
                "within_sae_j2868_15_percent": self.head.within_corridor,
                "axes": self.head.axes,
            }
        return {
            "reference": self.reference,
            "other": self.other,
            "hct_reference_ms": ms(self.hct_reference),
            "hct_other_ms": ms(self.hct_other),
            "hct_difference_ms": ms(self.hct_difference),
            "head_position_at_impact": head,
            "trajectory_distances_mm": {
                d.sensor: {
                    "mean": round(1e3 * d.mean, 2),
                    "rms": round(1e3 * d.rms, 2),
                    "max": round(1e3 * d.max, 2),
                }
                for d in self.distances
            },
            "iso18571": {
                r.signal: {
                    "overall": round(r.overall, 3),
                    "grade": r.grade,
                    "corridor": round(r.corridor, 3),
                    "phase": round(r.phase, 3),
                    "magnitude": round(r.magnitude, 3),
                    "slope": round(r.slope, 3),
                }
                for r in self.ratings
            },
            "sensors_only_in_one": list(self.sensors_only_in_one),
        }

    def lines(self) -> list[str]:
        """Human-readable lines for the terminal."""
        s = self.summary()
        out = [f"{self.other} against {self.reference}:"]
        out.append(
            f"  HCT {s['hct_reference_ms']} ms (reference), {s['hct_other_ms']} ms; difference "
            f"{s['hct_difference_ms']} ms"
        )
        if s["head_position_at_impact"] is not None:
            head = s["head_position_at_impact"]
            flag = "within" if head["within_sae_j2868_15_percent"] else "OUTSIDE"
            out.append(
                f"  head position at head impact: {head['distance_mm']} mm apart = "
                f"{head['percent_of_path']} % of the head path length ({head['head_path_length_mm']} mm), "
                f"{flag} the SAE J2868 15 % corridor"
            )
        for r in self.ratings:
            out.append(f"  ISO/TS 18571 {r.signal}: {r.overall:.3f} ({r.grade})")
        return out


def _contact_time(response: ModelResponse) -> float:
    if response.hct is None or response.hct.c_time is None:
        raise ComparisonInputError(
            f"{response.name}: no first bumper contact C (no bumper force or HCT), so it cannot be aligned "
            "on contact: compare without alignment"
        )
    return response.hct.c_time


def shift_time(response: ModelResponse, shift: float) -> ModelResponse:
    """Return the response with its clock moved by ``shift`` [s] (its HCT event times too)."""

    def moved(value: float | None) -> float | None:
        return None if value is None else value + shift

    hct = response.hct
    if hct is not None:
        hct = replace(
            hct,
            c_time=moved(hct.c_time),
            h_time=moved(hct.h_time),
            h_from_acceleration=moved(hct.h_from_acceleration),
            h_from_contact_force=moved(hct.h_from_contact_force),
        )
    return replace(response, time=response.time + shift, hct=hct)


def compare_responses(
    reference: ModelResponse,
    other: ModelResponse,
    *,
    sensors: Sequence[str] | None = None,
    rate: bool = True,
    corridor: float = SAE_J2868_CORRIDOR,
    align_on_contact: bool = False,
) -> ModelComparison:
    """Compare ``other`` against ``reference`` (procedure section 5 and ISO/TS 18571).

    Parameters
    ----------
    reference, other : ModelResponse
        The two models' responses (the reference's head path sets the SAE J2868 scale).
    sensors : sequence of str, optional
        Sensors whose x and z trajectories are rated (default: all common sensors).
    rate : bool
        Compute the ISO/TS 18571 ratings (a fraction of a second per signal at 2500 samples).
    corridor : float
        Head-position corridor as a fraction of the head path length (SAE J2868: 0.15).
    align_on_contact : bool
        Shift ``other`` in time so that its first bumper contact C falls on the reference's (for an FE
        output whose clock starts before contact); HCTs are differences and do not change.
    """
    if align_on_contact:
        other = shift_time(other, _contact_time(reference) - _contact_time(other))
    common = [s for s in reference.trajectories if s in other.trajectories]
    only = sorted(set(reference.trajectories) ^ set(other.trajectories))
    hct_a = reference.hct.hct if reference.hct else None
    hct_b = other.hct.hct if other.hct else None
    difference = None if hct_a is None or hct_b is None else hct_b - hct_a
    distances = trajectory_distances(reference, other)
    ratings: list[Iso18571Rating] = []
    if rate:
        grid = _common_grid(reference, other)
        for sensor in sensors if sensors is not None else common:
            if sensor not in common:
                raise ComparisonInputError(
                    f"sensor {sensor!r} is not in both responses; common ones: {common}"
                )
            a = _interp_rows(reference.time, reference.trajectories[sensor], grid)
            b = _interp_rows(other.time, other.trajectories[sensor], grid)
            for axis, k in (("x", 0), ("z", 2)):
                if np.ptp(a[:, k]) > 0:
                    ratings.append(iso18571_rating(grid, a[:, k], b[:, k], f"{sensor}_{axis}"))
        if "total" in reference.forces and "total" in other.forces:
            fa = np.interp(grid, reference.time, reference.forces["total"])
            fb = np.interp(grid, other.time, other.forces["total"])
            if np.ptp(fa) > 0:
                ratings.append(iso18571_rating(grid, fa, fb, "force_total"))
    return ModelComparison(
        reference.name,
        other.name,
        hct_a,
        hct_b,
        difference,
        head_impact_distance(reference, other, corridor),
        distances,
        tuple(ratings),
        tuple(only),
    )


def plot_overlays(
    reference: ModelResponse, other: ModelResponse, path: str | Path, outline: Any | None = None
) -> Path:
    """Write a PNG of both models: trajectories (stationary-vehicle view), contact forces, head acceleration.

    Parameters
    ----------
    reference, other : ModelResponse
        The two responses (reference solid, other dashed).
    path : path
        The PNG to write (atomically).
    outline : array (m, 2), optional
        The vehicle midsection outline (x, z) [m] to draw under the trajectories (default: the reference's).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from pedcert.atomic import atomic_path

    fig, (ax_traj, ax_force, ax_acc) = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    outline = reference.outline if outline is None else outline
    if outline is not None:
        o = np.asarray(outline, dtype=float)
        ax_traj.plot(1e3 * o[:, 0], 1e3 * o[:, 1], color="0.5", lw=1.5, label="vehicle")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for response, style in ((reference, "-"), (other, "--")):
        for k, (sensor, p) in enumerate(response.trajectories.items()):
            ax_traj.plot(
                1e3 * p[:, 0],
                1e3 * p[:, 2],
                style,
                color=colours[k % len(colours)],
                lw=1,
                label=sensor if response is reference else None,
            )
        head = response.head_position_at_impact()
        if head is not None:
            ax_traj.plot(
                1e3 * head[0],
                1e3 * head[2],
                "o" if response is reference else "s",
                mfc="none",
                color="k",
                label=f"head impact, {response.name}",
            )
        t_ms = 1e3 * response.time
        for key, colour in (("total", "k"), ("bumper", "C0")):
            if key in response.forces:
                ax_force.plot(
                    t_ms, 1e-3 * response.forces[key], style, color=colour, label=f"{key}, {response.name}"
                )
        if response.head_contact_force is not None:
            ax_force.plot(
                t_ms, 1e-3 * response.head_contact_force, style, color="C3", label=f"head, {response.name}"
            )
        if response.head_acceleration is not None:
            ax_acc.plot(t_ms, response.head_acceleration / G0, style, color="C3", label=response.name)
        if response.hct is not None and response.hct.h_time is not None:
            ax_acc.axvline(1e3 * response.hct.h_time, ls=style, color="0.4", lw=0.8)
    ax_traj.set(xlabel="x, stationary-vehicle view [mm]", ylabel="z [mm]", title="sensor trajectories")
    ax_traj.set_aspect("equal", adjustable="datalim")
    ax_traj.legend(fontsize=7, ncols=2)
    ax_force.set(xlabel="time [ms]", ylabel="contact force [kN]", title="contact forces")
    ax_force.legend(fontsize=7)
    ax_acc.set(
        xlabel="time [ms]", ylabel="resultant head acceleration [g]", title="head acceleration (H marked)"
    )
    ax_acc.legend(fontsize=7)
    fig.suptitle(f"{other.name} (dashed) against {reference.name} (solid)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


# ----------------------------------------------------------------------------------------------------------
# Comparison of run folders, matrix folders and imported files
# ----------------------------------------------------------------------------------------------------------


#: Files that make a folder a pedcert run folder (written by ImpactResult.save); one is enough to say so.
_RUN_FILES = ("summary.json", "run.npz")


def open_source(path: str | Path) -> dict[str, ModelResponse]:
    """Read what ``pedcert compare`` accepts as one side, keyed by case (``FC_40kmh``).

    - a pedcert run folder (``summary.json`` and ``run.npz``): one response, keyed by its own folder name;
    - a pedcert matrix or study folder (``cases/<key>/``): one response per finished case;
    - an FE result exported to CSV: one response keyed by the file name without ``.csv``;
    - a folder of such CSV files (one per case, named by case key, e.g. ``FC_40kmh.csv``);
    - an ISO-MME data set (``.mme``): needs ``pyisomme``.
    """
    path = Path(path)
    if path.is_file() and path.suffix.lower() == ".csv":
        return {path.stem: read_response_csv(path)}
    if path.suffix.lower() == ".mme" or (path.is_dir() and any(path.glob("*.mme"))):
        return {path.stem: read_response_isomme(path)}
    if path.is_dir() and any((path / name).is_file() for name in _RUN_FILES):
        return {path.name: load_response(path)}  # load_run says what an incomplete run folder lacks
    if path.is_dir() and (path / "cases").is_dir():
        found = {
            d.name: load_response(d)
            for d in sorted((path / "cases").iterdir())
            if d.is_dir() and any((d / name).is_file() for name in _RUN_FILES)
        }
        if found:
            return found
    if path.is_dir() and any(path.glob("*.csv")):
        return {p.stem: read_response_csv(p) for p in sorted(path.glob("*.csv"))}
    raise ComparisonInputError(
        f"{path} is neither a pedcert run folder (summary.json), a matrix folder (cases/), an FE result CSV, "
        "a folder of CSV files nor an ISO-MME data set (.mme): give one of those"
    )


def read_response_isomme(path: str | Path, name: str | None = None) -> ModelResponse:
    """Read an ISO-MME data set (a folder with a ``.mme`` file) with ``pyisomme``.

    Channels as :mod:`pedcert.impact.isomme` writes them: sensor positions ``<code>DS{X,Y,Z}0`` (stationary-
    vehicle view), head acceleration ``D0HEADCG00VHACR0``, head contact force ``D0HEADCG00VHFOR0``, region
    forces ``10VEHC<NN>0000FOR0`` (``SU`` the total). Units m or mm, N or kN, m/s^2 or g are converted to SI.

    Raises
    ------
    ComparisonInputError
        ``pyisomme`` is missing (with the install line), a unit is unknown, or the channels lack a sensor.
    """
    from pedcert.impact import isomme

    path = Path(path)
    folder = path.parent if path.is_file() else path
    try:
        channels = isomme.read_isomme(folder)
    except isomme.IsoMmeMissingError as error:
        raise ComparisonInputError(
            f"reading the ISO-MME data set {path} needs pyisomme: {error}; or export the FE result to CSV "
            "(schema: pedcert.impact.compare) and compare that"
        ) from None
    if not channels:
        raise ComparisonInputError(f"{path}: the ISO-MME data set holds no channels")
    scale = {"m": 1.0, "mm": 1e-3, "N": 1.0, "kN": 1e3, "m/s^2": 1.0, "m / s2": 1.0, "m/s2": 1.0, "g": G0}

    def si(code: str) -> tuple[np.ndarray, np.ndarray]:
        t, values, unit = channels[code]
        unit = unit.strip()
        if unit not in scale:
            raise ComparisonInputError(
                f"{path}: channel {code} has unit {unit!r}; pedcert converts {sorted(scale)}: "
                "convert it first"
            )
        return np.asarray(t, dtype=float), np.asarray(values, dtype=float) * scale[unit]

    time = None
    trajectories = {}
    for sensor in isomme.SENSOR_CODES:
        axes = [isomme.sensor_channel(sensor, axis) for axis in "XYZ"]
        if axes[0] in channels and axes[2] in channels:
            time, x = si(axes[0])
            _, z = si(axes[2])
            y = si(axes[1])[1] if axes[1] in channels else np.full(x.shape, np.nan)
            trajectories[sensor] = np.column_stack([x, y, z])
    forces = {}
    for region in isomme.REGION_CODES:
        key = isomme.region_channel(region)
        if key in channels:
            time, forces[region] = si(key)
    if time is None:
        raise ComparisonInputError(
            f"{path}: no sensor position or region force channels of the pedcert mapping "
            "(see pedcert.impact.isomme) found"
        )
    head_force = si(isomme.HEAD_FORCE_CHANNEL)[1] if isomme.HEAD_FORCE_CHANNEL in channels else None
    head_acc = None
    if isomme.HEAD_ACCELERATION_CHANNEL in channels:
        head_acc = si(isomme.HEAD_ACCELERATION_CHANNEL)[1]
    return ModelResponse(
        name or folder.name, time, trajectories, forces, head_force, head_acc, metadata={"source": str(path)}
    )


def compare_sources(
    reference: str | Path,
    other: str | Path,
    out_dir: str | Path,
    *,
    rate: bool = True,
    plots: bool = True,
    align_on_contact: bool = False,
) -> dict[str, ModelComparison]:
    """Compare two sides (see :func:`open_source`) case by case and write the outputs to ``out_dir``.

    Cases are paired by key; when each side holds exactly one response they are paired whatever their keys.
    Writes ``comparison.json`` (every figure, edge units), ``comparison.md`` (the table) and, with ``plots``,
    ``overlay_<key>.png``. ``align_on_contact`` shifts each B in time onto A's first bumper contact.
    """
    import json

    from pedcert.atomic import write_text

    a, b = open_source(reference), open_source(other)
    if len(a) == 1 and len(b) == 1:
        pairs = {
            next(iter(a)) if next(iter(a)) == next(iter(b)) else f"{next(iter(a))}-vs-{next(iter(b))}": (
                next(iter(a.values())),
                next(iter(b.values())),
            )
        }
    else:
        common = [k for k in a if k in b]
        if not common:
            raise ComparisonInputError(
                f"{reference} holds cases {sorted(a)} and {other} holds {sorted(b)}: no case in common; "
                "name the FE files by case key (FC_40kmh.csv) or compare two single runs"
            )
        pairs = {k: (a[k], b[k]) for k in common}
    out = Path(out_dir)
    if align_on_contact:  # shifted once, so that the overlays show what was compared
        pairs = {
            k: (ra, shift_time(rb, _contact_time(ra) - _contact_time(rb))) for k, (ra, rb) in pairs.items()
        }
    comparisons = {key: compare_responses(ra, rb, rate=rate) for key, (ra, rb) in pairs.items()}
    write_text(
        out / "comparison.json",
        json.dumps({key: c.summary() for key, c in comparisons.items()}, indent=2) + "\n",
    )
    write_text(out / "comparison.md", comparison_table(comparisons).markdown())
    if plots:
        for key, (ra, rb) in pairs.items():
            plot_overlays(ra, rb, out / f"overlay_{key}.png")
    return comparisons


def comparison_table(comparisons: Mapping[str, ModelComparison]) -> Any:
    """Tabulate per case: HCTs, their difference, head distance (mm, % of path), mean ISO rating."""
    from pedcert.impact.report import Table

    rows = []
    for key, c in comparisons.items():
        s = c.summary()
        head = s["head_position_at_impact"] or {}
        overall = [r.overall for r in c.ratings]
        rows.append(
            (
                key,
                s["hct_reference_ms"],
                s["hct_other_ms"],
                s["hct_difference_ms"],
                head.get("distance_mm"),
                head.get("percent_of_path"),
                None if not head else ("yes" if head["within_sae_j2868_15_percent"] else "NO"),
                None if not overall else round(float(np.mean(overall)), 3),
            )
        )
    columns = (
        "case",
        "hct_reference_ms",
        "hct_other_ms",
        "delta_hct_ms",
        "head_distance_mm",
        "head_distance_percent_of_path",
        "within_sae_j2868_15_percent",
        "iso18571_mean",
    )
    return Table(columns, rows, caption="model comparison", digits=2)
