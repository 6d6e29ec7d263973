"""Stage 3 of the time stepper: compliant forces (foam, passive joint resistance) and the contact Jacobian.

Foam: every probe pressed into a foam region gets the GV layer model's normal force,
:func:`pedcert.corridors.layer_force` on the probe's cylinder (:class:`pedcert.corridors.Impactor`), without
its end stop (the compaction end stop at depth OF is a rigid contact of stage 2). The loading or unloading
branch follows from each probe's largest deflection in its region (kept in the step state), so the foam's
hysteresis is kept. The foam force enters explicitly as ``tau_foam = J_n^T F_n``, mapped to joint space
through the contact Jacobian (:func:`contact_jacobian`: the rows n, t1, t2 of each contact point's velocity
relative to the ground or the vehicle, from Pinocchio's frame Jacobians), and its Coulomb friction (bounded by
``mu F_n dt``) is a friction-only contact of stage 4's solve.

Joint resistance (:mod:`pedcert.impact.joint_resistance`): :func:`joint_terms` evaluates the law at the
state; :func:`joint_forces` gives the explicit force ``tau_spring - b`` and the implicit tangent
``dt C + dt^2 K`` (diagonal) that stage 4 (:mod:`pedcert.impact.step_solve`) adds to the iteration matrix,
so the damping and stiffness (and stiff joint stops) are treated implicitly. :func:`compliant_forces`
assembles both and the step's full contact set (:class:`CompliantForces`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pedcert.impact.joint_resistance import JointTerms
from pedcert.impact.step_contacts import ContactCandidates, ContactSet, rigid_target
from pedcert.impact.step_context import StepContext, StepState
from pedcert.impact.step_dynamics import Dynamics

__all__ = ["CompliantForces", "compliant_forces", "contact_jacobian", "joint_forces", "joint_terms"]


@dataclass(slots=True)
class CompliantForces:
    """Stage 3 (:func:`compliant_forces`): the explicit forces and the contact set of the step.

    Attributes
    ----------
    force : np.ndarray
        ``tau_spring - b`` (joint resistance without its damping, minus the bias) (nv,).
    diag : np.ndarray
        Implicit joint tangent ``dt C + dt^2 K`` (diagonal) (nv,).
    tau_foam : np.ndarray
        Generalised foam force ``J_n^T F_n`` (nv,).
    terms : JointTerms or None
        The joint resistance terms at the state.
    contacts : ContactSet or None
        All contacts of the step (ground, rigid, foam, end stops), None if there are none.
    jac : np.ndarray or None
        (3C, nv) contact Jacobian.
    foam_forces : list[list[float]] or None
        Foam force (x, z) per region [N].
    head_foam : list[float] or None
        Foam force (x, z) on the head [N].
    """

    force: np.ndarray
    diag: np.ndarray
    tau_foam: np.ndarray
    terms: JointTerms | None
    contacts: ContactSet | None
    jac: np.ndarray | None
    foam_forces: list[list[float]] | None
    head_foam: list[float] | None


def joint_terms(context: StepContext, state: StepState) -> JointTerms | None:
    """Passive joint resistance at the state (None for free joints)."""
    joints = context.joints
    return joints.evaluate(state.q, state.v) if joints is not None else None


def joint_forces(
    context: StepContext, state: StepState, bias: np.ndarray, terms: JointTerms | None
) -> tuple[np.ndarray, np.ndarray]:
    """Explicit force ``tau_spring - b`` and the implicit tangent ``dt C + dt^2 K`` (diagonal).

    The joint damping torque is left out of the explicit force: it enters through the tangent. The tangent
    is cached in ``state`` while the joint law returns the same (read-only) tangent arrays.
    """
    dt = context.dt
    force = -bias
    diag = np.zeros(context.nv)
    if terms is not None:
        force = force + terms.torque - terms.damping_torque
        if terms.damping is not state.tangent_key[0] or terms.stiffness is not state.tangent_key[1]:
            # The tangent arrays are shared (read-only) while no joint is in a stop: reuse.
            state.tangent_key = (terms.damping, terms.stiffness)
            state.tangent_diag = dt * terms.damping + dt * dt * terms.stiffness
        diag = state.tangent_diag
    return force, diag


def compliant_forces(
    context: StepContext,
    state: StepState,
    dynamics: Dynamics,
    candidates: ContactCandidates | None,
    terms: JointTerms | None,
) -> CompliantForces:
    """Joint resistance, the foam forces of the candidates and the contact set with its Jacobian.

    Updates the foam's deflection memory in ``state`` (``max_deflection``, ``deflection_region``) for
    every foam candidate; ``candidates`` is left unchanged.
    """
    force, diag = joint_forces(context, state, dynamics.bias, terms)
    tau_foam = np.zeros(context.nv)
    contacts = jac = foam_forces = head_foam = None
    if candidates is not None:
        found = _foam_contacts(context, state, candidates)
        if found.probe:
            contacts = found
            jac = contact_jacobian(context, contacts, dynamics.origins.tolist())
            if contacts.foam is not None:
                tau_foam, foam_forces, head_foam = _foam_generalised(context, contacts, jac)
    return CompliantForces(force, diag, tau_foam, terms, contacts, jac, foam_forces, head_foam)


def _foam_contacts(context: StepContext, state: StepState, candidates: ContactCandidates) -> ContactSet:
    """Layer-model forces of the foam candidates (hysteresis memory in ``state``); all contacts in order."""
    dt = context.dt
    layer_force, impactors, region_params = context.layer_force, context.impactors, context.region_params
    max_deflection, deflection_region = state.max_deflection, state.deflection_region
    foam_rows = []
    for i, point, directions, region, depth in candidates.foam_hits:
        if deflection_region[i] != region:
            max_deflection[i] = 0.0
        deflection_region[i] = region
        peak = max_deflection[i] = max(max_deflection[i], depth)
        if depth > 0:
            fn = layer_force(region_params[region], depth, peak, impactors[i], include_end_stop=False)
            if fn > 0:
                foam_rows.append((i, point, directions, region, fn))
    contacts = candidates.contacts
    if not (foam_rows or candidates.stops):
        return contacts
    contacts = contacts.copy()
    friction = context.settings.friction
    if foam_rows:
        start = len(contacts.probe)
        for i, point, directions, region, fn in foam_rows:
            contacts.add(i, point, directions, 2, region, 0.0, friction, friction * fn * dt, fn)
        contacts.foam = (start, start + len(foam_rows))
    for i, point, directions, region, stop_gap in candidates.stops:
        contacts.add(i, point, directions, 3, region, rigid_target(stop_gap, dt, context.settings), friction)
    return contacts


def contact_jacobian(context: StepContext, contacts: ContactSet, origins: list) -> np.ndarray:
    """Contact-frame Jacobian rows (n, t1, t2 per contact) of the relative velocity, shape (3C, nv).

    ``origins`` are the probe frames' origins (lists); the frame Jacobians are read from ``context.data``
    (joint Jacobians of stage 1).
    """
    model, data, probes, stack = context.model, context.data, context.probes, context.jacobian_stack
    frame_index = context.frame_index
    slots = [frame_index[i] for i in contacts.probe]
    for f in set(slots):
        stack[f] = pin.getFrameJacobian(
            model, data, probes.frame_ids[f], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
    # Velocity of the contact point: v_o + w x r, so d . v = d . v_o + (r x d) . w for a direction d:
    # one 6-vector (d, r x d) per direction contracts the frame Jacobian (C, 6, nv) directly.
    weights: list[float] = []  # flat (C, 3, 6): a flat list converts to an array far faster than nested ones
    for (px, py, pz), slot, axes in zip(contacts.point, slots, contacts.directions, strict=True):
        ox, oy, oz = origins[slot]
        rx, ry, rz = px - ox, py - oy, pz - oz
        for dx, dy, dz in axes:
            weights += (dx, dy, dz, ry * dz - rz * dy, rz * dx - rx * dz, rx * dy - ry * dx)
    n = len(slots)
    weights_array = np.fromiter(weights, float, 18 * n).reshape(n, 3, 6)
    rows = np.einsum("cdk,ckv->cdv", weights_array, stack[slots])
    ng = contacts.n_ground
    if ng < len(slots):  # relative to the vehicle (+x)
        rows[ng:, :, context.iv_vehicle] -= [[axis[0] for axis in axes] for axes in contacts.directions[ng:]]
    return rows.reshape(-1, model.nv)


def _foam_generalised(context: StepContext, contacts: ContactSet, jac: np.ndarray) -> tuple:
    """Generalised foam force ``J_n^T F_n`` and the foam force (x, z) per region and on the head."""
    f0, f1 = contacts.foam
    fn = np.array(contacts.normal_force[f0:f1])
    tau_foam = jac[3 * f0 : 3 * f1 : 3].T @ fn
    head_list = context.head_list
    head_sum = None
    foam_forces = [[0.0, 0.0] for _ in range(context.n_regions)]
    for c in range(f0, f1):
        (nx, _, nz), force_n = contacts.directions[c][0], contacts.normal_force[c]
        fx, fz = nx * force_n, nz * force_n
        acc = foam_forces[contacts.region[c]]
        acc[0] += fx
        acc[1] += fz
        if head_list[contacts.probe[c]]:
            head_sum = [fx, fz] if head_sum is None else [head_sum[0] + fx, head_sum[1] + fz]
    return tau_foam, foam_forces, head_sum
