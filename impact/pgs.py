"""Frictional contact impulses at the velocity level: projected Gauss-Seidel (PGS) on the Delassus matrix.

Each contact ``i`` has three rows in the contact frame (normal ``n``, tangents ``t1``, ``t2``) of the relative
velocity ``u = J v``. After the step, with impulses ``lambda``,

    u+ = u_free + G lambda,      G = J M^-1 J^T (the Delassus matrix),

and each contact satisfies its law:

- a *rigid* contact (ground, compaction end stop, windscreen, roof): Signorini at the velocity level with a
  speculative target, ``u_n+ >= target_n``, ``lambda_n >= 0``, complementary; Coulomb friction
  ``|lambda_t| <= mu lambda_n`` with maximal dissipation (the tangential velocity is opposed);
- a *friction-only* contact (a foam contact, whose normal force is compliant and already applied): Coulomb
  friction with the fixed bound ``|lambda_t| <= mu F_n dt``.

PGS sweeps the contacts, solving each block exactly (normal first, then the tangential pair with its 2x2
block), and projects onto the cone; it is warm-started from the previous step's impulses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ContactProblem", "solve_pgs"]


@dataclass(frozen=True)
class ContactProblem:
    """One step's contact problem, ``m`` contacts.

    Attributes
    ----------
    delassus : np.ndarray
        G = J M^-1 J^T, shape (3m, 3m), rows ordered (n, t1, t2) per contact.
    free_velocity : np.ndarray
        J v_free [m/s], shape (3m,).
    target : np.ndarray
        Lower bound of the normal velocity after the step [m/s], shape (m,) (ignored for friction-only).
    mu : np.ndarray
        Friction coefficient per contact [-], shape (m,).
    rigid : np.ndarray
        True for a rigid (unilateral) contact, False for friction-only, shape (m,).
    bound : np.ndarray
        Friction-only contacts: the fixed impulse bound mu F_n dt [N s], shape (m,).
    """

    delassus: np.ndarray
    free_velocity: np.ndarray
    target: np.ndarray
    mu: np.ndarray
    rigid: np.ndarray
    bound: np.ndarray


def solve_pgs(
    problem: ContactProblem,
    warm_start: np.ndarray | None = None,
    max_sweeps: int = 60,
    tolerance: float = 1e-7,
) -> tuple[np.ndarray, int]:
    """Solve the contact problem by projected Gauss-Seidel.

    Parameters
    ----------
    problem
        The contact problem.
    warm_start
        Initial impulses [N s], shape (3m,), or None for zero.
    max_sweeps
        Largest number of sweeps over the contacts.
    tolerance
        Stop when no impulse changed by more than this [N s] in a sweep.

    Returns
    -------
    impulses : np.ndarray
        Contact impulses [N s], shape (3m,), (n, t1, t2) per contact.
    sweeps : int
        Sweeps done.
    """
    g = problem.delassus
    m = len(problem.mu)
    lam = np.zeros(3 * m) if warm_start is None else np.array(warm_start, dtype=float)
    u = problem.free_velocity + g @ lam
    diag_n = np.maximum(np.diag(g)[0::3], 1e-12)
    tangent_inverse = []
    for i in range(m):
        block = g[3 * i + 1 : 3 * i + 3, 3 * i + 1 : 3 * i + 3]
        tangent_inverse.append(np.linalg.inv(block + 1e-12 * np.eye(2)))
    target = problem.target
    mu = problem.mu
    rigid = problem.rigid
    bound = problem.bound
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):  # noqa: B007 (the count is returned)
        change = 0.0
        for i in range(m):
            r = 3 * i
            if rigid[i]:
                old_n = lam[r]
                new_n = max(0.0, old_n - (u[r] - target[i]) / diag_n[i])
                if new_n != old_n:
                    delta = new_n - old_n
                    lam[r] = new_n
                    u += g[:, r] * delta
                    change = max(change, abs(delta))
                limit = mu[i] * new_n
            else:
                limit = bound[i]
            old_t = lam[r + 1 : r + 3].copy()
            new_t = old_t - tangent_inverse[i] @ u[r + 1 : r + 3]
            norm = float(np.hypot(new_t[0], new_t[1]))
            if norm > limit:
                new_t *= limit / norm if norm > 0 else 0.0
            delta_t = new_t - old_t
            if delta_t[0] != 0.0 or delta_t[1] != 0.0:
                lam[r + 1 : r + 3] = new_t
                u += g[:, r + 1 : r + 3] @ delta_t
                change = max(change, float(np.max(np.abs(delta_t))))
        if change < tolerance:
            break
    return lam, sweeps
