"""The pedestrian: the ``human`` model of example-robot-data with landmark frames and collision primitives.

:class:`Pedestrian` owns one Pinocchio model and its data, built once. ``Pedestrian.load`` reads the model
through example-robot-data-loaders (``HumanLoader``: 1.80 m and 74.7 kg as published, or rescaled to a
stature and mass with its anthropometric tables), adds a frame for every landmark
(:mod:`pedcert.posture.landmarks`) and builds the collision primitives (:mod:`pedcert.posture.collision`).

World frame at the neutral configuration with the free-flyer at identity: x anterior, y left, z up, the
pelvis origin at the world origin (the loader's root placement rotates the URDF's y-up body frames to z-up).

Segment-length scale factors (:data:`SCALE_GROUPS`) stretch body segments along their long axis (the body
frame's y axis; x, heel to toe, for the feet, :data:`SCALE_AXES`): every translation expressed in a
stretched body's frame (child joint placements, landmark offsets, collision primitive centres, the centre of
mass) has that component multiplied by the factor; the rotational inertia is that of the mass distribution
stretched the same way (mass unchanged): ``C = tr(I)/2 E - I``, ``C' = S C S``, ``I' = tr(C') E - C'`` with
``S = diag(1, s, 1)`` (for y).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from pedcert.posture.collision import CollisionPrimitive, build_primitives, stretch_primitive
from pedcert.posture.errors import PostureInputError
from pedcert.posture.landmarks import LANDMARK_NAMES, LandmarkDefinition, landmark_definitions

__all__ = [
    "MASS_RANGE_KG",
    "SCALE_AXES",
    "SCALE_FACTOR_LIMITS",
    "SCALE_GROUPS",
    "STATURE_RANGE_M",
    "Pedestrian",
    "stretch_matrix",
]

#: Segment-length scale groups: the joints whose bodies are stretched along their y axis.
SCALE_GROUPS: dict[str, tuple[str, ...]] = {
    "thigh": ("right_hip_Y", "left_hip_Y"),  # hip centre to knee centre
    "shank": ("right_knee_Z", "left_knee_Z"),  # knee centre to ankle centre
    "trunk": ("root_joint", "middle_lumbar_X", "middle_thoracic_Y"),  # hip centres to C7/T1 and shoulders
    "neck": ("middle_cervical_Y",),  # C7/T1 to the head (HC, C1, head sphere)
    "foot": ("right_ankle_X", "left_ankle_X"),  # foot length: heel and toes relative to the ankle centre
}
#: Body axis each group stretches: the long axis y of the segments, x (heel to toe) for the feet.
SCALE_AXES: dict[str, int] = {"thigh": 1, "shank": 1, "trunk": 1, "neck": 1, "foot": 0}

#: Range accepted by :meth:`Pedestrian.with_scale_factors` [-] (the IK's default bounds are narrower).
SCALE_FACTOR_LIMITS: tuple[float, float] = (0.8, 1.2)

#: Statures and masses :meth:`Pedestrian.load` rescales to [m], [kg] (bounds included).
STATURE_RANGE_M: tuple[float, float] = (1.2, 2.2)
MASS_RANGE_KG: tuple[float, float] = (30.0, 150.0)
#: Defaults of HumanLoader when one of stature and mass is given [m], [kg].
_LOADER_STATURE_M = 1.80
_LOADER_MASS_KG = 74.712


@dataclass(frozen=True)
class _Loaded:
    """What the loader gives, cached per (stature, mass): the model and the visual meshes' bounds."""

    model: pin.Model
    mesh_bounds: dict[str, tuple[str, np.ndarray, np.ndarray]]


def _mesh_bounds(visual_model: pin.GeometryModel, model: pin.Model) -> dict:
    """Axis-aligned bounds of every visual mesh in its parent joint's frame [m].

    The loader rescales ``meshScale`` without rebuilding the BVH, so the bounds of the loaded vertices are
    corrected by the ratio of the current to the loaded scale.
    """
    reference = _reference_mesh_scales()
    out = {}
    for geom in visual_model.geometryObjects:
        geom.geometry.computeLocalAABB()
        box = geom.geometry.aabb_local
        ratio = np.asarray(geom.meshScale) / reference.get(geom.name, np.asarray(geom.meshScale))
        lo, hi = np.asarray(box.min_) * ratio, np.asarray(box.max_) * ratio
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        world = corners @ geom.placement.rotation.T + geom.placement.translation
        out[geom.name] = (model.names[geom.parentJoint], world.min(axis=0), world.max(axis=0))
    return out


@functools.cache
def _reference_mesh_scales() -> dict[str, np.ndarray]:
    from example_robot_data.robots_loader import HumanLoader

    robot = HumanLoader().robot
    return {g.name: np.asarray(g.meshScale).copy() for g in robot.visual_model.geometryObjects}


@functools.cache
def _load(stature_m: float | None, mass_kg: float | None) -> _Loaded:
    from example_robot_data.robots_loader import HumanLoader

    if stature_m is None and mass_kg is None:
        robot = HumanLoader().robot
    else:
        robot = HumanLoader(
            height=_LOADER_STATURE_M if stature_m is None else stature_m,
            weight=_LOADER_MASS_KG if mass_kg is None else mass_kg,
        ).robot
    return _Loaded(robot.model, _mesh_bounds(robot.visual_model, robot.model))


def stretch_matrix(factor: float, axis: int = 1) -> np.ndarray:
    """Return the diagonal matrix stretching body axis ``axis`` (0 x, 1 y, 2 z) by ``factor``."""
    diagonal = np.ones(3)
    diagonal[axis] = factor
    return np.diag(diagonal)


def _stretch_inertia(inertia: pin.Inertia, factor: float, axis: int) -> pin.Inertia:
    stretch = stretch_matrix(factor, axis)
    rot = inertia.inertia
    second = 0.5 * np.trace(rot) * np.eye(3) - rot
    second = stretch @ second @ stretch
    return pin.Inertia(inertia.mass, stretch @ inertia.lever, np.trace(second) * np.eye(3) - second)


@functools.lru_cache(maxsize=32)
def _stretch_plan(
    base_id: int, base: pin.Model
) -> tuple[tuple[str, int, tuple[int, ...], tuple[int, ...]], ...]:
    """For every stretched body: (group, body joint id, child joint ids, ids of frames it carries)."""
    plan = []
    for group, joints in SCALE_GROUPS.items():
        for name in joints:
            body = base.getJointId(name)
            children = tuple(c for c in range(2, base.njoints) if base.parents[c] == body)
            frames = tuple(
                fid
                for fid, frame in enumerate(base.frames)
                if frame.parentJoint == body
                and frame.type != pin.FrameType.JOINT
                and frame.placement != pin.SE3.Identity()
            )
            plan.append((group, body, children, frames))
    return tuple(plan)


def _stretched_model(base: pin.Model, factors: Mapping[str, float]) -> pin.Model:
    """Copy ``base`` and stretch every body of every scale group by its factor."""
    model = pin.Model(base)
    for group, body, children, frames in _stretch_plan(id(base), base):
        factor = float(factors[group])
        if factor == 1.0:
            continue
        axis = SCALE_AXES[group]
        for child in children:
            translation = base.jointPlacements[child].translation.copy()
            translation[axis] *= factor
            model.jointPlacements[child].translation = translation
        for fid in frames:
            translation = base.frames[fid].placement.translation.copy()
            translation[axis] *= factor
            model.frames[fid].placement.translation = translation
        model.inertias[body] = _stretch_inertia(base.inertias[body], factor, axis)
    return model


def _check_factors(factors: Mapping[str, float]) -> dict[str, float]:
    unknown = sorted(set(factors) - set(SCALE_GROUPS))
    if unknown:
        raise PostureInputError(
            f"unknown scale group(s) {unknown}; the segment-length scale groups are {sorted(SCALE_GROUPS)}"
        )
    out = {group: 1.0 for group in SCALE_GROUPS}
    lo, hi = SCALE_FACTOR_LIMITS
    for group, value in factors.items():
        value = float(value)
        if not np.isfinite(value) or not lo <= value <= hi:
            raise PostureInputError(
                f"scale factor {group}={value!r} is outside {lo} <= factor <= {hi}; "
                "segment-length factors are ratios to the loaded model (1.0 = unscaled)"
            )
        out[group] = value
    return out


@dataclass(frozen=True, eq=False)
class Pedestrian:
    """An articulated pedestrian: a Pinocchio model with landmark frames and collision primitives.

    Build it with :meth:`load` (and :meth:`with_scale_factors`), not directly. The model and data are built
    once; do not modify them in place.

    Attributes
    ----------
    model : pin.Model
        42-DoF model (free-flyer + 36 revolute joints), world x anterior, y left, z up.
    data : pin.Data
        Data of ``model``, created once.
    scale_factors : dict[str, float]
        Segment-length factors by group of :data:`SCALE_GROUPS` [-], 1.0 when unscaled.
    landmark_frames : dict[str, int]
        Pinocchio frame id of every landmark (names in :data:`~pedcert.posture.landmarks.LANDMARK_NAMES`).
    collision_primitives : tuple[CollisionPrimitive, ...]
        Spheres, capsules and boxes attached to the body frames.
    stature_m : float | None
        Stature the loader rescaled the model to [m]; None for the published model (1.80 m).
    mass_kg : float | None
        Mass the loader rescaled the model to [kg]; None for the published model (74.7 kg).
    landmark_definitions : tuple[LandmarkDefinition, ...]
        Body and offset of every landmark on the unstretched model.
    base_model : pin.Model
        The loaded model with its landmark frames, before segment scaling (what the factors apply to).
    base_primitives : tuple[CollisionPrimitive, ...]
        The collision primitives of ``base_model``.
    """

    model: pin.Model
    data: pin.Data
    scale_factors: dict[str, float]
    landmark_frames: dict[str, int]
    collision_primitives: tuple[CollisionPrimitive, ...]
    stature_m: float | None = None
    mass_kg: float | None = None
    landmark_definitions: tuple[LandmarkDefinition, ...] = ()
    base_model: pin.Model = field(default=None, repr=False)  # type: ignore[assignment]
    base_primitives: tuple[CollisionPrimitive, ...] = field(default=(), repr=False)

    @classmethod
    def load(cls, stature_m: float | None = None, mass_kg: float | None = None) -> Pedestrian:
        """Load example-robot-data's ``human`` through example-robot-data-loaders.

        Parameters
        ----------
        stature_m : float, optional
            Stature to rescale to [m] (1.2 to 2.2); None keeps the published 1.80 m.
        mass_kg : float, optional
            Mass to rescale to [kg] (30 to 150); None keeps the published 74.7 kg.

        Returns
        -------
        Pedestrian
            With all scale factors 1.0.
        """
        for label, value, (lo, hi) in (
            ("stature_m", stature_m, STATURE_RANGE_M),
            ("mass_kg", mass_kg, MASS_RANGE_KG),
        ):
            if value is not None and not (np.isfinite(value) and lo <= value <= hi):
                raise PostureInputError(
                    f"{label}={value!r} is outside {lo} to {hi}; pass a value in that range"
                )
        loaded = _load(
            None if stature_m is None else float(stature_m), None if mass_kg is None else float(mass_kg)
        )
        base = pin.Model(loaded.model)
        placements = {base.names[j]: base.jointPlacements[j].translation.copy() for j in range(base.njoints)}
        head_joint = base.getJointId("middle_cervical_Y")
        definitions = landmark_definitions(placements, base.inertias[head_joint].lever, loaded.mesh_bounds)
        for definition in definitions:
            joint = base.getJointId(definition.joint)
            parent_frame = base.getFrameId(definition.joint, pin.FrameType.JOINT)
            base.addFrame(
                pin.Frame(
                    definition.name,
                    joint,
                    parent_frame,
                    pin.SE3(np.eye(3), definition.offset),
                    pin.FrameType.OP_FRAME,
                )
            )
        body_frames = {}
        for fid, frame in enumerate(base.frames):
            if frame.type == pin.FrameType.BODY:
                body_frames.setdefault(base.names[frame.parentJoint], fid)
        primitives = build_primitives(body_frames, placements, loaded.mesh_bounds)
        return cls._build(base, primitives, {g: 1.0 for g in SCALE_GROUPS}, stature_m, mass_kg, definitions)

    @classmethod
    def _build(
        cls,
        base: pin.Model,
        base_primitives: tuple[CollisionPrimitive, ...],
        factors: dict[str, float],
        stature_m: float | None,
        mass_kg: float | None,
        definitions: tuple[LandmarkDefinition, ...],
    ) -> Pedestrian:
        model = _stretched_model(base, factors)
        frame_group = {}
        for group, joints in SCALE_GROUPS.items():
            for name in joints:
                frame_group[base.getJointId(name)] = (factors[group], SCALE_AXES[group])
        primitives = tuple(
            stretch_primitive(p, *frame_group.get(base.frames[p.frame_id].parentJoint, (1.0, 1)))
            for p in base_primitives
        )
        return cls(
            model=model,
            data=model.createData(),
            scale_factors=dict(factors),
            landmark_frames={name: model.getFrameId(name, pin.FrameType.OP_FRAME) for name in LANDMARK_NAMES},
            collision_primitives=primitives,
            stature_m=stature_m,
            mass_kg=mass_kg,
            landmark_definitions=definitions,
            base_model=base,
            base_primitives=base_primitives,
        )

    def with_scale_factors(self, factors: Mapping[str, float]) -> Pedestrian:
        """Return a new pedestrian with segment-length factors (absolute, relative to the loaded model).

        Groups not named keep 1.0. Joint placements, inertias, landmark frames and collision primitives are
        all rebuilt consistently from the loaded model.

        Raises
        ------
        PostureInputError
            For an unknown group or a factor outside :data:`SCALE_FACTOR_LIMITS`.
        """
        return self._build(
            self.base_model,
            self.base_primitives,
            _check_factors(factors),
            self.stature_m,
            self.mass_kg,
            self.landmark_definitions,
        )

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def neutral(self) -> np.ndarray:
        """Return the neutral standing configuration: joints 0, soles on z = 0, AC at x = y = 0."""
        q = pin.neutral(self.model)
        marks = self.landmarks(q)
        shift = np.array([-marks["AC"][0], -marks["AC"][1], -0.5 * (marks["sole_R"][2] + marks["sole_L"][2])])
        # The free-flyer translation is expressed in the root placement's frame (the URDF's y-up frame).
        q[:3] = self.model.jointPlacements[1].rotation.T @ shift
        return q

    def check_configuration(self, q: np.ndarray) -> np.ndarray:
        """Validate a configuration vector and return it as a float array of shape (nq,)."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.model.nq,):
            raise PostureInputError(
                f"configuration q has shape {arr.shape}, expected ({self.model.nq},) for this pedestrian"
            )
        if not np.all(np.isfinite(arr)):
            raise PostureInputError("configuration q holds non-finite values (nan or inf)")
        return arr

    def landmarks(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World positions of every landmark at configuration ``q`` [m], each of shape (3,)."""
        q = self.check_configuration(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return {name: self.data.oMf[fid].translation.copy() for name, fid in self.landmark_frames.items()}
