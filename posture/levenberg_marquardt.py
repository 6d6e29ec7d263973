"""A bounded Levenberg-Marquardt loop for two-tier least squares: pure numerics on callables.

The problem: minimise the merit ``|rho|^2 / 2 + |c|^2 / (2 eps)`` of a residual ``r = [c; rho]`` over
coordinates ``x`` within bounds ``lower <= x <= upper``, where the constraint rows ``c`` weigh ``1/eps``
times more than the second tier ``rho`` (the "stance tier": in the posture solve, the natural upright
stance that chooses among the postures meeting the targets). The state is opaque to the loop: it sees only
the callables ``residuals(state, jacobian)``, ``coordinates(state)`` and ``retract(state, delta)`` (for the
posture, :class:`~pedcert.posture.residuals.PostureVariables`), so it knows nothing of the model.

Method (:func:`levenberg_marquardt`): Gauss-Newton steps of the weighted sum with Levenberg-Marquardt
damping (Nocedal & Wright, *Numerical Optimization*, 2nd ed., 2006, section 10.3), solved in the augmented
form of the quadratic penalty, ``[[Jr'Jr + mu (1 + diag), Jc'], [Jc, -eps I]]`` (ibid., section 17.1):
well conditioned despite the ``1/eps`` weight ratio, and a least-squares compromise when the constraints
are incompatible. The damping ``mu`` (proximal, on the stance tier only; :data:`DAMPING`) limits how far
one step moves along the constraints' null space; a trust region (:data:`MAX_STEP` per variable) caps
the step. Bounds are handled with an active set: variables on a bound that the step would push through it
are frozen and the step recomputed, then the step is projected onto the bounds. A backtracking line search
halves it (up to 10 times) until the merit decreases. The loop stops once every constraint row is below
:data:`CONSTRAINT_DONE` and the stance tier changes by less than :data:`STANCE_DONE` of itself per
iteration, or when it stalls, finds no descent, or reaches ``max_iterations``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from pedcert.posture.errors import PostureSolverError

__all__ = [
    "CONSTRAINT_DONE",
    "CONSTRAINT_EPS",
    "DAMPING",
    "MAX_STEP",
    "STANCE_DONE",
    "LevenbergMarquardtRun",
    "levenberg_marquardt",
]

#: Default weight of the stance tier relative to the constraint tier [-].
CONSTRAINT_EPS = 1e-8
#: Default convergence threshold: every (weighted) constraint row below this [-] ...
CONSTRAINT_DONE = 0.1
#: ... and the stance tier changed by less than this fraction in the last iteration [-].
STANCE_DONE = 1e-3
#: Default proximal damping of the stance tier: limits how far one step moves along the constraints' null
#: space [-].
DAMPING = 0.1
#: Default largest step of one iteration in any variable [units of the coordinates].
MAX_STEP = 0.5
#: A state of :func:`levenberg_marquardt` (for the posture: ``(q, scales)``).
_State = TypeVar("_State")


def _penalty_step(
    jc: np.ndarray,
    jr: np.ndarray,
    c: np.ndarray,
    rho: np.ndarray,
    mu: float,
    eps: float,
    at_lo: np.ndarray,
    at_hi: np.ndarray,
) -> np.ndarray:
    """Levenberg-Marquardt step of ``|rho|^2 + |c|^2 / eps`` on the variables free of their bounds.

    The normal equations are solved in their augmented form
    ``[[Jr'Jr + mu (1 + diag), Jc'], [Jc, -eps I]] [d; y] = -[Jr' rho; c]``, which is well conditioned
    although the constraint tier weighs ``1/eps`` times more than the stance tier: the constraints are met to
    machine precision when they can be, and in the least-squares sense when they cannot (incompatible
    constraints). Variables on a bound that the step would push through it are frozen and the step recomputed.
    """
    nc = len(c)
    mask = np.ones(jc.shape[1], dtype=bool)
    delta = np.zeros(jc.shape[1])
    for _pass in range(8):
        n = int(mask.sum())
        hess = jr[:, mask].T @ jr[:, mask]
        hess[np.diag_indices(n)] += mu * (1.0 + np.diag(hess))
        kkt = np.block([[hess, jc[:, mask].T], [jc[:, mask], -eps * np.eye(nc)]])
        rhs = -np.concatenate([jr[:, mask].T @ rho, c])
        sol = np.linalg.solve(kkt, rhs)
        delta[:] = 0.0
        delta[mask] = sol[:n]
        outward = mask & ((at_lo & (delta < 0)) | (at_hi & (delta > 0)))
        if not outward.any():
            break
        mask &= ~outward
    return delta


@dataclass(frozen=True)
class LevenbergMarquardtRun(Generic[_State]):
    """Outcome of :func:`levenberg_marquardt`.

    Attributes
    ----------
    state : _State
        The last accepted state (the start if no step was accepted).
    residual : np.ndarray
        The weighted residual at ``state`` (constraint rows first).
    iterations : int
        Iterations run (the last one may have found no descent).
    merits : tuple[float, ...]
        The merit ``|rho|^2 / 2 + |c|^2 / (2 eps)`` at the start and after every accepted step (decreasing).
    stop : str
        Why the loop ended: "converged" (constraints met, stance tier settled), "stalled" (negligible
        decrease or step), "no_descent" (the line search found no decrease) or "max_iterations".
    """

    state: _State
    residual: np.ndarray
    iterations: int
    merits: tuple[float, ...]
    stop: str


def levenberg_marquardt(
    residuals: Callable[[_State, bool], tuple[np.ndarray, np.ndarray | None]],
    coordinates: Callable[[_State], np.ndarray],
    retract: Callable[[_State, np.ndarray], _State],
    start: _State,
    lower: np.ndarray,
    upper: np.ndarray,
    n_constraints: int,
    *,
    max_iterations: int,
    eps: float = CONSTRAINT_EPS,
    damping: float = DAMPING,
    max_step: float = MAX_STEP,
    constraint_done: float = CONSTRAINT_DONE,
    stance_done: float = STANCE_DONE,
) -> LevenbergMarquardtRun[_State]:
    """Minimise ``|rho|^2 / 2 + |c|^2 / (2 eps)`` within bounds: damped Gauss-Newton steps, line search.

    Each iteration takes a :func:`_penalty_step` (variables on a bound it would cross frozen), shortens it to
    at most ``max_step`` in any variable, clips it to the bounds and halves it until the merit decreases
    (:func:`_line_search`).

    Parameters
    ----------
    residuals : callable
        ``residuals(state, jacobian)``: the weighted residual ``r = [c; rho]`` (constraint rows first) and,
        if ``jacobian``, its Jacobian with respect to the coordinates (else None).
    coordinates : callable
        ``coordinates(state)``: the bounded coordinates ``x`` of a state, shape (n,).
    retract : callable
        ``retract(state, delta)``: the state at ``x + delta``, projected onto the bounds.
    start : _State
        Start state.
    lower, upper : np.ndarray
        Bounds of ``x``, shape (n,); +-inf for none.
    n_constraints : int
        Number of constraint rows ``c`` at the head of the residual.
    max_iterations : int
        Largest number of iterations (at least 1).
    eps, damping, max_step : float
        Weight of the stance tier relative to the constraints, proximal damping of the stance tier, and
        largest change of any variable in one iteration.
    constraint_done, stance_done : float
        Converged when every constraint row is below ``constraint_done`` and ``|rho|^2`` changed by at
        most ``stance_done`` times itself in the last iteration.

    Returns
    -------
    LevenbergMarquardtRun
        Final state and residual, iterations, merit history and the reason for stopping.

    Raises
    ------
    PostureSolverError
        If the residual at the start of an iteration is not finite.
    """
    nc = n_constraints

    def merit(r: np.ndarray) -> float:
        return 0.5 * float(r[nc:] @ r[nc:]) + 0.5 / eps * float(r[:nc] @ r[:nc])

    state = start
    r, jac = residuals(state, True)
    current = merit(r)
    merits = [current]
    stance = 0.5 * float(r[nc:] @ r[nc:])
    iterations, stop = 0, "max_iterations"
    for iterations in range(1, max_iterations + 1):
        if not np.isfinite(current):
            raise PostureSolverError(f"non-finite residual at iteration {iterations}")
        assert jac is not None
        x = coordinates(state)
        at_lo = x - lower <= 1e-12
        at_hi = upper - x <= 1e-12
        delta = _penalty_step(jac[:nc], jac[nc:], r[:nc], r[nc:], damping, eps, at_lo, at_hi)
        # Trust region (largest change per variable), then projection onto the bounds.
        delta *= min(1.0, max_step / max(float(np.max(np.abs(delta))), 1e-300))
        delta = np.clip(x + delta, lower, upper) - x
        found = _line_search(residuals, retract, merit, state, delta, current)
        if found is None:
            stop = "no_descent"
            break
        trial, new_merit, alpha = found
        decrease = current - new_merit
        state, current = trial, new_merit
        merits.append(current)
        r, jac = residuals(state, True)
        if decrease <= 1e-12 * current or alpha * np.max(np.abs(delta)) < 1e-10:
            stop = "stalled"
            break
        # Converged enough: constraints far inside tolerance, the stance tier no longer changing.
        stance_new = 0.5 * float(r[nc:] @ r[nc:])
        settled = abs(stance - stance_new) <= stance_done * stance_new
        if np.max(np.abs(r[:nc])) < constraint_done and settled:
            stop = "converged"
            break
        stance = stance_new
    return LevenbergMarquardtRun(state, r, iterations, tuple(merits), stop)


def _line_search(
    residuals: Callable[[_State, bool], tuple[np.ndarray, np.ndarray | None]],
    retract: Callable[[_State, np.ndarray], _State],
    merit: Callable[[np.ndarray], float],
    state: _State,
    delta: np.ndarray,
    current: float,
) -> tuple[_State, float, float] | None:
    """Backtrack along ``delta``: halve it (up to 10 times) until the merit drops below ``current``.

    Parameters
    ----------
    residuals, retract : callable
        As for :func:`levenberg_marquardt`.
    merit : callable
        Merit of a residual vector.
    state : _State
        Current state.
    delta : np.ndarray
        Full step in the coordinates.
    current : float
        Merit at ``state``.

    Returns
    -------
    tuple or None
        ``(new state, its merit, step fraction)``, or None if no fraction decreases the merit.
    """
    alpha = 1.0
    for _ in range(10):
        trial = retract(state, alpha * delta)
        r_new, _ = residuals(trial, False)
        new_merit = merit(r_new)
        if np.isfinite(new_merit) and new_merit < current:
            return trial, new_merit, alpha
        alpha *= 0.5
    return None
