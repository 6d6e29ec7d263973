"""The integrator's stages one by one (context, dynamics, contacts, compliant forces, solve, records).

Small configuration: the neutral pedestrian placed in front of the FC vehicle (bumper just touching, both
feet on the ground), default time step, the calibrated joint resistance and the published foam.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from pedcert.corridors import Impactor, layer_force
from pedcert.impact.integrator import IntegratorSettings, RawRun, integrate, step
from pedcert.impact.placement import place_pedestrian, probe_positions, vehicle_clearance
from pedcert.impact.simulation import default_joint_resistance
from pedcert.impact.step_contacts import detect_contacts
from pedcert.impact.step_context import build_context, initial_state, stepping
from pedcert.impact.step_dynamics import kinematics_dynamics
from pedcert.impact.step_forces import compliant_forces, joint_terms
from pedcert.impact.step_records import finished, record_state, record_step
from pedcert.impact.step_solve import solve_step
from pedcert.impact.system import ImpactSystem
from pedcert.impact.vehicle import GenericVehicle
from pedcert.posture import Pedestrian

DT = 2e-4
SPEED = 40 / 3.6


@pytest.fixture(scope="module")
def vehicle():
    return GenericVehicle.load("FC")


@pytest.fixture(scope="module")
def system(vehicle):
    return ImpactSystem.build(Pedestrian.load(), vehicle.test_mass)


@pytest.fixture(scope="module")
def placement(system, vehicle):
    return place_pedestrian(system, system.pedestrian.neutral(), vehicle)


@pytest.fixture(scope="module")
def joints(system, placement):
    return default_joint_resistance().bind(system.model, placement.q)


@pytest.fixture(scope="module")
def make_context(system, vehicle, joints):
    def make(t_end=0.01, with_joints=True, **settings):
        return build_context(
            system,
            vehicle,
            t_end,
            IntegratorSettings(dt=DT, **settings),
            joints if with_joints else None,
            vehicle.foam_parameters(),
            layer_force,
            Impactor,
        )

    return make


def _start(system, placement, shift=0.0, v=None):
    """Configuration with the vehicle moved ``shift`` [m] towards the pedestrian, and a velocity."""
    q = placement.q.copy()
    q[system.iq_vehicle] += shift
    if v is None:
        v = np.zeros(system.model.nv)
        v[system.iv_vehicle] = SPEED
    return q, v


def _stages_up_to_forces(context, state):
    dynamics = kinematics_dynamics(context, state)
    terms = joint_terms(context, state)
    candidates = detect_contacts(context, state, dynamics) if context.settings.contacts else None
    return dynamics, terms, candidates, compliant_forces(context, state, dynamics, candidates, terms)


def _foam_force_on(forces, probe):
    """The foam normal force [N] on one probe (0 without a foam contact); at most one foam contact each."""
    contacts = forces.contacts
    found = [
        c
        for c, (p, kind) in enumerate(zip(contacts.probe, contacts.kind, strict=True))
        if (p, kind) == (probe, 2)
    ]
    assert len(found) <= 1
    return contacts.normal_force[found[0]] if found else 0.0


# ---------------------------------------------------------------- stage 1
def test_dynamics_stage_is_pinocchio_crba_rnea_and_probe_positions(system, placement, make_context):
    context = make_context()
    rng = np.random.default_rng(1)
    v = rng.normal(scale=0.5, size=system.model.nv)
    q, _ = _start(system, placement)
    state = initial_state(context, q, v)
    dynamics = kinematics_dynamics(context, state)
    model = system.model
    data = model.createData()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T  # symmetric whatever triangle pinocchio fills
    np.testing.assert_allclose(dynamics.mass, mass, rtol=1e-13, atol=1e-12)
    bias = pin.rnea(model, data, q, v, np.zeros(model.nv))
    np.testing.assert_allclose(dynamics.bias, bias, rtol=1e-12, atol=1e-9)
    gravity_only = pin.computeGeneralizedGravity(model, data, q)
    assert not np.allclose(dynamics.bias, gravity_only, atol=1e-3)  # the velocity terms are there
    np.testing.assert_allclose(dynamics.points, probe_positions(system, q), atol=1e-12)
    pin.framesForwardKinematics(model, data, q)
    for slot, frame in zip(context.sensor_slot, system.sensor_frames.values(), strict=True):
        np.testing.assert_allclose(dynamics.placements[slot, :3, 3], data.oMf[frame].translation, atol=1e-12)


# ---------------------------------------------------------------- stage 2
def test_detection_finds_the_feet_on_the_ground_and_the_bumper(system, placement, vehicle, make_context):
    context = make_context()
    names = system.probes.primitive
    bumper = vehicle.region_names.index("bumper")
    found = {}
    for shift in (0.0, 0.01, -0.5):
        state = initial_state(context, *_start(system, placement, shift))
        found[shift] = detect_contacts(context, state, kinematics_dynamics(context, state))
    for candidates in found.values():  # the vehicle does not change the ground contacts
        contacts = candidates.contacts
        ground = contacts.probe[: contacts.n_ground]
        assert {names[i] for i in ground} == {"foot_L", "foot_R"}
        assert contacts.kind[: contacts.n_ground] == [0] * len(ground)
        assert max(abs(t) for t in contacts.target[: contacts.n_ground]) < 1e-9  # standing: gap 0
    # t = 0: the bumper just touches the right thigh (placement), within the margin but not pressed in.
    touching = {(names[i], region): depth for i, _, _, region, depth in found[0.0].foam_hits}
    assert touching[("thigh_R", bumper)] == pytest.approx(0.0, abs=2e-6)
    # 1 cm further: the thigh is 1 cm in (the bumper's normal is close to -x).
    pressed = [(i, depth) for i, _, _, region, depth in found[0.01].foam_hits if region == bumper]
    i, depth = max(pressed, key=lambda hit: hit[1])
    assert names[i] == "thigh_R"
    clearance, _ = vehicle_clearance(
        vehicle, probe_positions(system, placement.q), system.probes.radius, placement.x_vehicle + 0.01
    )
    assert depth == pytest.approx(-clearance[i], abs=1e-9)
    assert depth == pytest.approx(0.01, abs=1e-4)
    # Half a metre back: nothing of the vehicle is near.
    far = found[-0.5]
    assert far.foam_hits == [] and far.stops == [] and far.head_touch is None
    assert len(far.contacts.probe) == far.contacts.n_ground
    # Lifted 3 mm (inside the 6 mm speculative margin): the feet are ground contacts that may close within
    # the step (target -gap / dt); lifted 1 cm: none.
    assert context.margin == pytest.approx(0.006)
    lift = {}
    for height in (0.003, 0.01):
        q, v = _start(system, placement, -0.5)
        q[:3] += system.model.jointPlacements[1].rotation.T @ [0.0, 0.0, height]  # world z
        state = initial_state(context, q, v)
        lift[height] = detect_contacts(context, state, kinematics_dynamics(context, state)).contacts
    lifted = lift[0.003]
    assert {names[i] for i in lifted.probe} == {"foot_L", "foot_R"} and lifted.n_ground == len(lifted.probe)
    np.testing.assert_allclose(lifted.target, -0.003 / DT, rtol=1e-9)
    assert lift[0.01].probe == []


# ---------------------------------------------------------------- stage 3
def test_compliant_forces_foam_layer_model_with_hysteresis(system, placement, vehicle, make_context):
    context = make_context()
    bumper = vehicle.region_names.index("bumper")
    params = vehicle.foam_parameters()["bumper"]
    probes = system.probes
    # Not pressed in (5 mm clear, within the margin): no foam force, no foam contact.
    state = initial_state(context, *_start(system, placement, -0.005))
    _, _, candidates, forces = _stages_up_to_forces(context, state)
    assert candidates.foam_hits  # a candidate ...
    assert forces.foam_forces is None and not np.any(forces.tau_foam)  # ... without force
    assert 2 not in forces.contacts.kind
    # 1 cm in, then back to 0.5 cm in: loading, then the unloading branch from the 1 cm peak.
    state = initial_state(context, *_start(system, placement, 0.01))
    _, _, candidates, loaded = _stages_up_to_forces(context, state)
    i, depth = max(((i, d) for i, _, _, r, d in candidates.foam_hits if r == bumper), key=lambda h: h[1])
    impactor = Impactor(radius=float(probes.radius[i]), length=float(probes.width[i]))
    expected = layer_force(params, depth, depth, impactor, include_end_stop=False)
    assert expected > 10.0  # [N] a real force at 1 cm
    assert _foam_force_on(loaded, i) == pytest.approx(expected, rel=1e-12)
    assert state.max_deflection[i] == depth and state.deflection_region[i] == bumper
    state.q = _start(system, placement, 0.005)[0]
    _, _, candidates, unloaded = _stages_up_to_forces(context, state)
    shallow = next(d for p, _, _, r, d in candidates.foam_hits if p == i and r == bumper)
    force = _foam_force_on(unloaded, i)
    assert state.max_deflection[i] == depth  # the peak is remembered
    assert force == pytest.approx(
        layer_force(params, shallow, depth, impactor, include_end_stop=False), rel=1e-12
    )
    assert force < layer_force(params, shallow, shallow, impactor, include_end_stop=False)  # hysteresis
    # The memory belongs to its region: a probe whose peak was reached in another region loads afresh.
    state.deflection_region[i] = vehicle.region_names.index("grill")
    _, _, _, reloaded = _stages_up_to_forces(context, state)
    assert state.max_deflection[i] == shallow and state.deflection_region[i] == bumper
    assert _foam_force_on(reloaded, i) == pytest.approx(
        layer_force(params, shallow, shallow, impactor, include_end_stop=False), rel=1e-12
    )


def test_foam_generalised_force_does_the_power_of_the_contact_forces(system, placement, make_context):
    # tau_foam . v = sum of F_n n . (velocity of the contact point relative to the vehicle), for any v.
    context = make_context()
    rng = np.random.default_rng(2)
    q, _ = _start(system, placement, 0.01)
    v = rng.normal(size=system.model.nv)
    state = initial_state(context, q, v)
    _, _, _, forces = _stages_up_to_forces(context, state)
    model, data = system.model, system.model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    contacts = forces.contacts
    f0, f1 = contacts.foam
    power = 0.0
    for c in range(f0, f1):
        i = contacts.probe[c]
        frame = system.probes.frame_ids[system.probes.frame_index[i]]
        twist = pin.getFrameVelocity(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        r = np.asarray(contacts.point[c]) - data.oMf[frame].translation
        velocity = twist.linear + np.cross(twist.angular, r) - [v[system.iv_vehicle], 0.0, 0.0]
        power += contacts.normal_force[c] * np.dot(contacts.directions[c][0], velocity)
    assert abs(power) > 1.0
    assert forces.tau_foam @ v == pytest.approx(power, rel=1e-9)


def test_compliant_forces_joint_resistance_terms(system, placement, make_context):
    context = make_context(contacts=False)
    rng = np.random.default_rng(3)
    q, _ = _start(system, placement)
    state = initial_state(context, q, rng.normal(size=system.model.nv))
    dynamics, terms, _, forces = _stages_up_to_forces(context, state)
    assert np.any(terms.torque) and np.any(terms.damping_torque)
    np.testing.assert_allclose(forces.force, -dynamics.bias + terms.torque - terms.damping_torque, atol=1e-12)
    np.testing.assert_allclose(forces.diag, DT * terms.damping + DT**2 * terms.stiffness, rtol=1e-15)
    free = make_context(contacts=False, with_joints=False)
    free_state = initial_state(free, state.q, state.v)
    dynamics, terms, _, forces = _stages_up_to_forces(free, free_state)
    assert terms is None
    np.testing.assert_array_equal(forces.force, -dynamics.bias)
    np.testing.assert_array_equal(forces.diag, 0.0)


# ---------------------------------------------------------------- stage 4
def test_solve_without_contacts_is_the_implicit_joint_solve(system, placement, make_context):
    context = make_context(contacts=False)
    rng = np.random.default_rng(4)
    q, _ = _start(system, placement)
    state = initial_state(context, q, rng.normal(scale=0.3, size=system.model.nv))
    dynamics, _, _, forces = _stages_up_to_forces(context, state)
    solution = solve_step(context, state, dynamics, forces)
    assert solution.impulses is None and solution.warm == {}
    np.testing.assert_array_equal(solution.v_new, solution.v_free)
    lhs = (dynamics.mass + np.diag(forces.diag)) @ solution.v_new
    rhs = dynamics.mass @ state.v + DT * (forces.force + forces.tau_foam)
    assert np.max(np.abs(lhs - rhs)) < 1e-10 * np.max(np.abs(rhs))
    explicit = np.linalg.solve(dynamics.mass, rhs)
    assert np.max(np.abs(explicit - solution.v_new)) > 1e-6  # the implicit joint terms matter
    np.testing.assert_array_equal(solution.q_new, pin.integrate(system.model, state.q, solution.v_new * DT))


def test_solve_with_ground_contact_stops_the_approach(system, placement, make_context):
    context = make_context()
    q, v = _start(system, placement, -0.5)  # the vehicle far away: ground contacts only
    v[system.iv_vehicle] = 0.0
    data = system.model.createData()
    pin.forwardKinematics(system.model, data, q)
    v[:3] = data.oMi[1].rotation.T @ [0.2, 0.0, -1.0]  # the free flyer's linear velocity is in its frame
    state = initial_state(context, q, v)
    dynamics, _, _, forces = _stages_up_to_forces(context, state)
    ng = forces.contacts.n_ground
    assert ng == len(forces.contacts.probe) >= 2
    solution = solve_step(context, state, dynamics, forces)
    normal_rows = forces.jac[0 : 3 * ng : 3]
    assert np.all(normal_rows @ solution.v_free < -0.5)  # without impulses the feet go into the ground
    u_n = normal_rows @ solution.v_new
    assert np.all(u_n >= np.asarray(forces.contacts.target[:ng]) - 1e-3), u_n
    lam = np.asarray(solution.lam).reshape(-1, 3)
    assert np.all(lam[:, 0] >= 0.0) and lam[:, 0].sum() > 1.0
    assert np.all(np.hypot(lam[:, 1], lam[:, 2]) <= 0.3 * lam[:, 0] + 1e-12)  # Coulomb cone
    assert set(solution.warm) == {(i, 0) for i in forces.contacts.probe}


# ---------------------------------------------------------------- stage 5
def test_records_add_up_the_works_to_the_kinetic_energy_change(system, placement, vehicle, make_context):
    context = make_context()
    state = initial_state(context, *_start(system, placement))
    with stepping(context):
        for _ in range(10):  # into the bumper and the feet on the ground
            state = step(context, state)
        k, v, works = state.k, state.v.copy(), list(state.works)
        dynamics = kinematics_dynamics(context, state)
        terms = joint_terms(context, state)
        record_state(context, state, dynamics, terms)
        candidates = detect_contacts(context, state, dynamics)
        forces = compliant_forces(context, state, dynamics, candidates, terms)
        solution = solve_step(context, state, dynamics, forces)
        record_step(context, state, candidates, forces, solution)
    records = context.records
    mass, v_new = dynamics.mass, solution.v_new
    kinetic = 0.5 * v @ mass @ v
    energy = records.energy[k]
    assert energy[0] == pytest.approx(kinetic, rel=1e-12)
    np.testing.assert_array_equal(energy[3:7], works)
    assert energy[7] == pytest.approx(energy[:3].sum() - records.energy[0, :3].sum() - sum(works), abs=1e-9)
    # At fixed M: dKE = v_mid . M (v+ - v) = dt f . v_mid - dt^2 (K v+) . v_mid + the works of the step.
    gained = np.subtract(state.works, works)
    assert gained[0] < 0 and gained[3] < 0  # the foam and the joint damping absorb energy
    v_mid = 0.5 * (v + v_new)
    change = 0.5 * v_new @ mass @ v_new - kinetic
    explicit = DT * forces.force @ v_mid - DT**2 * (terms.stiffness * v_new) @ v_mid
    assert change == pytest.approx(explicit + gained.sum(), rel=1e-9, abs=1e-9)
    # The impulses' work split into normal and friction parts.
    lam = np.asarray(solution.lam).reshape(-1, 3)
    u_mid = (forces.jac @ v_mid).reshape(-1, 3)
    assert gained[1] == pytest.approx(lam[:, 0] @ u_mid[:, 0], rel=1e-12, abs=1e-15)
    assert gained[2] == pytest.approx(np.sum(lam[:, 1:] * u_mid[:, 1:]), rel=1e-12, abs=1e-15)
    assert abs(gained[2]) > 1e-6  # friction did work (the feet and the bumper slide)
    # Force records: impulse / dt per class, plus the foam's normal forces.
    contacts, ng = forces.contacts, forces.contacts.n_ground
    world = np.einsum("cj,cjd->cd", lam, np.asarray(contacts.directions)) / DT
    np.testing.assert_allclose(records.ground[k], world[:ng].sum(axis=0), rtol=1e-12)
    assert records.ground[k, 2] > 0.5 * system.pedestrian_mass() * 9.81  # the ground carries the weight
    f0, f1 = contacts.foam
    foam = np.asarray(contacts.normal_force[f0:f1])[:, None] * np.asarray(contacts.directions)[f0:f1, 0]
    vehicle_total = world[ng:].sum(axis=0) + foam.sum(axis=0)
    np.testing.assert_allclose(records.region[k].sum(axis=0), vehicle_total[[0, 2]], rtol=1e-9)
    bumper = vehicle.region_names.index("bumper")
    assert records.region[k, bumper, 0] > 100.0  # [N] the bumper pushes the pedestrian (+x)


# ---------------------------------------------------------------- composition
def test_stages_composed_for_n_steps_equal_integrate(system, vehicle, placement, joints, make_context):
    n = 60
    q0, v0 = _start(system, placement)
    context = make_context(t_end=n * DT)
    state = initial_state(context, q0, v0)
    with stepping(context):
        while True:
            dynamics = kinematics_dynamics(context, state)
            terms = joint_terms(context, state)
            record_state(context, state, dynamics, terms)
            if finished(context, state):
                break
            candidates = detect_contacts(context, state, dynamics)
            forces = compliant_forces(context, state, dynamics, candidates, terms)
            solution = solve_step(context, state, dynamics, forces)
            record_step(context, state, candidates, forces, solution)
            state.q, state.v, state.warm = solution.q_new, solution.v_new, solution.warm
            state.k += 1
    assert state.k == n
    raw = integrate(
        system,
        vehicle,
        q0,
        v0,
        n * DT,
        IntegratorSettings(dt=DT),
        joints,
        vehicle.foam_parameters(),
        layer_force,
        Impactor,
    )
    records = context.records
    composed = {
        "time": np.arange(n + 1) * DT,
        "sensors": records.sensors,
        "x_vehicle": records.q[:, system.iq_vehicle],
        "v_vehicle": records.v[:, system.iv_vehicle],
        "region_force": records.region,
        "head_force": records.head,
        "head_contact": records.head_contact,
        "ground_force": records.ground,
        "energy": records.energy,
        "q": records.q,
        "v": records.v,
    }
    arrays = [f.name for f in dataclasses.fields(RawRun) if f.name not in ("sensor_names", "region_names")]
    assert sorted(arrays) == sorted(composed)
    for name in arrays:
        assert np.array_equal(getattr(raw, name), composed[name], equal_nan=True), name
    np.testing.assert_array_equal(raw.q[-1], state.q)
    assert np.any(raw.region_force) and np.any(raw.ground_force[:, 2] > 0)  # foam and ground in play
    assert raw.v_vehicle[-1] < raw.v_vehicle[0]  # the vehicle lost momentum to the pedestrian
