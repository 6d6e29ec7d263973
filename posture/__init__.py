"""Pedestrian posture by inverse kinematics to the posture table (procedure section 3).

Typical use::

    from pedcert.posture import posture_targets, solve_posture

    result = solve_posture(posture_targets("THUMS", 3))  # the reference posture
    print(result.table())  # requested, achieved and residual of every target
    result.save_json("posture.json")

Modules: :mod:`~pedcert.posture.pedestrian` (the model), :mod:`~pedcert.posture.landmarks`,
:mod:`~pedcert.posture.collision`, :mod:`~pedcert.posture.targets` (the posture table),
:mod:`~pedcert.posture.conventions` (how each target is measured), :mod:`~pedcert.posture.solver` (the IK,
with :mod:`~pedcert.posture.residuals`, :mod:`~pedcert.posture.levenberg_marquardt` and
:mod:`~pedcert.posture.limits`),
:mod:`~pedcert.posture.result`, :mod:`~pedcert.posture.plot`, :mod:`~pedcert.posture.cli`, and
:mod:`~pedcert.posture.sizes` (the pedestrian sizes 6YO, AF05, AM50, AM95 and their posture targets).

Package data: ``data/postures.csv``, the posture table (THUMS postures 1-11, GHBMC postures 1-3).
"""

from pedcert.posture.collision import CollisionPrimitive
from pedcert.posture.conventions import TARGET_DEFINITIONS, measure_targets
from pedcert.posture.errors import PostureInputError, PostureSolverError, TargetsNotMetError
from pedcert.posture.landmarks import LANDMARK_NAMES
from pedcert.posture.pedestrian import MASS_GROUPS, SCALE_GROUPS, BodyAdjustment, Pedestrian
from pedcert.posture.result import PostureResult, TargetResidual, load_posture
from pedcert.posture.sizes import (
    DEFAULT_SIZE,
    SIZE_NAMES,
    SIZES,
    PedestrianSize,
    get_size,
    parse_sizes,
    size_pedestrian,
    size_posture,
    size_targets,
)
from pedcert.posture.solver import SolverOptions, solve_posture
from pedcert.posture.targets import (
    TARGET_COLUMNS,
    PostureTargets,
    parse_posture_id,
    parse_posture_ids,
    posture_table,
    posture_targets,
    read_targets_csv,
)

__all__ = [
    "DEFAULT_SIZE",
    "LANDMARK_NAMES",
    "MASS_GROUPS",
    "SCALE_GROUPS",
    "SIZES",
    "SIZE_NAMES",
    "TARGET_COLUMNS",
    "TARGET_DEFINITIONS",
    "BodyAdjustment",
    "CollisionPrimitive",
    "Pedestrian",
    "PedestrianSize",
    "PostureInputError",
    "PostureResult",
    "PostureSolverError",
    "PostureTargets",
    "SolverOptions",
    "TargetResidual",
    "TargetsNotMetError",
    "get_size",
    "load_posture",
    "measure_targets",
    "parse_posture_id",
    "parse_posture_ids",
    "parse_sizes",
    "posture_table",
    "posture_targets",
    "read_targets_csv",
    "size_pedestrian",
    "size_posture",
    "size_targets",
    "solve_posture",
]
