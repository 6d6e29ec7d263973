"""The load-case matrix: every vehicle at every speed, one pedestrian model and posture (procedure §4).

A case is one :func:`pedcert.impact.simulate` run, described by JSON-able params (:func:`impact_case_params`)
and run by the module-level :func:`run_impact_case` on any executor through :mod:`pedcert.impact.sweep`; its
run folder (``ImpactResult.save``) is ``<out>/cases/<vehicle>_<speed>kmh``. :func:`run_matrix` adds the table
(``matrix.csv``, ``matrix.md``: HCT, C, H, head WAD and head impact speed per vehicle and speed), the plot of
HCT against speed per vehicle (``hct_vs_speed.png``) and the grid of head trajectories (``trajectories.png``).

The worker builds each vehicle and posture once per process (cached), so a pool of two workers solves the
posture's inverse kinematics at most twice whatever the number of cases.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import functools
import hashlib
import io
import json
import math
import os
import re
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pedcert.atomic import atomic_path, write_text
from pedcert.errors import PedcertError
from pedcert.impact.errors import ImpactInputError
from pedcert.impact.sweep import Case, SweepResult, run_sweep

__all__ = [
    "SPEEDS_KMH",
    "VEHICLES",
    "CaseSettings",
    "MatrixResult",
    "MatrixRow",
    "PostureSpec",
    "case_key",
    "check_run_folder",
    "impact_case",
    "impact_case_params",
    "load_matrix",
    "run_impact_case",
    "run_impact_sweep",
    "run_matrix",
    "save_impact_result",
]

#: The procedure's vehicle categories and impact speeds [km/h] (section 4).
VEHICLES: tuple[str, ...] = ("FC", "MPV", "RDS", "SUV")
SPEEDS_KMH: tuple[float, ...] = (30.0, 40.0, 50.0)
MATRIX_COLUMNS = (
    "vehicle",
    "speed_kmh",
    "hct_ms",
    "c_ms",
    "h_ms",
    "head_wad_mm",
    "head_impact_speed_kmh",
    "status",
)


@dataclass(frozen=True)
class PostureSpec:
    """Which posture a case starts from.

    Either a row of the posture table (``model``, ``posture_id``), optionally with some targets replaced
    (``overrides`` in the table's units: lengths [mm], angles [deg]) and some left free (``released``: target
    names the inverse kinematics does not impose, e.g. the thigh angles when the stride varies), solved by
    inverse kinematics on the
    worker; or an already solved posture (``posture_json``: the text of ``PostureResult.save_json``), used as
    it is.
    """

    model: str = "THUMS"
    posture_id: int = 3
    overrides: Mapping[str, float] = field(default_factory=dict)
    released: tuple[str, ...] = ()
    posture_json: str | None = None

    def __post_init__(self) -> None:
        from pedcert.posture.targets import TARGET_COLUMNS

        if isinstance(self.released, str) or not all(r in TARGET_COLUMNS for r in self.released):
            raise ImpactInputError(
                f"released targets {self.released!r} must be names of {list(TARGET_COLUMNS)}, e.g. ('K', 'M')"
            )
        object.__setattr__(self, "released", tuple(self.released))
        if self.posture_json is not None and not isinstance(self.posture_json, str):
            raise ImpactInputError(
                "posture_json must be the text of a posture file (PostureResult.save_json)"
            )

    @classmethod
    def parse(cls, text: str) -> PostureSpec:
        """Parse ``MODEL:ID`` (``THUMS:3``)."""
        match = re.fullmatch(r"\s*([A-Za-z][\w-]*)\s*:\s*(\d+)\s*", text)
        if match is None:
            raise ImpactInputError(f"posture {text!r} is not of the form MODEL:ID, for example THUMS:3")
        return cls(match.group(1), int(match.group(2)))

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> PostureSpec:
        """Use a posture saved with ``PostureResult.save_json`` (``pedcert posture -o``)."""
        from pedcert.posture.result import load_posture

        path = Path(path)
        if path.is_dir():
            raise ImpactInputError(
                f"posture file {path} is a folder: give the JSON file written by 'pedcert posture -o'"
            )
        if not path.is_file():
            raise ImpactInputError(f"posture file {path} does not exist: write one with 'pedcert posture'")
        try:
            text = path.read_text(encoding="utf-8")
            content = json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ImpactInputError(
                f"posture file {path} is not valid JSON ({error}): give the file written by "
                "'pedcert posture -o' (PostureResult.save_json)"
            ) from None
        except OSError as error:
            raise ImpactInputError(
                f"posture file {path} cannot be read ({error.strerror}): check its permissions"
            ) from None
        if not isinstance(content, dict):
            raise ImpactInputError(
                f"posture file {path} holds a JSON {type(content).__name__}, not a posture object: give the "
                "file written by 'pedcert posture -o' (PostureResult.save_json)"
            )
        try:
            load_posture(path)  # the posture's own checks (format, model, configuration), naming the file
        except PedcertError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ImpactInputError(
                f"posture file {path} is not a readable pedcert posture ({type(error).__name__}: {error}): "
                "write it again with 'pedcert posture -o'"
            ) from None
        return cls("file", 0, posture_json=text)

    @classmethod
    def from_result(cls, posture: Any) -> PostureSpec:
        """Use a solved :class:`~pedcert.posture.PostureResult` as it is."""
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "posture.json"
            posture.save_json(path)
            text = path.read_text(encoding="utf-8")
        targets = getattr(posture, "targets", None)
        model = getattr(targets, "model", "solved")
        posture_id = getattr(targets, "posture_id", None) or 0
        return cls(model, int(posture_id), posture_json=text)

    def validate(self) -> PostureSpec:
        """Check in this process that a table row exists (not on every worker case by case); return self."""
        if self.posture_json is None:
            from pedcert.posture.targets import posture_targets

            targets = posture_targets(self.model, self.posture_id)
            if self.overrides:
                targets.with_values(**self.overrides)
        return self

    @property
    def label(self) -> str:
        """Short name: ``THUMS:3``, ``THUMS:3 P=305mm``."""
        base = f"{self.model}:{self.posture_id}"
        extra = " ".join(f"{k}={v:g}" for k, v in sorted(self.overrides.items()))
        if self.released:
            extra += " free " + ",".join(self.released)
        return f"{base} {extra}".strip()

    @property
    def digest(self) -> str | None:
        """SHA-256 of a solved posture's content (without the solver's statistics), None for a table row."""
        if self.posture_json is None:
            return None
        content = json.loads(self.posture_json)
        content.pop("solver", None)
        return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()

    def to_params(self) -> dict[str, Any]:
        """JSON-able form for case params (a solved posture is named by its digest)."""
        params: dict[str, Any] = {"model": self.model, "id": self.posture_id}
        if self.overrides:
            params["overrides"] = {k: float(v) for k, v in sorted(self.overrides.items())}
        if self.released:
            params["released"] = sorted(self.released)
        if self.posture_json is not None:
            params["sha256"] = self.digest
        return params

    def payload(self) -> dict[str, Any]:
        """Return what the worker needs beside the params: the solved posture's JSON text, if any."""
        return {} if self.posture_json is None else {"posture_json": self.posture_json}


def case_key(vehicle: str, speed_kmh: float, suffix: str = "") -> str:
    """Folder name of a case: ``FC_40kmh`` (``FC_40kmh_friction=0.2`` with a suffix)."""
    key = f"{vehicle}_{speed_kmh:g}kmh"
    return f"{key}_{suffix}" if suffix else key


@dataclass(frozen=True)
class CaseSettings:
    """The settings every case of a study shares (procedure section 4 defaults), validated on creation.

    Attributes
    ----------
    vehicle_file : str | None
        A TOML file of GV profiles (schema of ``gv_profiles.toml``); None for the embedded categories.
    friction, ground_friction : float
        Coulomb friction pedestrian-vehicle and pedestrian-ground [-] (0.3).
    t_end_ms : float
        Simulated time [ms] (250).
    dt_ms : float | None
        Integrator time step [ms]; None for the integrator's default.
    options : Mapping[str, Any]
        Further keyword arguments of :func:`pedcert.impact.simulate`, JSON-able, passed as they are
        (``stop_after_head_impact`` [s], ``gravity``).
    """

    vehicle_file: str | None = None
    friction: float = 0.3
    ground_friction: float = 0.3
    t_end_ms: float = 250.0
    dt_ms: float | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_end_ms) and 0 < self.t_end_ms <= 1000):
            raise ImpactInputError(
                f"t_end {self.t_end_ms} ms is outside 0-1000 ms: the default 250 ms covers HCT"
            )
        for name, value in (("friction", self.friction), ("ground friction", self.ground_friction)):
            if not (math.isfinite(value) and 0 <= value <= 2):
                raise ImpactInputError(f"{name} {value} is outside 0-2: the procedure uses 0.3")
        if self.dt_ms is not None and not (math.isfinite(self.dt_ms) and 0.001 <= self.dt_ms <= 2.0):
            raise ImpactInputError(
                f"dt {self.dt_ms} ms is outside 0.001-2 ms (the integrator's range), e.g. 0.1"
            )
        if self.vehicle_file is not None:
            path = Path(self.vehicle_file)
            if not path.is_file():
                raise ImpactInputError(f"vehicle file {path} does not exist: give a TOML file of GV profiles")
            object.__setattr__(self, "vehicle_file", str(path.resolve()))
        object.__setattr__(self, "options", dict(self.options))
        check_options(self.options)


#: Keywords of :func:`pedcert.impact.simulate` that the case settings set themselves (not options).
_SET_BY_CASE = ("friction", "ground_friction", "t_end", "dt", "posture_label", "joint_resistance")


def check_options(options: Mapping[str, Any], where: str = "option") -> None:
    """Raise :class:`ImpactInputError` unless every item is a keyword option of ``simulate`` of its type.

    Types are checked by ``simulate``'s annotations (``bool``: true/false, ``float``: a finite number);
    ranges are ``simulate``'s to check.
    """
    if not options:
        return
    import inspect

    from pedcert.impact.simulation import simulate

    parameters = {
        n: p
        for n, p in inspect.signature(simulate).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and n not in _SET_BY_CASE
    }
    for name, value in options.items():
        if name not in parameters:
            raise ImpactInputError(
                f"{where} {name!r} is not a keyword of pedcert.impact.simulate that a case may set: use "
                f"one of {list(parameters)} (friction, ground friction, t_end and dt have their own options)"
            )
        annotation = str(parameters[name].annotation)
        number = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if annotation == "bool" and not isinstance(value, bool):
            raise ImpactInputError(f"{where} {name}={value!r} must be true or false")
        if annotation.startswith("float") and not (number or (value is None and "None" in annotation)):
            raise ImpactInputError(f"{where} {name}={value!r} must be a finite number")


def impact_case_params(
    vehicle: str, speed_kmh: float, posture: PostureSpec, settings: CaseSettings | None = None
) -> dict[str, Any]:
    """JSON-able params of one impact case, validated at the edge (units in the names)."""
    settings = settings or CaseSettings()
    if not (math.isfinite(speed_kmh) and 0 < speed_kmh <= 120):
        raise ImpactInputError(f"speed {speed_kmh} km/h is outside 0-120 km/h: the procedure uses 30, 40, 50")
    if settings.vehicle_file is None and vehicle not in VEHICLES:
        raise ImpactInputError(
            f"vehicle {vehicle!r} is not an embedded category {list(VEHICLES)}: pick one, or pass "
            "--vehicle-file"
        )
    if settings.vehicle_file is not None:
        _vehicle(vehicle, settings.vehicle_file)  # a bad file is one error now, not a failure per case
    return {
        "vehicle": vehicle,
        "vehicle_file": settings.vehicle_file,
        "speed_kmh": float(speed_kmh),
        "posture": posture.to_params(),
        "posture_label": posture.label,
        "friction": float(settings.friction),
        "ground_friction": float(settings.ground_friction),
        "t_end_ms": float(settings.t_end_ms),
        "dt_ms": None if settings.dt_ms is None else float(settings.dt_ms),
        "options": dict(settings.options),
    }


def impact_case(
    key: str, vehicle: str, speed_kmh: float, posture: PostureSpec, settings: CaseSettings | None = None
) -> Case:
    """Build one impact case for :func:`pedcert.impact.sweep.run_sweep`."""
    return Case(key, impact_case_params(vehicle, speed_kmh, posture, settings), posture.payload())


@functools.lru_cache(maxsize=8)
def _vehicle(category: str, vehicle_file: str | None) -> Any:
    from pedcert.impact.vehicle import GenericVehicle

    if vehicle_file is None:
        return GenericVehicle.load(category)
    return GenericVehicle.from_toml(vehicle_file, category)


@functools.lru_cache(maxsize=32)
def _posture(key: str) -> Any:
    from pedcert.posture.result import load_posture
    from pedcert.posture.solver import solve_posture
    from pedcert.posture.targets import posture_targets

    spec = json.loads(key)
    if "json" in spec:
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "posture.json"
            path.write_text(spec["json"], encoding="utf-8")
            return load_posture(path)
    if "sha256" in spec:
        raise ImpactInputError(
            f"case posture {spec['model']}:{spec['id']} is a solved posture "
            f"(sha256 {spec['sha256'][:12]}...) but its JSON did not reach the worker: "
            "build cases with impact_case(), which carries it"
        )
    targets = posture_targets(spec["model"], int(spec["id"]))
    if spec.get("overrides"):
        targets = targets.with_values(**spec["overrides"])
    if spec.get("released"):
        kept = {k: v for k, v in targets.values.items() if k not in spec["released"]}
        targets = type(targets)(kept, targets.model, targets.posture_id, targets.source)
    return solve_posture(targets)


def run_impact_case(params: Mapping[str, Any]) -> Any:
    """Run one impact case on a worker: ``simulate`` with the case's vehicle, posture, speed, settings."""
    from pedcert.impact.simulation import simulate

    vehicle = _vehicle(params["vehicle"], params.get("vehicle_file"))
    spec = dict(params["posture"])
    if params.get("posture_json") is not None:
        spec["json"] = params["posture_json"]
    posture = _posture(json.dumps(spec, sort_keys=True))
    dt = None if params.get("dt_ms") is None else 1e-3 * float(params["dt_ms"])
    return simulate(
        vehicle,
        posture,
        float(params["speed_kmh"]) / 3.6,
        friction=float(params["friction"]),
        ground_friction=float(params["ground_friction"]),
        t_end=1e-3 * float(params["t_end_ms"]),
        dt=dt,
        posture_label=params.get("posture_label"),
        **dict(params.get("options") or {}),
    )


def save_impact_result(result: Any, folder: Path) -> None:
    """Sweep ``save`` callback: the run folder of ``ImpactResult.save``."""
    result.save(folder)


def check_run_folder(folder: Path) -> str | None:
    """Sweep ``check`` callback: None when a finished case's run folder reads back, else what is wrong.

    Cheap (the summary is parsed, the arrays' archive only recognised): it runs on every case of a rerun.
    """
    from pedcert.impact.result import RunFolderError, read_summary

    try:
        read_summary(folder)
    except RunFolderError:
        return "its summary.json is missing, not valid JSON or of another schema"
    if not zipfile.is_zipfile(folder / "run.npz"):
        return "its run.npz is missing or not a NumPy archive"
    return None


def run_impact_sweep(
    cases: Sequence[Case],
    out_dir: str | os.PathLike[str],
    *,
    description: str,
    executor: cf.Executor | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    mismatch: str = "error",
) -> SweepResult:
    """Run impact cases through :func:`~pedcert.impact.sweep.run_sweep` with the impact callbacks.

    Every study (matrix, sensitivity, uncertainty) runs its cases with :func:`run_impact_case`, saves them as
    run folders (:func:`save_impact_result`) and checks finished ones with :func:`check_run_folder`; this
    keeps the three together. The other arguments are those of ``run_sweep``.
    """
    return run_sweep(
        run_impact_case,
        cases,
        out_dir,
        save=save_impact_result,
        executor=executor,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        description=description,
        mismatch=mismatch,
        check=check_run_folder,
    )


@dataclass(frozen=True)
class MatrixRow:
    """One case of the matrix in edge units (None where the case failed or the head never hit).

    Attributes
    ----------
    vehicle : str
        Vehicle category.
    speed_kmh : float
        Impact speed [km/h].
    hct_ms, c_ms, h_ms : float | None
        HCT = H - C and its two events [ms] (H: first non-zero head-vehicle contact force, as the run
        reports).
    head_wad_mm : float | None
        Wrap-around distance of the head impact point [mm].
    head_impact_speed_kmh : float | None
        Resultant head speed relative to the vehicle at head impact [km/h].
    status : str
        ``ok``, ``no head impact`` or ``failed: <error>``.
    """

    vehicle: str
    speed_kmh: float
    hct_ms: float | None
    c_ms: float | None
    h_ms: float | None
    head_wad_mm: float | None
    head_impact_speed_kmh: float | None
    status: str

    def cells(self) -> tuple[Any, ...]:
        """Return the row in the order of the table's columns."""
        return tuple(getattr(self, c) for c in MATRIX_COLUMNS)


def _row_from_summary(vehicle: str, speed_kmh: float, summary: Mapping[str, Any]) -> MatrixRow:
    """Build a matrix row from a run folder's ``summary.json`` (edge units)."""

    def number(*names: str) -> float | None:
        for name in names:
            value = summary.get(name)
            if isinstance(value, int | float) and math.isfinite(value):
                return float(value)
        return None

    hct = number("hct_ms")
    status = "ok" if hct is not None else "no head impact"
    return MatrixRow(
        vehicle,
        speed_kmh,
        hct,
        number("c_ms"),
        number("h_force_ms"),
        number("head_wad_mm"),
        number("head_impact_speed_kmh"),
        status,
    )


@dataclass(frozen=True)
class MatrixResult:
    """The load-case matrix.

    Attributes
    ----------
    out_dir : pathlib.Path
        The matrix folder.
    rows : tuple[MatrixRow, ...]
        One per case, vehicles outer, speeds inner.
    sweep : SweepResult | None
        How the cases ran (None when loaded from a folder).
    """

    out_dir: Path
    rows: tuple[MatrixRow, ...]
    sweep: SweepResult | None = None

    def table(self) -> Any:
        """Return the table as a :class:`pedcert.impact.report.Table`."""
        from pedcert.impact.report import Table

        return Table(MATRIX_COLUMNS, [r.cells() for r in self.rows], caption="load-case matrix")

    def hct(self, vehicle: str, speed_kmh: float) -> float | None:
        """HCT of one case [ms] (None when it failed or the head never hit)."""
        for row in self.rows:
            if row.vehicle == vehicle and row.speed_kmh == speed_kmh:
                return row.hct_ms
        raise ImpactInputError(f"no case {vehicle} at {speed_kmh:g} km/h in {self.out_dir}")

    def case_folder(self, vehicle: str, speed_kmh: float) -> Path:
        """Return the run folder of one case."""
        return self.out_dir / "cases" / case_key(vehicle, speed_kmh)


def _write_tables(out: Path, rows: Sequence[MatrixRow]) -> None:
    from pedcert.impact.report import Table

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(MATRIX_COLUMNS)
    for row in rows:
        writer.writerow(
            ["" if v is None else (f"{v:.4f}" if isinstance(v, float) else v) for v in row.cells()]
        )
    write_text(out / "matrix.csv", buffer.getvalue())
    table = Table(MATRIX_COLUMNS, [r.cells() for r in rows])
    write_text(out / "matrix.md", table.markdown())


def plot_hct_vs_speed(rows: Sequence[MatrixRow], path: str | os.PathLike[str]) -> Path:
    """Plot HCT [ms] against impact speed [km/h], one line per vehicle; write a PNG atomically."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    for vehicle in dict.fromkeys(r.vehicle for r in rows):
        points = [(r.speed_kmh, r.hct_ms) for r in rows if r.vehicle == vehicle and r.hct_ms is not None]
        if points:
            speeds, hcts = zip(*sorted(points), strict=True)
            ax.plot(speeds, hcts, "o-", label=vehicle)
    ax.set(xlabel="impact speed [km/h]", ylabel="HCT [ms]", title="head contact time")
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no case with head impact", transform=ax.transAxes, ha="center", color="C3")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def plot_trajectory_grid(
    responses: Mapping[tuple[str, float], Any],
    path: str | os.PathLike[str],
    layout: Sequence[tuple[str, float]] | None = None,
) -> Path:
    """Grid of head (HC) and other sensor trajectories, one panel per case (rows vehicles, columns speeds).

    ``responses`` maps (vehicle, speed_kmh) to a :class:`~pedcert.impact.compare.ModelResponse` (a missing
    case is drawn as failed); each panel shows the vehicle outline of its response. ``layout`` lists the
    (vehicle, speed_kmh) cases to draw (default: those of ``responses``).
    """
    import matplotlib.pyplot as plt

    layout = list(layout if layout is not None else responses)
    if not layout:
        raise ImpactInputError("no cases to draw: give at least one (vehicle, speed_kmh) in layout")
    vehicles = list(dict.fromkeys(v for v, _ in layout))
    speeds = sorted({s for _, s in layout})
    fig, axes = plt.subplots(
        len(vehicles),
        len(speeds),
        figsize=(3.6 * len(speeds), 3.0 * len(vehicles)),
        squeeze=False,
        sharex=True,
        sharey=True,
        constrained_layout=True,
    )
    for i, vehicle in enumerate(vehicles):
        for j, speed in enumerate(speeds):
            ax = axes[i][j]
            response = responses.get((vehicle, speed))
            if response is not None and response.outline is not None:
                o = np.asarray(response.outline)
                ax.plot(1e3 * o[:, 0], 1e3 * o[:, 1], color="0.5", lw=1.2)
            if response is None:
                ax.text(0.5, 0.5, "failed", transform=ax.transAxes, ha="center", color="C3")
            else:
                for sensor, positions in response.trajectories.items():
                    style = {"lw": 1.6, "color": "C3"} if sensor == "HC" else {"lw": 0.7, "color": "0.3"}
                    ax.plot(1e3 * positions[:, 0], 1e3 * positions[:, 2], **style)
                head = response.head_position_at_impact()
                if head is not None:
                    ax.plot(1e3 * head[0], 1e3 * head[2], "o", mfc="none", color="k")
            ax.set_title(f"{vehicle} {speed:g} km/h", fontsize=9)
            ax.set_aspect("equal", adjustable="box")
            if i == len(vehicles) - 1:
                ax.set_xlabel("x, stationary vehicle [mm]")
            if j == 0:
                ax.set_ylabel("z [mm]")
    fig.suptitle("sensor trajectories (HC red, head impact circled)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return Path(path)


def run_matrix(
    out_dir: str | os.PathLike[str],
    *,
    vehicles: Sequence[str] = VEHICLES,
    speeds_kmh: Sequence[float] = SPEEDS_KMH,
    posture: PostureSpec | None = None,
    settings: CaseSettings | None = None,
    executor: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    plots: bool = True,
    mismatch: str = "error",
) -> MatrixResult:
    """Run the load-case matrix (resumable, see :func:`pedcert.impact.sweep.run_sweep`) and write its outputs.

    ``mismatch="recompute"`` replaces finished cases computed with other settings instead of stopping.

    Returns
    -------
    MatrixResult
        The table rows; failed cases have status ``failed: ...`` and empty numbers.
    """
    out = Path(out_dir)
    posture = (posture or PostureSpec()).validate()
    if not vehicles or not speeds_kmh:
        raise ImpactInputError("the matrix needs at least one vehicle and one speed")
    cases = []
    for vehicle in vehicles:
        for speed in speeds_kmh:
            case = impact_case(
                case_key(vehicle, float(speed)),
                vehicle,
                float(speed),
                posture,
                settings,
            )
            cases.append(case)
    sweep = run_impact_sweep(
        cases,
        out,
        description="load cases",
        executor=executor,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        mismatch=mismatch,
    )
    result = _collect(out, [(c.params["vehicle"], c.params["speed_kmh"]) for c in cases], sweep)
    _write_tables(out, result.rows)
    if plots:
        write_matrix_plots(result)
    return result


def _collect(out: Path, order: Sequence[tuple[str, float]], sweep: SweepResult | None) -> MatrixResult:
    from pedcert.impact.result import read_summary

    failures = {o.key: o.error for o in sweep.failures} if sweep is not None else {}
    rows = []
    for vehicle, speed in order:
        key = case_key(vehicle, speed)
        folder = out / "cases" / key
        if key in failures or not folder.is_dir():
            error = failures.get(key, "no run folder")
            rows.append(MatrixRow(vehicle, speed, None, None, None, None, None, f"failed: {error}"))
            continue
        rows.append(_row_from_summary(vehicle, speed, read_summary(folder)))
    return MatrixResult(out, tuple(rows), sweep)


def write_matrix_plots(result: MatrixResult) -> tuple[Path, Path]:
    """Write ``hct_vs_speed.png`` and ``trajectories.png`` of a matrix folder."""
    from pedcert.impact.compare import load_response

    responses = {}
    for row in result.rows:
        if not row.status.startswith("failed"):
            folder = result.case_folder(row.vehicle, row.speed_kmh)
            responses[(row.vehicle, row.speed_kmh)] = load_response(folder)
    hct = plot_hct_vs_speed(result.rows, result.out_dir / "hct_vs_speed.png")
    layout = [(row.vehicle, row.speed_kmh) for row in result.rows]
    grid = plot_trajectory_grid(responses, result.out_dir / "trajectories.png", layout)
    return hct, grid


def load_matrix(folder: str | os.PathLike[str]) -> MatrixResult:
    """Read a matrix folder written by :func:`run_matrix` (its ``cases/*/case.json`` and run folders)."""
    out = Path(folder)
    records = sorted((out / "cases").glob("*/case.json"))
    if not records:
        raise ImpactInputError(
            f"{out} holds no matrix cases (cases/*/case.json): run 'pedcert matrix -o {out}'"
        )
    order = []
    for record_path in records:
        order.append(_case_of_record(out, record_path))
    rank = {v: k for k, v in enumerate(VEHICLES)}
    order.sort(key=lambda vs: (rank.get(vs[0], len(rank)), vs[0], vs[1]))
    return _collect(out, order, None)


def _case_of_record(out: Path, record_path: Path) -> tuple[str, float]:
    """(vehicle, speed [km/h]) of a matrix case from its ``case.json``, or an error naming the fix."""
    fix = f"delete {record_path.parent} and rerun 'pedcert matrix -o {out}' (its other cases are kept)"
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ImpactInputError(f"{record_path} is not valid JSON ({error}): {fix}") from None
    except OSError as error:
        raise ImpactInputError(f"{record_path} cannot be read ({error.strerror}): {fix}") from None
    params = record.get("params") if isinstance(record, dict) else None
    vehicle = params.get("vehicle") if isinstance(params, dict) else None
    speed = params.get("speed_kmh") if isinstance(params, dict) else None
    if not isinstance(vehicle, str) or not isinstance(speed, int | float) or isinstance(speed, bool):
        raise ImpactInputError(
            f'{record_path} does not name its case (params "vehicle" and "speed_kmh"): {fix}'
        )
    return vehicle, float(speed)
