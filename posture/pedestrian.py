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

A named pedestrian size (:mod:`pedcert.posture.sizes`) is built by :meth:`Pedestrian.from_loader`: the loader
at the size's stature, mass and gender, then a :class:`BodyAdjustment` of the loaded (adult-proportioned)
model before any landmark or primitive is derived from it: segment masses redistributed by
:data:`MASS_GROUPS` (total mass kept), the cranium scaled isotropically about the skull base, and base
segment proportions (the factors of :data:`SCALE_GROUPS`, applied once, like a stretch, to the model the
inverse kinematics then scales within its usual bounds).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from pedcert.posture.collision import CollisionPrimitive, build_primitives, stretch_primitive
from pedcert.posture.errors import PostureInputError
from pedcert.posture.landmarks import LANDMARK_NAMES, LandmarkDefinition, landmark_definitions

__all__ = [
    "GENDERS",
    "MASS_GROUPS",
    "MASS_RANGE_KG",
    "SCALE_AXES",
    "SCALE_FACTOR_LIMITS",
    "SCALE_GROUPS",
    "STATURE_RANGE_M",
    "BodyAdjustment",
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
#: The loader's anthropometric tables (Dumas 2007; de Leva 1996 for abdomen and thorax): male, female.
GENDERS: tuple[str, ...] = ("m", "f")

#: Segment-mass groups: the segment partition of the Hybrid III data pages (NHTSA; head, neck, upper and
#: lower torso, upper arms, lower arms with hands, upper legs, lower legs with feet) mapped onto the bodies
#: of the model (the joints carrying them). The model's head body carries the neck, so ``head`` is HIII head +
#: neck; the clavicles belong to the upper torso, the pelvis to the lower torso.
MASS_GROUPS: dict[str, tuple[str, ...]] = {
    "head": ("middle_cervical_Y",),
    "upper_torso": ("middle_thoracic_Y", "right_clavicle_joint_X", "left_clavicle_joint_X"),
    "lower_torso": ("middle_lumbar_X", "root_joint"),
    "upper_arm": ("right_shoulder_Y", "left_shoulder_Y"),
    "forearm_hand": ("right_elbow_Y", "left_elbow_Y", "right_wrist_X", "left_wrist_X"),
    "thigh": ("right_hip_Y", "left_hip_Y"),
    "shank_foot": ("right_knee_Z", "left_knee_Z", "right_ankle_X", "left_ankle_X"),
}
#: The head mesh of the model (the cranium; ``middle_head_1`` is the neck).
_HEAD_MESH = "middle_head_0"
_HEAD_JOINT = "middle_cervical_Y"


@dataclass(frozen=True)
class BodyAdjustment:
    """How a pedestrian departs from the loader's adult proportions (applied once, before the IK).

    Built by :mod:`pedcert.posture.sizes` from the anthropometry of a named size; the identity (all
    defaults) leaves the loaded model as it is.

    Attributes
    ----------
    mass_factors : Mapping[str, float]
        Factor on the mass (and rotational inertia) of every body of a :data:`MASS_GROUPS` group [-]; all
        masses are then renormalised to the loaded total, so only the distribution changes.
    head_scale : float
        Isotropic scale of the cranium about the skull base (the bottom centre of the head mesh's bounds):
        head mesh bounds, head collision sphere (centre and radius), head centre of mass; the head body's
        rotational inertia scales by ``head_scale ** 2`` (the neck below the skull base is unchanged).
    proportions : Mapping[str, float]
        Base segment-length factors by :data:`SCALE_GROUPS` group, within :data:`SCALE_FACTOR_LIMITS`,
        applied with the stretch of the module docstring; the IK's factors then apply on top of them.
    total_mass_kg : float | None
        Total mass the segment masses are renormalised to [kg] (the loader rounds every segment mass to
        10 g and does not rescale the clavicles); None keeps the loaded total.
    """

    mass_factors: Mapping[str, float] = field(default_factory=dict)
    head_scale: float = 1.0
    proportions: Mapping[str, float] = field(default_factory=dict)
    total_mass_kg: float | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.mass_factors) - set(MASS_GROUPS))
        if unknown:
            raise PostureInputError(
                f"unknown mass group(s) {unknown}; the mass groups are {sorted(MASS_GROUPS)}"
            )
        for group, value in self.mass_factors.items():
            if not (np.isfinite(value) and 0.2 <= value <= 5.0):
                raise PostureInputError(
                    f"mass factor {group}={value!r} is outside 0.2 to 5 (a ratio of segment mass fractions)"
                )
        if not (np.isfinite(self.head_scale) and 0.5 <= self.head_scale <= 2.0):
            raise PostureInputError(f"head_scale={self.head_scale!r} is outside 0.5 to 2")
        if self.total_mass_kg is not None and not (
            np.isfinite(self.total_mass_kg) and self.total_mass_kg > 0
        ):
            raise PostureInputError(f"total_mass_kg={self.total_mass_kg!r} must be a positive number")
        _check_factors(self.proportions)
        object.__setattr__(
            self, "mass_factors", MappingProxyType({k: float(v) for k, v in self.mass_factors.items()})
        )
        object.__setattr__(
            self, "proportions", MappingProxyType({k: float(v) for k, v in self.proportions.items()})
        )
        object.__setattr__(self, "head_scale", float(self.head_scale))


@dataclass(frozen=True)
class _Loaded:
    """What the loader gives, cached per (stature, mass, gender): the model and the meshes' bounds."""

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
def _load(stature_m: float | None, mass_kg: float | None, gender: str = "m") -> _Loaded:
    from example_robot_data.robots_loader import HumanLoader

    if stature_m is None and mass_kg is None and gender == "m":
        robot = HumanLoader().robot
    else:
        robot = HumanLoader(
            height=_LOADER_STATURE_M if stature_m is None else stature_m,
            weight=_LOADER_MASS_KG if mass_kg is None else mass_kg,
            gender=gender,
        ).robot
    return _Loaded(robot.model, _mesh_bounds(robot.visual_model, robot.model))


def _adjust_masses(model: pin.Model, factors: Mapping[str, float], total: float | None) -> None:
    """Multiply the mass and rotational inertia of every body of each group, then renormalise the total.

    The total is ``total`` [kg], or the loaded model's for None.
    """
    if total is None:
        total = sum(inertia.mass for inertia in model.inertias)
    for group, factor in factors.items():
        for joint in MASS_GROUPS[group]:
            j = model.getJointId(joint)
            inertia = model.inertias[j]
            model.inertias[j] = pin.Inertia(inertia.mass * factor, inertia.lever, inertia.inertia * factor)
    ratio = total / sum(inertia.mass for inertia in model.inertias)
    for j in range(model.njoints):
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(inertia.mass * ratio, inertia.lever, inertia.inertia * ratio)


def _adjust_head(model: pin.Model, bounds: dict, scale: float) -> None:
    """Scale the cranium isotropically about the skull base: mesh bounds, centre of mass, inertia."""
    joint, lo, hi = bounds[_HEAD_MESH]
    base = np.array([0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])])
    bounds[_HEAD_MESH] = (joint, base + scale * (lo - base), base + scale * (hi - base))
    j = model.getJointId(_HEAD_JOINT)
    inertia = model.inertias[j]
    model.inertias[j] = pin.Inertia(
        inertia.mass, base + scale * (inertia.lever - base), inertia.inertia * scale**2
    )


def _adjusted(loaded: _Loaded, adjustment: BodyAdjustment | None) -> tuple[pin.Model, dict]:
    """Copy of the loaded model and mesh bounds with the mass and head parts of ``adjustment`` applied."""
    model = pin.Model(loaded.model)
    bounds = dict(loaded.mesh_bounds)
    if adjustment is not None:
        if adjustment.mass_factors or adjustment.total_mass_kg is not None:
            _adjust_masses(model, adjustment.mass_factors, adjustment.total_mass_kg)
        if adjustment.head_scale != 1.0:
            _adjust_head(model, bounds, adjustment.head_scale)
    return model, bounds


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


def _stretched_primitives(
    base: pin.Model, primitives: tuple[CollisionPrimitive, ...], factors: Mapping[str, float]
) -> tuple[CollisionPrimitive, ...]:
    """Stretch every collision primitive with the body it is attached to (see :func:`stretch_primitive`)."""
    frame_group = {}
    for group, joints in SCALE_GROUPS.items():
        for name in joints:
            frame_group[base.getJointId(name)] = (factors[group], SCALE_AXES[group])
    return tuple(
        stretch_primitive(p, *frame_group.get(base.frames[p.frame_id].parentJoint, (1.0, 1)))
        for p in primitives
    )


def _stretched_definitions(
    definitions: tuple[LandmarkDefinition, ...], factors: Mapping[str, float]
) -> tuple[LandmarkDefinition, ...]:
    """Landmark definitions with the offsets of stretched bodies stretched the same way."""
    joint_group = {name: group for group, joints in SCALE_GROUPS.items() for name in joints}
    out = []
    for definition in definitions:
        group = joint_group.get(definition.joint)
        if group is None or factors[group] == 1.0:
            out.append(definition)
            continue
        offset = definition.offset.copy()
        offset[SCALE_AXES[group]] *= factors[group]
        out.append(LandmarkDefinition(definition.name, definition.joint, offset, definition.description))
    return tuple(out)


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
    gender : str
        Anthropometric table of the loader, "m" or "f" (:data:`GENDERS`).
    size : str | None
        Name of the pedestrian size of :mod:`pedcert.posture.sizes` the model was built for (with its
        :class:`BodyAdjustment` applied to ``base_model``); None for a model of :meth:`load`.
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
    gender: str = "m"
    size: str | None = None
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
        stature = None if stature_m is None else float(stature_m)
        mass = None if mass_kg is None else float(mass_kg)
        return cls._assemble(_load(stature, mass), stature, mass, "m", None, None)

    @classmethod
    def from_loader(
        cls,
        stature_m: float,
        mass_kg: float,
        *,
        gender: str = "m",
        adjustment: BodyAdjustment | None = None,
        size: str | None = None,
    ) -> Pedestrian:
        """Load the loader's model at a stature, mass and gender, with a body adjustment (a named size).

        The constructor of :mod:`pedcert.posture.sizes`: unlike :meth:`load` it accepts statures below
        :data:`STATURE_RANGE_M` (the 6-year-old) and the loader's female table.

        Parameters
        ----------
        stature_m, mass_kg : float
            Stature [m] and mass [kg] the loader rescales to (positive, finite).
        gender : str
            "m" or "f": the loader's anthropometric table.
        adjustment : BodyAdjustment, optional
            Masses, head size and base proportions to apply to the loaded model.
        size : str, optional
            Name of the size, kept on the pedestrian (and in posture files) to rebuild it.

        Raises
        ------
        PostureInputError
            For a non-positive stature or mass or an unknown gender.
        """
        for label, value in (("stature_m", stature_m), ("mass_kg", mass_kg)):
            if not (np.isfinite(value) and value > 0):
                raise PostureInputError(f"{label}={value!r} must be a positive number")
        if gender not in GENDERS:
            raise PostureInputError(f"gender {gender!r} is not one of the loader's tables {list(GENDERS)}")
        return cls._assemble(
            _load(float(stature_m), float(mass_kg), gender),
            float(stature_m),
            float(mass_kg),
            gender,
            adjustment,
            size,
        )

    @classmethod
    def _assemble(
        cls,
        loaded: _Loaded,
        stature_m: float | None,
        mass_kg: float | None,
        gender: str,
        adjustment: BodyAdjustment | None,
        size: str | None,
    ) -> Pedestrian:
        """Add the landmark frames and collision primitives to a loaded (and adjusted) model."""
        base, mesh_bounds = _adjusted(loaded, adjustment)
        placements = {base.names[j]: base.jointPlacements[j].translation.copy() for j in range(base.njoints)}
        head_joint = base.getJointId("middle_cervical_Y")
        definitions = landmark_definitions(placements, base.inertias[head_joint].lever, mesh_bounds)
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
        primitives = build_primitives(body_frames, placements, mesh_bounds)
        if adjustment is not None and adjustment.proportions:
            proportions = _check_factors(adjustment.proportions)
            primitives = _stretched_primitives(base, primitives, proportions)
            definitions = _stretched_definitions(definitions, proportions)
            base = _stretched_model(base, proportions)
        unit = {g: 1.0 for g in SCALE_GROUPS}
        return cls._build(base, primitives, unit, stature_m, mass_kg, definitions, gender, size)

    @classmethod
    def _build(
        cls,
        base: pin.Model,
        base_primitives: tuple[CollisionPrimitive, ...],
        factors: dict[str, float],
        stature_m: float | None,
        mass_kg: float | None,
        definitions: tuple[LandmarkDefinition, ...],
        gender: str = "m",
        size: str | None = None,
    ) -> Pedestrian:
        model = _stretched_model(base, factors)
        primitives = _stretched_primitives(base, base_primitives, factors)
        return cls(
            model=model,
            data=model.createData(),
            scale_factors=dict(factors),
            landmark_frames={name: model.getFrameId(name, pin.FrameType.OP_FRAME) for name in LANDMARK_NAMES},
            collision_primitives=primitives,
            stature_m=stature_m,
            mass_kg=mass_kg,
            gender=gender,
            size=size,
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
            self.gender,
            self.size,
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
