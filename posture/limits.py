"""Limit reporting of a posture solve: the limits a solution lies on, and the error naming missed targets.

:func:`active_limits` lists, by name, the joints at a limit and the free scale factors at a bound (within
1e-9: the loop of :mod:`~pedcert.posture.levenberg_marquardt` projects onto the bounds, so a binding bound
is met exactly). :func:`shortfall_error` builds the :class:`~pedcert.posture.errors.TargetsNotMetError` of a
result with targets out of tolerance: each missed target with requested, best reachable and shortfall
(:func:`~pedcert.posture.result.shortfall_message`), then those limits and the fixed scale factors, the
likely reasons a target is out of reach.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from pedcert.posture.errors import TargetsNotMetError
from pedcert.posture.result import PostureResult, shortfall_message

__all__ = ["active_limits", "shortfall_error"]


def active_limits(
    joint_names: Sequence[str],
    angles: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    free_scales: Mapping[str, float],
    scale_bounds: tuple[float, float],
) -> tuple[str, ...]:
    """Return the joint limits and scale bounds a solution lies on (within 1e-9), by name.

    Parameters
    ----------
    joint_names : Sequence[str]
        Joint names, one per angle.
    angles, lower, upper : np.ndarray
        Joint angles and their limits [rad], shape (joints,).
    free_scales : Mapping[str, float]
        The free scale factors by group (fixed ones are not bounds).
    scale_bounds : tuple[float, float]
        Bounds of the free scale factors [-].

    Returns
    -------
    tuple[str, ...]
        ``"<joint> at lower|upper limit <deg> deg"`` for each joint on a limit, in joint order, then
        ``"scale <group> at bound <factor>"`` for each factor on a bound.
    """
    limits = [
        f"{name} at {'lower' if angle - lo <= 1e-9 else 'upper'} limit "
        f"{math.degrees(lo if angle - lo <= 1e-9 else hi):.0f} deg"
        for name, angle, lo, hi in zip(joint_names, angles, lower, upper, strict=True)
        if angle - lo <= 1e-9 or hi - angle <= 1e-9
    ]
    lo_s, hi_s = scale_bounds
    limits += [
        f"scale {group} at bound {value:.3f}"
        for group, value in free_scales.items()
        if not lo_s + 1e-9 < value < hi_s - 1e-9
    ]
    return tuple(limits)


def shortfall_error(
    result: PostureResult, limits: Sequence[str], fixed: Mapping[str, float]
) -> TargetsNotMetError | None:
    """Return the error for a result with targets out of tolerance, or None if every target is met.

    Parameters
    ----------
    result : PostureResult
        The best posture found.
    limits : Sequence[str]
        The active limits (:func:`active_limits`), named in the message as the ones that bind.
    fixed : Mapping[str, float]
        The fixed scale factors, named in the message (they may be why a target is out of reach).

    Returns
    -------
    TargetsNotMetError or None
        Message: each missed target (worst first) with requested, reachable and shortfall, then the limits
        and fixed factors; ``shortfalls`` by target, and ``result`` kept for inspection.
    """
    missed = tuple(res for res in result.residuals if not res.ok)
    if not missed:
        return None
    extra = f"; limits reached: {', '.join(limits)}" if limits else ""
    if fixed:
        extra += f"; fixed scale factors {fixed}"
    return TargetsNotMetError(
        shortfall_message(result.targets, missed, extra),
        result.targets,
        {res.name: (res.requested, res.achieved, res.residual) for res in missed},
        result,
    )
