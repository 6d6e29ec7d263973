"""Pedestrian posture by inverse kinematics to the posture table (procedure section 3).

Package data: ``data/postures.csv``, the posture table (THUMS postures 1-11, GHBMC postures 1-3).
"""

from pedcert.posture.collision import CollisionPrimitive
from pedcert.posture.errors import PostureInputError, PostureSolverError, TargetsNotMetError
from pedcert.posture.landmarks import LANDMARK_NAMES
from pedcert.posture.pedestrian import SCALE_GROUPS, Pedestrian

__all__ = [
    "LANDMARK_NAMES",
    "SCALE_GROUPS",
    "CollisionPrimitive",
    "Pedestrian",
    "PostureInputError",
    "PostureSolverError",
    "TargetsNotMetError",
]
