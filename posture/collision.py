"""Collision primitives of the pedestrian: spheres, capsules and boxes, one or more per body segment.

The ``human`` model of example-robot-data has no collision geometry, so pedcert builds it from the segment
lengths (joint placements) and the bounds of the visual meshes, all in the body frames (x anterior, y up
along the segment, z to the right at the neutral configuration):

- ``head``: sphere at the centre of the head mesh's bounds; radius = mean anterior-posterior and lateral
  half-extent of the head mesh.
- ``neck``: capsule along the head body's y axis from the C7/T1 joint up by the neck mesh's half-height (or
  to the base of the head mesh if that is higher); radius = the neck mesh's half-extent.
- ``thorax``, ``abdomen``, ``pelvis``: boxes = the bounds of the torso, abdomen and pelvis meshes.
- ``thigh_*``, ``shank_*``, ``upperarm_*``, ``forearm_*``: capsules from joint centre to joint centre (hip to
  knee, knee to ankle, shoulder to elbow, elbow to wrist); radius = mean anterior-posterior and lateral
  half-extent of the segment's mesh.
- ``foot_*``, ``hand_*``: boxes = the bounds of the foot and hand meshes.

A capsule's axis is the local z axis of its placement (here rotated onto the body's y axis), centred at the
placement origin; ``length`` is the distance between its two end-sphere centres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

__all__ = ["PRIMITIVE_KINDS", "CollisionPrimitive", "build_primitives", "stretch_primitive"]

PRIMITIVE_KINDS: tuple[str, ...] = ("sphere", "capsule", "box")

#: Rotation taking a placement's local z axis onto the body's y axis (capsules along the segment).
_Z_ALONG_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CollisionPrimitive:
    """A convex primitive rigidly attached to a Pinocchio frame.

    Attributes
    ----------
    name : str
        Segment name ("head", "neck", "thorax", "abdomen", "pelvis", "thigh_R", "shank_R", "foot_R",
        "upperarm_R", "forearm_R", "hand_R" and the ``_L`` ones).
    frame_id : int
        Pinocchio frame the primitive moves with (the body frame of its segment).
    kind : str
        "sphere", "capsule" or "box".
    placement : pin.SE3
        Pose of the primitive in that frame [m]; a capsule's axis is the local z axis, centred at the origin.
    radius : float
        Radius of a sphere or capsule [m]; 0 for a box.
    length : float
        Capsule: distance between its two end-sphere centres [m]; 0 otherwise.
    half_extents : np.ndarray
        Box half-extents along the placement's local axes [m], shape (3,); zeros otherwise.
    """

    name: str
    frame_id: int
    kind: str
    placement: pin.SE3
    radius: float = 0.0
    length: float = 0.0
    half_extents: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.kind not in PRIMITIVE_KINDS:
            raise ValueError(f"CollisionPrimitive {self.name!r}: kind {self.kind!r} not in {PRIMITIVE_KINDS}")
        extents = np.array(self.half_extents, dtype=float).reshape(3)
        extents.setflags(write=False)
        object.__setattr__(self, "half_extents", extents)

    def to_dict(self) -> dict[str, object]:
        """JSON-able description in SI units (placement as translation [m] and rotation matrix)."""
        return {
            "name": self.name,
            "frame_id": self.frame_id,
            "kind": self.kind,
            "translation_m": self.placement.translation.tolist(),
            "rotation": self.placement.rotation.tolist(),
            "radius_m": self.radius,
            "length_m": self.length,
            "half_extents_m": self.half_extents.tolist(),
        }


def _box(name: str, frame_id: int, lo: np.ndarray, hi: np.ndarray) -> CollisionPrimitive:
    return CollisionPrimitive(
        name, frame_id, "box", pin.SE3(np.eye(3), 0.5 * (lo + hi)), half_extents=0.5 * (hi - lo)
    )


def _capsule(
    name: str, frame_id: int, start: np.ndarray, end: np.ndarray, radius: float
) -> CollisionPrimitive:
    """Build a capsule between two points on the body's y axis (start and end share x and z)."""
    return CollisionPrimitive(
        name,
        frame_id,
        "capsule",
        pin.SE3(_Z_ALONG_Y.copy(), 0.5 * (start + end)),
        radius=float(radius),
        length=float(np.linalg.norm(end - start)),
    )


def _section_radius(lo: np.ndarray, hi: np.ndarray) -> float:
    """Mean of the anterior-posterior (x) and lateral (z) half-extents of a mesh's bounds [m]."""
    half = 0.5 * (hi - lo)
    return float(0.5 * (half[0] + half[2]))


def build_primitives(
    body_frames: dict[str, int],
    placements: dict[str, np.ndarray],
    mesh_bounds: dict[str, tuple[str, np.ndarray, np.ndarray]],
) -> tuple[CollisionPrimitive, ...]:
    """Build the collision primitives of an (unstretched) pedestrian.

    Parameters
    ----------
    body_frames : dict[str, int]
        Frame id of the body frame carried by each joint, by joint name.
    placements : dict[str, np.ndarray]
        Translation of every joint placement in its parent joint's frame [m], by joint name.
    mesh_bounds : dict[str, tuple[str, np.ndarray, np.ndarray]]
        For each visual geometry: (joint name, lower bound, upper bound) in that joint's frame [m].

    Returns
    -------
    tuple[CollisionPrimitive, ...]
        Head, neck, thorax, abdomen, pelvis, then each limb segment right and left.
    """

    def bounds(geometry: str) -> tuple[np.ndarray, np.ndarray]:
        return mesh_bounds[geometry][1], mesh_bounds[geometry][2]

    origin = np.zeros(3)
    prims = []
    lo, hi = bounds("middle_head_0")
    head_frame = body_frames["middle_cervical_Y"]
    prims.append(
        CollisionPrimitive(
            "head", head_frame, "sphere", pin.SE3(np.eye(3), 0.5 * (lo + hi)), radius=_section_radius(lo, hi)
        )
    )
    neck_lo, neck_hi = bounds("middle_head_1")
    neck_top = np.array([0.0, max(lo[1], 0.5 * (neck_hi[1] - neck_lo[1])), 0.0])
    prims.append(_capsule("neck", head_frame, origin, neck_top, 0.5 * (neck_hi[0] - neck_lo[0])))
    prims.append(_box("thorax", body_frames["middle_thoracic_Y"], *bounds("middle_thorax_0")))
    prims.append(_box("abdomen", body_frames["middle_lumbar_X"], *bounds("middle_abdomen_0")))
    prims.append(_box("pelvis", body_frames["root_joint"], *bounds("middle_pelvis_0")))
    for side, s in (("right", "R"), ("left", "L")):
        limbs = (
            ("thigh", "hip_Y", "knee_Z", "upperleg_0"),
            ("shank", "knee_Z", "ankle_Z", "lowerleg_0"),
            ("upperarm", "shoulder_Y", "elbow_Z", "upperarm_1"),
            ("forearm", "elbow_Y", "wrist_Z", "lowerarm_0"),
        )
        for name, joint, child, mesh in limbs:
            radius = _section_radius(*bounds(f"{side}_{mesh}"))
            end = placements[f"{side}_{child}"]
            prims.append(_capsule(f"{name}_{s}", body_frames[f"{side}_{joint}"], origin, end, radius))
        prims.append(_box(f"foot_{s}", body_frames[f"{side}_ankle_X"], *bounds(f"{side}_foot_0")))
        prims.append(_box(f"hand_{s}", body_frames[f"{side}_wrist_X"], *bounds(f"{side}_hand_0")))
    return tuple(prims)


def stretch_primitive(primitive: CollisionPrimitive, factor: float, axis: int = 1) -> CollisionPrimitive:
    """Stretch a primitive with its body by ``factor`` along body axis ``axis`` (y: the segment's length).

    The centre moves with the stretch; a capsule along y gets ``length * factor`` (radius unchanged, the
    segment gets longer, not thicker); a box gets its y extent scaled; a sphere keeps its radius.
    """
    if factor == 1.0:
        return primitive  # frozen: the unstretched primitive serves as it is
    diagonal = np.ones(3)
    diagonal[axis] = factor
    stretch = np.diag(diagonal)
    placement = pin.SE3(primitive.placement.rotation.copy(), stretch @ primitive.placement.translation)
    axes = stretch @ primitive.placement.rotation  # images of the local axes
    gains = np.linalg.norm(axes, axis=0)
    if primitive.kind == "capsule":
        length = primitive.length * float(gains[2])
        half = primitive.half_extents
    elif primitive.kind == "box":
        length = 0.0
        half = primitive.half_extents * gains
    else:
        length, half = 0.0, primitive.half_extents
    return CollisionPrimitive(
        primitive.name, primitive.frame_id, primitive.kind, placement, primitive.radius, length, half
    )
