"""Errors of the posture subsystem.

Each refines the project's base classes (:mod:`pedcert.errors`), so callers can catch the subsystem's error,
the project's, or the builtin (``ValueError`` / ``RuntimeError``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pedcert.errors import InputError, SolverError

if TYPE_CHECKING:  # pragma: no cover
    from pedcert.posture.targets import PostureTargets

__all__ = ["PostureInputError", "PostureSolverError", "TargetsNotMetError"]


class PostureInputError(InputError):
    """A posture input (targets, table cell, scale factor, configuration) is invalid."""


class PostureSolverError(SolverError):
    """The inverse kinematics failed numerically (no convergence, non-finite residuals)."""


class TargetsNotMetError(PostureSolverError):
    """The solve converged, but some targets are out of tolerance: the posture is not reachable.

    Attributes
    ----------
    targets : PostureTargets
        The requested targets.
    shortfalls : dict[str, tuple[float, float, float]]
        For each missed target: (requested, achieved, residual = achieved - requested), in mm or deg.
    result : Any
        The best :class:`~pedcert.posture.result.PostureResult` found, kept for inspection (not a valid
        posture).
    """

    def __init__(
        self,
        message: str,
        targets: PostureTargets,
        shortfalls: dict[str, tuple[float, float, float]],
        result: Any = None,
    ) -> None:
        super().__init__(message)
        self.targets = targets
        self.shortfalls = shortfalls
        self.result = result
