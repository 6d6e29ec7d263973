"""The result of a posture solve: configuration, scaled pedestrian, landmarks and the proof (residuals).

:class:`PostureResult` is frozen and self-checking: :meth:`PostureResult.verify` recomputes every target from
the landmark positions of ``q`` on ``pedestrian``. :meth:`PostureResult.save_json` writes everything an FE
positioning or a later simulation needs, and :func:`load_posture` rebuilds the very same scaled pedestrian
and configuration from that file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from pedcert.atomic import write_text
from pedcert.posture.conventions import TARGET_DEFINITIONS, measure_targets
from pedcert.posture.errors import PostureInputError, TargetsNotMetError
from pedcert.posture.pedestrian import Pedestrian
from pedcert.posture.targets import LENGTH_TARGETS, TARGET_COLUMNS, PostureTargets

__all__ = ["FORMAT", "PostureResult", "TargetResidual", "load_posture"]

#: Identifier of the JSON layout written by :meth:`PostureResult.save_json`.
FORMAT = "pedcert.posture/1"


@dataclass(frozen=True)
class TargetResidual:
    """One target: requested, achieved and residual, in the table's units.

    Attributes
    ----------
    name : str
        Column of the posture table.
    unit : str
        "mm" or "deg".
    requested, achieved, residual, tolerance : float
        Values in ``unit``; residual = achieved - requested.
    description : str
        What the target measures.
    """

    name: str
    unit: str
    requested: float
    achieved: float
    residual: float
    tolerance: float
    description: str

    @property
    def ok(self) -> bool:
        """Whether the residual is within tolerance."""
        return abs(self.residual) <= self.tolerance


def _residuals(
    targets: PostureTargets, marks: Mapping[str, np.ndarray], tolerance_mm: float, tolerance_deg: float
) -> tuple[TargetResidual, ...]:
    names = tuple(name for name in TARGET_COLUMNS if name in targets.values)
    measured = measure_targets(marks, names)
    out = []
    requested = targets.edge_values()
    for name in names:
        length = name in LENGTH_TARGETS
        achieved = measured[name] * 1000.0 if length else math.degrees(measured[name])
        out.append(
            TargetResidual(
                name,
                "mm" if length else "deg",
                requested[name],
                achieved,
                achieved - requested[name],
                tolerance_mm if length else tolerance_deg,
                TARGET_DEFINITIONS[name].description,
            )
        )
    return tuple(out)


def _signed(value: float) -> str:
    """Format a residual with its sign and three decimals, without a negative zero."""
    text = f"{value:+.3f}"
    return "+0.000" if text == "-0.000" else text


def shortfall_message(targets: PostureTargets, missed: tuple[TargetResidual, ...], extra: str = "") -> str:
    """Return the one-paragraph error for targets that cannot be met, the worst miss (in tolerances) first."""
    ranked = sorted(missed, key=lambda r: abs(r.residual) / r.tolerance, reverse=True)
    parts = [
        f"{r.name} ({r.description}): requested {r.requested:.1f} {r.unit}, best reachable {r.achieved:.1f} "
        f"{r.unit}, off by {abs(r.residual):.2f} {r.unit} (tolerance {r.tolerance:g} {r.unit})"
        for r in ranked
    ]
    return f"{targets.label}: {len(missed)} target(s) cannot be met: " + "; ".join(parts) + extra


@dataclass(frozen=True, eq=False)
class PostureResult:
    """A solved posture.

    Attributes
    ----------
    targets : PostureTargets
        What was asked.
    pedestrian : Pedestrian
        The (possibly rescaled) pedestrian that ``q`` belongs to.
    q : np.ndarray
        Configuration of ``pedestrian.model``, read-only, shape (nq,) [m, quaternion, rad].
    residuals : tuple[TargetResidual, ...]
        Requested, achieved and residual of every target, in mm or deg.
    joint_angles_deg : Mapping[str, float]
        Every revolute joint's angle by Pinocchio joint name [deg].
    landmarks_mm : Mapping[str, tuple[float, float, float]]
        World position of every landmark [mm] (x anterior, y left, z up; soles on z = 0, AC at x = y = 0).
    iterations : int
        Levenberg-Marquardt iterations.
    wall_time_s : float
        Wall time of the solve [s].
    cost : float
        Final value of the weighted least-squares objective [-].
    active_limits : tuple[str, ...]
        Joint limits and scale bounds the solution lies on.
    """

    targets: PostureTargets
    pedestrian: Pedestrian
    q: np.ndarray
    residuals: tuple[TargetResidual, ...]
    joint_angles_deg: Mapping[str, float]
    landmarks_mm: Mapping[str, tuple[float, float, float]]
    iterations: int = 0
    wall_time_s: float = 0.0
    cost: float = 0.0
    active_limits: tuple[str, ...] = ()

    @classmethod
    def build(
        cls,
        targets: PostureTargets,
        pedestrian: Pedestrian,
        q: np.ndarray,
        *,
        tolerance_mm: float = 2.0,
        tolerance_deg: float = 0.5,
        iterations: int = 0,
        wall_time_s: float = 0.0,
        cost: float = 0.0,
        active_limits: tuple[str, ...] = (),
    ) -> PostureResult:
        """Assemble a result, measuring every target and landmark on ``pedestrian`` at ``q``."""
        q = np.array(pedestrian.check_configuration(q), dtype=float)
        q.setflags(write=False)
        marks = pedestrian.landmarks(q)
        model = pedestrian.model
        angles = {
            model.names[j]: math.degrees(q[model.joints[j].idx_q])
            for j in range(2, model.njoints)
            if model.joints[j].nq == 1
        }
        return cls(
            targets=targets,
            pedestrian=pedestrian,
            q=q,
            residuals=_residuals(targets, marks, tolerance_mm, tolerance_deg),
            joint_angles_deg=MappingProxyType(angles),
            landmarks_mm=MappingProxyType({k: tuple(float(c) for c in v * 1000.0) for k, v in marks.items()}),
            iterations=iterations,
            wall_time_s=wall_time_s,
            cost=cost,
            active_limits=active_limits,
        )

    # --- diagnostics -------------------------------------------------------------------------------------
    @property
    def scale_factors(self) -> dict[str, float]:
        """Segment-length factors of the pedestrian [-]."""
        return dict(self.pedestrian.scale_factors)

    @property
    def ok(self) -> bool:
        """Whether every target is within its tolerance."""
        return all(r.ok for r in self.residuals)

    @property
    def worst_length_mm(self) -> float:
        """Largest absolute length residual [mm] (0 if no length target)."""
        return max((abs(r.residual) for r in self.residuals if r.unit == "mm"), default=0.0)

    @property
    def worst_angle_deg(self) -> float:
        """Largest absolute angle residual [deg] (0 if no angle target)."""
        return max((abs(r.residual) for r in self.residuals if r.unit == "deg"), default=0.0)

    def residual(self, name: str) -> TargetResidual:
        """Return the residual of one target by column name."""
        for r in self.residuals:
            if r.name == name:
                return r
        raise PostureInputError(f"target {name!r} was not part of {self.targets.label}")

    def verify(self, atol: float = 1e-6) -> dict[str, float]:
        """Recompute every target from the landmarks of ``q`` and check it.

        Returns
        -------
        dict[str, float]
            Recomputed residual of each target [mm or deg].

        Raises
        ------
        TargetsNotMetError
            If a target is out of tolerance.
        PostureSolverError
            If the recomputed values differ from the stored ones by more than ``atol`` (inconsistent result).
        """
        from pedcert.posture.errors import PostureSolverError

        tolerances = {r.unit: r.tolerance for r in self.residuals}
        fresh = _residuals(
            self.targets,
            self.pedestrian.landmarks(self.q),
            tolerances.get("mm", 2.0),
            tolerances.get("deg", 0.5),
        )
        stored = {r.name: r for r in self.residuals}
        for r in fresh:
            if abs(r.achieved - stored[r.name].achieved) > atol:
                raise PostureSolverError(
                    f"{self.targets.label}: stored {r.name} = {stored[r.name].achieved!r} {r.unit} but the "
                    f"landmarks give {r.achieved!r} {r.unit}; the result does not belong to this pedestrian"
                )
        missed = tuple(r for r in self.residuals if not r.ok)
        if missed:
            raise TargetsNotMetError(
                shortfall_message(self.targets, missed),
                self.targets,
                {r.name: (r.requested, r.achieved, r.residual) for r in missed},
                self,
            )
        return {r.name: r.residual for r in fresh}

    # --- tables and files --------------------------------------------------------------------------------
    def table(self) -> str:
        """Format the residual table for the terminal: one target per line, then the limits that bind."""
        factors = ", ".join(f"{k} {v:.4f}" for k, v in self.scale_factors.items())
        head = f"{'target':<6} {'definition':<41} {'requested':>9} {'achieved':>9} {'residual':>9} {'tol':>5}"
        lines = [
            f"{self.targets.label}: {'all targets met' if self.ok else 'TARGETS MISSED'} "
            f"({self.iterations} iterations, {self.wall_time_s * 1000:.0f} ms)",
            f"segment scale factors: {factors}",
            head + "  unit  ok",
            "-" * (len(head) + 10),
        ]
        for r in self.residuals:
            lines.append(
                f"{r.name:<6} {r.description:<41} {r.requested:>9.1f} {r.achieved:>9.2f} "
                f"{_signed(r.residual):>9} {r.tolerance:>5g}  {r.unit:<4}  {'yes' if r.ok else 'NO'}"
            )
        lines.append(f"worst residuals: {self.worst_length_mm:.3f} mm, {self.worst_angle_deg:.3f} deg")
        if self.active_limits:
            lines.append("on limits: " + ", ".join(self.active_limits))
        return "\n".join(lines)

    def pelvis_pose(self) -> pin.SE3:
        """World pose of the pelvis body frame [m]."""
        model, data = self.pedestrian.model, self.pedestrian.data
        pin.forwardKinematics(model, data, self.q)
        return data.oMi[1].copy()

    def to_dict(self) -> dict[str, object]:
        """Everything in JSON-able form (lengths in mm, angles in deg, q in SI)."""
        pose = self.pelvis_pose()
        return {
            "format": FORMAT,
            "model": self.targets.model,
            "posture_id": self.targets.posture_id,
            "source": self.targets.source,
            "pedestrian": {
                "base": "example-robot-data human (example-robot-data-loaders HumanLoader)",
                "stature_m": self.pedestrian.stature_m,
                "mass_kg": self.pedestrian.mass_kg,
                "total_mass_kg": self.pedestrian.mass,
                "scale_factors": self.scale_factors,
            },
            "pose": {
                "pelvis_position_mm": (pose.translation * 1000.0).tolist(),
                "pelvis_rotation": pose.rotation.tolist(),
                "pelvis_rpy_deg": np.degrees(pin.rpy.matrixToRpy(pose.rotation)).tolist(),
            },
            "q": self.q.tolist(),
            "joint_angles_deg": dict(self.joint_angles_deg),
            "landmarks_mm": {k: list(v) for k, v in self.landmarks_mm.items()},
            "targets": {
                r.name: {
                    "unit": r.unit,
                    "requested": r.requested,
                    "achieved": r.achieved,
                    "residual": r.residual,
                    "tolerance": r.tolerance,
                    "definition": r.description,
                }
                for r in self.residuals
            },
            "solver": {
                "iterations": self.iterations,
                "wall_time_s": self.wall_time_s,
                "cost": self.cost,
                "active_limits": list(self.active_limits),
            },
        }

    def save_json(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_dict` as JSON, atomically; return the path."""
        return write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")

    def save_landmarks_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the landmark target list for an FE positioning tool: name, x/y/z [mm], body, definition."""
        bodies = {d.name: (d.joint, d.description) for d in self.pedestrian.landmark_definitions}
        lines = ["landmark,x_mm,y_mm,z_mm,body_joint,definition"]
        for name, (x, y, z) in self.landmarks_mm.items():
            joint, description = bodies.get(name, ("", ""))
            lines.append(f'{name},{x:.3f},{y:.3f},{z:.3f},{joint},"{description}"')
        return write_text(path, "\n".join(lines) + "\n")


def load_posture(path: str | os.PathLike[str]) -> PostureResult:
    """Read a posture written by :meth:`PostureResult.save_json`, rebuilding the scaled pedestrian and q.

    Raises
    ------
    PostureInputError
        If the file is missing, not a pedcert posture, or its landmarks do not match the rebuilt model.
    """
    source = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise PostureInputError(f"cannot read posture {source!r}: {error.strerror}") from None
    except json.JSONDecodeError as error:
        raise PostureInputError(f"{source} is not JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise PostureInputError(f"{source} is not a pedcert posture file (expected format {FORMAT!r})")
    ped = doc["pedestrian"]
    pedestrian = Pedestrian.load(ped["stature_m"], ped["mass_kg"]).with_scale_factors(ped["scale_factors"])
    entries = doc["targets"]
    targets = PostureTargets.from_edge_units(
        {name: entry["requested"] for name, entry in entries.items()}, doc["model"], doc["posture_id"], source
    )
    tolerances = {entry["unit"]: entry["tolerance"] for entry in entries.values()}
    solver = doc.get("solver", {})
    result = PostureResult.build(
        targets,
        pedestrian,
        np.asarray(doc["q"], dtype=float),
        tolerance_mm=tolerances.get("mm", 2.0),
        tolerance_deg=tolerances.get("deg", 0.5),
        iterations=int(solver.get("iterations", 0)),
        wall_time_s=float(solver.get("wall_time_s", 0.0)),
        cost=float(solver.get("cost", 0.0)),
        active_limits=tuple(solver.get("active_limits", ())),
    )
    for name, stored in doc["landmarks_mm"].items():
        if np.max(np.abs(np.subtract(result.landmarks_mm[name], stored))) > 1e-6:
            raise PostureInputError(
                f"{source}: landmark {name} at {stored} mm in the file but {list(result.landmarks_mm[name])} "
                "mm on the rebuilt pedestrian; the file was written by a different model version"
            )
    return result
