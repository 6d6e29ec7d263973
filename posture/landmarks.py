"""Anatomical landmarks of the pedestrian, one Pinocchio frame each.

Every landmark is an operational frame (``pin.FrameType.OP_FRAME``) added to the model, attached to the body
that carries it, with the identity orientation of that body. Offsets are given in the body frame of the
``human`` model of example-robot-data (at the neutral configuration every body frame has x anterior, y up
along the segment, z to the right of the pedestrian). They are computed from the joint placements, the
inertias and the bounds of the visual meshes, so they follow any rescaling (stature, mass, segment factors).

Definitions (side ``R``/``L`` or ``_R``/``_L``; "joint centre" is the origin of that Pinocchio joint):

========== ================ ========================================================================
name       body             definition
========== ================ ========================================================================
HC         head             head centre of gravity: the centre of mass of the head body (inertia lever)
C1         head             centre of the atlas, 6.5/7 of the cervical column above its base (below)
C7         head             centre of C7, 0.5/7 of the cervical column above its base
T12        thorax           centre of T12, 0.5/12 of the thoracic column above its base (below)
AC_R, AC_L pelvis           acetabulum centres = hip joint centres (placement of the ``*_hip_Z`` joint)
AC         pelvis           midpoint of AC_R and AC_L
knee_*     thigh            femoral epicondyle midpoint = knee joint centre (origin of ``*_knee_Z``)
KR, KL     thigh            patella centre: 20 mm proximal and 0.75 x the thigh mesh's anterior
                            half-depth anterior of the knee centre (project assumption)
MR, ML     shank            inter-malleolar point = ankle joint centre (origin of ``*_ankle_Z``)
heel_*     foot             rearmost sole point: rear and bottom bounds of the foot mesh, in the foot's
                            mid-plane (z of the foot mesh's centre)
sole_*     foot             centre of the sole: bottom of the foot mesh, centre of its x and z bounds
shoulder_* clavicle         shoulder point = glenohumeral joint centre (origin of ``*_shoulder_Z``)
elbow_*    upper arm        humeral epicondyle midpoint = elbow joint centre (origin of ``*_elbow_Z``)
styloid_*  forearm          ulnar styloid: wrist joint centre (origin of ``*_wrist_Z``) shifted 20 mm
                            medially (project assumption; no effect on the sagittal-plane angles)
========== ================ ========================================================================

Vertebra centres along the spine chain. The model's spine has three joints: ``middle_lumbar`` (L5/S1, at
the pelvis origin), ``middle_thoracic`` (T12/L1) and ``middle_cervical`` (C7/T1). The thoracic column runs
from the T12/L1 joint to the C7/T1 joint along the thorax body's y axis and is divided into 12 vertebrae of
equal height: T12's centre lies half a vertebra above its base. The cervical column runs from the C7/T1
joint along the head body's y axis up to the occipital condyles, taken 35 mm below HC (project assumption,
typical of a 50th-percentile male); it is divided into 7 equal vertebrae: C7's centre half a vertebra
above its base, C1's centre half a vertebra below the condyles. All three vertebra landmarks lie on the
body's y axis through the joint centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LANDMARK_NAMES", "LandmarkDefinition", "landmark_definitions"]

#: Every landmark, in the order of the contract (pedcert.impact relies on these names).
LANDMARK_NAMES: tuple[str, ...] = (
    "HC",
    "C1",
    "C7",
    "T12",
    "AC",
    "AC_R",
    "AC_L",
    "KR",
    "KL",
    "knee_R",
    "knee_L",
    "MR",
    "ML",
    "heel_R",
    "heel_L",
    "sole_R",
    "sole_L",
    "shoulder_R",
    "shoulder_L",
    "elbow_R",
    "elbow_L",
    "styloid_R",
    "styloid_L",
)

#: Occipital condyles below the head centre of gravity [m] (project assumption).
CONDYLES_BELOW_HC = 0.035
#: Patella centre proximal of the knee centre [m] (project assumption).
PATELLA_PROXIMAL = 0.020
#: Patella centre anterior of the knee centre, as a fraction of the thigh mesh's anterior half-depth [-].
PATELLA_ANTERIOR_FRACTION = 0.75
#: Ulnar styloid medial of the wrist joint centre [m] (project assumption).
STYLOID_MEDIAL = 0.020


@dataclass(frozen=True)
class LandmarkDefinition:
    """Where a landmark sits: the Pinocchio joint whose body carries it and the offset in that body frame.

    Attributes
    ----------
    name : str
        Landmark name (one of :data:`LANDMARK_NAMES`).
    joint : str
        Name of the Pinocchio joint whose body carries the landmark.
    offset : np.ndarray
        Position in that joint's frame [m], shape (3,).
    description : str
        The anatomical definition, one line.
    """

    name: str
    joint: str
    offset: np.ndarray
    description: str


def _side(model_side: str) -> str:
    return "R" if model_side == "right" else "L"


def landmark_definitions(
    placements: dict[str, np.ndarray],
    head_com: np.ndarray,
    mesh_bounds: dict[str, tuple[str, np.ndarray, np.ndarray]],
) -> tuple[LandmarkDefinition, ...]:
    """Compute every landmark's body and offset from the model's geometry.

    Parameters
    ----------
    placements : dict[str, np.ndarray]
        Translation of every joint placement in its parent joint's frame [m], by joint name.
    head_com : np.ndarray
        Centre of mass of the head body in the ``middle_cervical_Y`` frame [m].
    mesh_bounds : dict[str, tuple[str, np.ndarray, np.ndarray]]
        For each visual geometry: (joint name, lower bound, upper bound) in that joint's frame [m].

    Returns
    -------
    tuple[LandmarkDefinition, ...]
        One definition per landmark, in the order of :data:`LANDMARK_NAMES`.
    """
    defs: dict[str, LandmarkDefinition] = {}

    def add(name: str, joint: str, offset: np.ndarray, description: str) -> None:
        defs[name] = LandmarkDefinition(name, joint, np.asarray(offset, dtype=float).copy(), description)

    # Head and spine.
    add("HC", "middle_cervical_Y", head_com, "head centre of gravity (head body's centre of mass)")
    column = head_com[1] - CONDYLES_BELOW_HC
    add("C7", "middle_cervical_Y", [0.0, 0.5 / 7 * column, 0.0], "C7 centre, 0.5/7 up the cervical column")
    add("C1", "middle_cervical_Y", [0.0, 6.5 / 7 * column, 0.0], "C1 centre, 6.5/7 up the cervical column")
    thoracic = placements["middle_cervical_Z"][1]
    add(
        "T12",
        "middle_thoracic_Y",
        [0.0, 0.5 / 12 * thoracic, 0.0],
        "T12 centre, 0.5/12 up the thoracic column",
    )
    # Pelvis.
    hip_r, hip_l = placements["right_hip_Z"], placements["left_hip_Z"]
    add("AC_R", "root_joint", hip_r, "right acetabulum centre (right hip joint centre)")
    add("AC_L", "root_joint", hip_l, "left acetabulum centre (left hip joint centre)")
    add("AC", "root_joint", 0.5 * (hip_r + hip_l), "midpoint of the acetabulum centres")
    for side in ("right", "left"):
        s = _side(side)
        knee = placements[f"{side}_knee_Z"]
        add(f"knee_{s}", f"{side}_hip_Y", knee, f"{side} femoral epicondyle midpoint (knee joint centre)")
        anterior = mesh_bounds[f"{side}_upperleg_0"][2][0]
        patella = knee + np.array([PATELLA_ANTERIOR_FRACTION * anterior, PATELLA_PROXIMAL, 0.0])
        add(f"K{s}", f"{side}_hip_Y", patella, f"{side} patella centre (anterior of the knee centre)")
        add(f"M{s}", f"{side}_knee_Z", placements[f"{side}_ankle_Z"], f"{side} inter-malleolar point")
        _, lo, hi = mesh_bounds[f"{side}_foot_0"]
        mid = 0.5 * (lo + hi)
        add(f"heel_{s}", f"{side}_ankle_X", [lo[0], lo[1], mid[2]], f"{side} heel (rearmost sole point)")
        add(f"sole_{s}", f"{side}_ankle_X", [mid[0], lo[1], mid[2]], f"{side} sole centre")
        add(
            f"shoulder_{s}",
            f"{side}_clavicle_joint_X",
            placements[f"{side}_shoulder_Z"],
            f"{side} shoulder point (glenohumeral joint centre)",
        )
        add(
            f"elbow_{s}",
            f"{side}_shoulder_Y",
            placements[f"{side}_elbow_Z"],
            f"{side} humeral epicondyle midpoint (elbow joint centre)",
        )
        # Medial is towards the body's midline: -z (left) for the right arm, +z for the left arm.
        medial = np.array([0.0, 0.0, -STYLOID_MEDIAL if side == "right" else STYLOID_MEDIAL])
        add(
            f"styloid_{s}",
            f"{side}_elbow_Y",
            placements[f"{side}_wrist_Z"] + medial,
            f"{side} ulnar styloid (20 mm medial of the wrist joint centre)",
        )
    return tuple(defs[name] for name in LANDMARK_NAMES)
