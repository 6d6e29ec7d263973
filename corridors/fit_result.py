"""Result types of a GV calibration: per load case quality, the fitted set, JSON save and load, evaluation.

:class:`LoadCaseFit` is the quality of a parameter set at one load case (errors to the median, inside
fraction, worst violation, on the corridor grid of both branches); :class:`FitResult` is a calibrated set
with its quality and IPOPT's report, as a text table and as JSON (:meth:`FitResult.save_json`,
:func:`load_fit`). :func:`evaluate_fit` measures any parameter set against corridors. The calibration itself
is :func:`pedcert.corridors.fit.fit_region`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pedcert.atomic import write_text
from pedcert.corridors.corridor import Corridor
from pedcert.corridors.errors import CorridorInputError
from pedcert.corridors.impactor import Impactor
from pedcert.corridors.layer_model import DEFAULT_IMPACTOR, layer_force
from pedcert.corridors.outputs import writing
from pedcert.corridors.parameters import PARAMETER_UNITS, FoamParameters

__all__ = ["CORRIDOR_TOLERANCE", "FitResult", "LoadCaseFit", "check_corridor", "evaluate_fit", "load_fit"]

#: Largest excess over the corridor [-] (scaled by the load case's median peak force) of a solution that
#: counts as inside it (the tolerance of :func:`evaluate_fit`'s inside fraction).
CORRIDOR_TOLERANCE = 1e-6


@dataclass(frozen=True)
class LoadCaseFit:
    """Quality of a fitted parameter set at one load case (errors on the corridor grid, both branches).

    Attributes
    ----------
    load_case
        The load case.
    rms_error, max_error
        RMS and largest absolute difference to the median [N].
    peak_median_force
        Largest median force of the loading branch [N].
    inside_fraction
        Fraction of grid points where the model lies inside the corridor [-].
    worst_violation
        Largest distance outside the corridor [N].
    points
        Number of grid points.
    """

    load_case: str
    rms_error: float
    max_error: float
    peak_median_force: float
    inside_fraction: float
    worst_violation: float
    points: int

    @property
    def rms_relative(self) -> float:
        """RMS error relative to the median's peak force [-] (0 or infinity when that force is not > 0)."""
        if self.peak_median_force > 0.0:
            return self.rms_error / self.peak_median_force
        return 0.0 if self.rms_error == 0.0 else math.inf


@dataclass(frozen=True)
class FitResult:
    """A calibrated GV parameter set and how well it fits.

    Attributes
    ----------
    region
        The GV region.
    parameters
        The fitted parameters (SI; :meth:`FoamParameters.to_lsdyna_units` for LS-DYNA).
    load_cases
        Per load case quality (:class:`LoadCaseFit`).
    rms_error, max_error
        Over all grid points: RMS and largest difference to the medians [N].
    inside_fraction
        Fraction of all grid points inside the corridors [-].
    worst_violation
        Largest distance outside a corridor [N].
    status
        IPOPT return status of the best start.
    success
        Whether IPOPT reported success for it.
    iterations
        IPOPT iterations summed over all starts.
    wall_time
        Wall time of the whole fit (pre-fit, all starts) [s].
    objective
        IPOPT's final objective value [-] (slacks as IPOPT left them: at an "acceptable" stop slightly above
        the value with optimal slacks).
    starts
        Number of IPOPT starts.
    """

    region: str
    parameters: FoamParameters
    load_cases: tuple[LoadCaseFit, ...]
    rms_error: float
    max_error: float
    inside_fraction: float
    worst_violation: float
    status: str
    success: bool
    iterations: int
    wall_time: float
    objective: float
    starts: int

    @property
    def rms_relative(self) -> float:
        """Largest per-load-case RMS error relative to that load case's median peak force [-]."""
        return max(case.rms_relative for case in self.load_cases)

    def table(self) -> str:
        """Return a plain-text table of the parameters (SI and LS-DYNA units) and the fit quality."""
        dyna = self.parameters.to_lsdyna_units()
        dyna_units = {
            "RO": "kg/mm^3",
            "TH": "mm",
            "T1": "GPa",
            "T2": "GPa",
            "T3": "GPa",
            "E1": "-",
            "E2": "-",
            "AB": "-",
            "OF": "mm",
        }
        names = {
            "RO": "density",
            "TH": "thickness",
            "T1": "t1",
            "T2": "t2",
            "T3": "t3",
            "E1": "e1",
            "E2": "e2",
            "AB": "absorption",
            "OF": "offset",
        }
        lines = [
            f"GV {self.region}: {self.status} ({self.iterations} IPOPT iterations, {self.starts} starts, "
            f"{self.wall_time:.2f} s)",
            f"{'':4}{'SI':>24}{'LS-DYNA (kg, mm, ms, GPa)':>30}",
        ]
        for abbr, name in names.items():
            si = getattr(self.parameters, name)
            lines.append(
                f"{abbr:4}{si:>14.5g} {PARAMETER_UNITS[name]:<9}{dyna[abbr]:>20.5g} {dyna_units[abbr]}"
            )
        lines.append(
            f"{'load case':12}{'RMS kN':>9}{'max kN':>9}{'RMS/peak':>10}{'inside':>8}{'worst kN':>10}"
        )
        for c in self.load_cases:
            lines.append(
                f"{c.load_case:12}{c.rms_error * 1e-3:>9.3f}{c.max_error * 1e-3:>9.3f}{c.rms_relative:>9.1%}"
                f"{c.inside_fraction:>8.0%}{c.worst_violation * 1e-3:>10.3f}"
            )
        lines.append(
            f"{'all':12}{self.rms_error * 1e-3:>9.3f}{self.max_error * 1e-3:>9.3f}{self.rms_relative:>9.1%}"
            f"{self.inside_fraction:>8.0%}{self.worst_violation * 1e-3:>10.3f}"
        )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, object]:
        """Return a JSON-able dict (SI values; the parameters also in LS-DYNA units)."""
        return {
            "format": "pedcert.corridors.FitResult/1",
            "region": self.region,
            "parameters_si": self.parameters.to_dict(),
            "parameters_lsdyna_kg_mm_ms_GPa": self.parameters.to_lsdyna_units(),
            "load_cases": [vars(c) | {"rms_relative": c.rms_relative} for c in self.load_cases],
            "rms_error_N": self.rms_error,
            "max_error_N": self.max_error,
            "inside_fraction": self.inside_fraction,
            "worst_violation_N": self.worst_violation,
            "status": self.status,
            "success": self.success,
            "iterations": self.iterations,
            "wall_time_s": self.wall_time,
            "objective": self.objective,
            "starts": self.starts,
        }

    def save_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the result as JSON, atomically, and return the path.

        Raises
        ------
        OutputError
            When the file cannot be written (nothing is left behind).
        """
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        with writing(path, "fit result JSON"):
            return write_text(path, text)


_NUMBERS = ("rms_error_N", "max_error_N", "inside_fraction", "worst_violation_N", "wall_time_s", "objective")
_CASE_NUMBERS = ("rms_error", "max_error", "peak_median_force", "inside_fraction", "worst_violation")


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _fit_from_dict(data: object) -> FitResult:
    """Build a FitResult from the JSON of :meth:`FitResult.to_dict`; ValueError/KeyError/TypeError if not."""
    if not isinstance(data, dict) or data.get("format") != "pedcert.corridors.FitResult/1":
        raise ValueError("no 'format': 'pedcert.corridors.FitResult/1' entry")
    bad = [key for key in _NUMBERS if not _is_number(data[key])]
    bad += [key for key in ("iterations", "starts") if not isinstance(data[key], int) or data[key] < 0]
    bad += [key for key in ("region", "status") if not isinstance(data[key], str)]
    bad += [key for key in ("success",) if not isinstance(data[key], bool)]
    if not isinstance(data["parameters_si"], dict):
        bad.append("parameters_si")
    if not isinstance(data["load_cases"], list) or not data["load_cases"]:
        bad.append("load_cases")
    if bad:
        raise TypeError(f"wrong type of {', '.join(bad)}")
    cases = []
    for case in data["load_cases"]:
        if not isinstance(case, dict):
            raise TypeError("a load case is not an object")
        fields = {k: v for k, v in case.items() if k != "rms_relative"}
        wrong = [key for key in _CASE_NUMBERS if not _is_number(fields.get(key))]
        if wrong or not isinstance(fields.get("load_case"), str) or not isinstance(fields.get("points"), int):
            raise TypeError(f"wrong type of load case entries {', '.join(wrong) or 'load_case, points'}")
        cases.append(LoadCaseFit(**fields))
    return FitResult(
        region=data["region"],
        parameters=FoamParameters(**data["parameters_si"]),
        load_cases=tuple(cases),
        rms_error=data["rms_error_N"],
        max_error=data["max_error_N"],
        inside_fraction=data["inside_fraction"],
        worst_violation=data["worst_violation_N"],
        status=data["status"],
        success=data["success"],
        iterations=data["iterations"],
        wall_time=data["wall_time_s"],
        objective=data["objective"],
        starts=data["starts"],
    )


def load_fit(path: str | os.PathLike[str]) -> FitResult:
    """Read a :class:`FitResult` written by :meth:`FitResult.save_json`.

    Raises
    ------
    CorridorInputError
        On a missing, unreadable or non-UTF-8 file and on anything but the JSON of
        :meth:`FitResult.to_dict` (an entry missing or of the wrong type, invalid parameters).
    """
    path = Path(path)
    try:
        return _fit_from_dict(json.loads(path.read_text(encoding="utf-8")))
    except CorridorInputError as error:
        raise CorridorInputError(
            "not a valid pedcert fit file",
            value=str(error),
            fix="write it with 'pedcert corridors fit ... -o fit.json' or FitResult.save_json()",
            file=path,
        ) from None
    except (OSError, ValueError, KeyError, TypeError, RecursionError) as error:
        raise CorridorInputError(
            "not a readable pedcert fit file",
            value=f"{type(error).__name__}: {error}",
            fix="write it with 'pedcert corridors fit ... -o fit.json' or FitResult.save_json()",
            file=path,
        ) from None


def check_corridor(corridor: Corridor) -> None:
    """Raise a CorridorInputError when a parameter set cannot be fitted to or measured against ``corridor``.

    The loading branch needs at least 2 grid points, a positive deflection and a positive median force
    (errors are relative to the median peak force, so an all-zero corridor has nothing to fit).
    """
    load = corridor.loading
    if load.deflection.size < 2 or not float(load.deflection.max(initial=0.0)) > 0.0:
        raise CorridorInputError(
            f"the {corridor.load_case} corridor has fewer than 2 loading points or no positive deflection",
            value=(load.deflection * 1e3).tolist()[:5],
            fix="build it again from the curves ('pedcert corridors build') with a smaller --step-mm",
        )
    if not float(load.median.max(initial=0.0)) > 0.0:
        raise CorridorInputError(
            f"the {corridor.load_case} corridor's median force is zero at all {load.deflection.size} "
            f"loading points ({load.deflection[0] * 1e3:g} to {load.deflection[-1] * 1e3:g} mm): "
            "there is nothing to fit",
            value=f"peak median force {float(load.median.max(initial=0.0)) * 1e-3:g} kN",
            fix="check the force_kN column of the curves (forces in kN, most of them positive), or leave "
            "this load case out (--load-cases)",
        )


def _points(corridor: Corridor) -> tuple[np.ndarray, ...]:
    """Grid points of both branches: deflection, max deflection, median, lower, upper [m, N]."""
    load, unload = corridor.loading, corridor.unloading
    d = np.concatenate([load.deflection, unload.deflection])
    d_max = np.concatenate([np.zeros(load.deflection.size), unload.turn])
    return (
        d,
        d_max,
        np.concatenate([load.median, unload.median]),
        np.concatenate([load.lower, unload.lower]),
        np.concatenate([load.upper, unload.upper]),
    )


def evaluate_fit(
    params: FoamParameters, corridors: Sequence[Corridor], impactor: Impactor = DEFAULT_IMPACTOR
) -> tuple[LoadCaseFit, ...]:
    """Return the per load case quality of ``params`` against ``corridors`` (end stop included)."""
    out = []
    for corridor in corridors:
        check_corridor(corridor)
        d, d_max, median, lower, upper = _points(corridor)
        force = np.atleast_1d(layer_force(params, d, d_max, impactor))
        error = force - median
        tolerance = CORRIDOR_TOLERANCE * corridor.peak_median_force
        excess = np.maximum(force - upper, lower - force)
        out.append(
            LoadCaseFit(
                load_case=corridor.load_case,
                rms_error=float(np.sqrt(np.mean(error**2))),
                max_error=float(np.max(np.abs(error))),
                peak_median_force=corridor.peak_median_force,
                inside_fraction=float(np.mean(excess <= tolerance)),
                worst_violation=float(max(np.max(excess), 0.0)),
                points=int(d.size),
            )
        )
    return tuple(out)
