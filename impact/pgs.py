"""Frictional contact impulses at the velocity level: projected Gauss-Seidel (PGS) on the Delassus matrix.

Each contact ``i`` has three rows in the contact frame (normal ``n``, tangents ``t1``, ``t2``) of the relative
velocity ``u = J v``. After the step, with impulses ``lambda``,

    u+ = u_free + G lambda,      G = J M^-1 J^T (the Delassus matrix),

and each contact satisfies its law:

- a *rigid* contact (the ground): Signorini at the velocity level with a
  speculative target, ``u_n+ >= target_n``, ``lambda_n >= 0``, complementary; Coulomb friction
  ``|lambda_t| <= mu lambda_n`` with maximal dissipation (the tangential velocity is opposed);
- a *soft* contact (a compliant contact whose force is integrated linearly implicitly: the tissue-vehicle
  contacts of :mod:`pedcert.impact.step_forces`): the normal impulse is ``lambda_n = max(0, a - b u_n+)``
  (force, stiffness and damping of the contact linearised over the step), Coulomb friction
  ``|lambda_t| <= mu lambda_n``. Given the other impulses, the row's equation with ``u_n+ = u_n + G_nn
  (lambda_n - lambda_n_old)`` is solved exactly, ``lambda_n = max(0, (a - b u_n + b G_nn lambda_n_old) / (1 +
  b G_nn))``: a regularised (compliant) constraint, as in soft-constraint solvers (E. Catto, "Soft
  constraints", GDC 2011; the constraint force mixing of ODE and MuJoCo);
- a *friction-only* contact (a contact whose normal force is already applied): Coulomb friction with the
  fixed bound ``|lambda_t| <= bound``.

PGS sweeps the contacts, solving each block exactly (normal first, then the tangential pair with its 2x2
block), and projects onto the cone; it is warm-started from the previous step's impulses.

Why not pin 4.1's ``PGSConstraintSolver``/``ADMMConstraintSolver``: their Python ``solve`` takes a Delassus
operator plus a vector of ``PointContactConstraintModel`` (joint-attached points with a friction cone) and
their datas. Here the contact set changes every step (points slide over the profile, probes enter and leave
the front), some contacts are against a moving body's curved surface rather than a fixed joint point, and the
compliant vehicle contacts are soft rows (their force linearised over the step), which that interface does not
express. The Delassus matrix is built from Pinocchio's CRBA and frame Jacobians, and
this small solver (a few to twenty contacts) works on it directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TOLERANCE", "ContactProblem", "solve_pgs"]

#: Default stopping tolerance of the sweeps: no impulse changed by more than this in a sweep [N s].
TOLERANCE = 1e-6


@dataclass(frozen=True)
class ContactProblem:
    """One step's contact problem, ``m`` contacts.

    Attributes
    ----------
    delassus : np.ndarray
        G = J M^-1 J^T, shape (3m, 3m), rows ordered (n, t1, t2) per contact.
    free_velocity : np.ndarray
        J v_free [m/s], shape (3m,).
    target : np.ndarray or list of float
        Lower bound of the normal velocity after the step [m/s], shape (m,) (ignored for friction-only).
    mu : np.ndarray or list of float
        Friction coefficient per contact [-], shape (m,).
    rigid : np.ndarray or list of bool
        True for a rigid (unilateral) contact, False for friction-only, shape (m,).
    bound : np.ndarray or list of float
        Friction-only contacts: the fixed impulse bound mu F_n dt [N s], shape (m,).
    soft_a, soft_b : np.ndarray or list of float or None
        Soft contacts (the non-rigid ones, when given): ``lambda_n = max(0, a - b u_n+)``, ``a`` [N s] and
        ``b`` [N s^2/m], shape (m,). None: the non-rigid contacts are friction-only.

    The per-contact fields may be plain lists (the integrator assembles them so): the solver works on
    Python floats either way.
    """

    delassus: np.ndarray
    free_velocity: np.ndarray
    target: np.ndarray | list[float]
    mu: np.ndarray | list[float]
    rigid: np.ndarray | list[bool]
    bound: np.ndarray | list[float]
    soft_a: np.ndarray | list[float] | None = None
    soft_b: np.ndarray | list[float] | None = None


def _floats(values) -> list:
    """Return the Python scalars of an array or a sequence as a list."""
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


def solve_pgs(
    problem: ContactProblem,
    warm_start: np.ndarray | None = None,
    max_sweeps: int = 60,
    tolerance: float = TOLERANCE,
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
    m = len(problem.mu)
    g = problem.delassus.tolist()  # small problems: plain Python floats beat numpy's per-call overhead
    lam = [0.0] * (3 * m) if warm_start is None else [float(x) for x in warm_start]
    u = (problem.free_velocity + problem.delassus @ np.asarray(lam)).tolist()
    n_rows = 3 * m
    cols = g  # G is symmetric: its rows are its columns
    inv_t = []
    for i in range(m):
        r = 3 * i
        a, b = g[r + 1][r + 1] + 1e-12, g[r + 1][r + 2]
        c, d = g[r + 2][r + 1], g[r + 2][r + 2] + 1e-12
        det = a * d - b * c
        inv_t.append((d / det, -b / det, -c / det, a / det))
    diag_n = [max(g[3 * i][3 * i], 1e-12) for i in range(m)]
    target, mu, rigid, bound = (
        _floats(problem.target),
        _floats(problem.mu),
        _floats(problem.rigid),
        _floats(problem.bound),
    )
    soft = problem.soft_a is not None
    soft_a = _floats(problem.soft_a) if soft else None
    soft_b = _floats(problem.soft_b) if soft else None
    rows = range(n_rows)
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):  # noqa: B007 (the count is returned)
        change = 0.0
        for i in range(m):
            r = 3 * i
            if rigid[i] or soft:
                old_n = lam[r]
                if rigid[i]:
                    new_n = old_n - (u[r] - target[i]) / diag_n[i]
                else:
                    b_i = soft_b[i]
                    g_nn = diag_n[i]
                    new_n = (soft_a[i] - b_i * u[r] + b_i * g_nn * old_n) / (1.0 + b_i * g_nn)
                if new_n < 0.0:
                    new_n = 0.0
                delta = new_n - old_n
                if delta != 0.0:
                    lam[r] = new_n
                    col = cols[r]
                    u = [u[k] + col[k] * delta for k in rows]
                    if abs(delta) > change:
                        change = abs(delta)
                limit = mu[i] * new_n
            else:
                limit = bound[i]
            t1, t2 = lam[r + 1], lam[r + 2]
            if limit <= 0.0 and t1 == 0.0 and t2 == 0.0:
                continue
            u1, u2 = u[r + 1], u[r + 2]
            a, b, c, d = inv_t[i]
            n1 = t1 - (a * u1 + b * u2)
            n2 = t2 - (c * u1 + d * u2)
            norm = (n1 * n1 + n2 * n2) ** 0.5
            if norm > limit:
                scale = limit / norm if norm > 0.0 else 0.0
                n1 *= scale
                n2 *= scale
            d1, d2 = n1 - t1, n2 - t2
            if d1 != 0.0 or d2 != 0.0:
                lam[r + 1], lam[r + 2] = n1, n2
                c1, c2 = cols[r + 1], cols[r + 2]
                u = [u[k] + c1[k] * d1 + c2[k] * d2 for k in rows]
                delta = max(abs(d1), abs(d2))
                if delta > change:
                    change = delta
        if change < tolerance:
            break
    return np.array(lam), sweeps
