"""Impulse-based time stepping of the pedestrian-vehicle system on Pinocchio's dynamics.

One step of length ``dt`` from ``(q, v)`` (semi-implicit, velocity level, Moreau-Jean type):

1. Kinematics, joint Jacobians, the joint-space inertia ``M`` (CRBA) and the bias ``b = C(q, v) v + g(q)``
   (RNEA) from Pinocchio; probe positions from the frame placements.
2. Contact detection, vectorised over all probes: ground plane (``z - r``) and the vehicle's extruded
   midsection (signed distance minus ``r``, region of the closest point).
3. Compliant foam forces on probes pressed into a foam region: the GV layer model
   :func:`pedcert.corridors.layer_force` (loading or unloading branch from each probe's largest deflection,
   so the hysteresis of the foam is kept), without its end stop.
4. Passive joint resistance, implicit: ``(M + dt C + dt^2 K) v_free = M v + dt (tau_spring - b + tau_foam)``.
5. Rigid contacts (ground, compaction end stop at depth OF, windscreen, roof) as unilateral constraints with
   Coulomb friction, plus Coulomb friction of the foam contacts (bounded by ``mu F_n dt``), solved together
   for impulses by projected Gauss-Seidel on the Delassus matrix ``J M~^-1 J^T``
   (:mod:`pedcert.impact.pgs`). Contacts are inelastic; a speculative target ``u_n >= -gap/dt`` lets a
   contact close exactly, and penetration is removed at the rate ``beta gap / dt``.
6. ``v+ = v_free + M~^-1 J^T lambda``, ``q+ = integrate(q, v+ dt)``.

The energy account uses the mid-step velocity ``(v + v+)/2``, so the work of every impulse and force class
adds up exactly to the change of kinetic energy at fixed ``M``: the balance error is the integrator's own
(configuration dependence of ``M`` and gravity over a step, implicit springs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs
from threadpoolctl import threadpool_limits

from pedcert.impact.errors import ImpactInputError, SimulationUnstableError
from pedcert.impact.joint_resistance import BoundJointResistance
from pedcert.impact.pgs import ContactProblem, solve_pgs
from pedcert.impact.system import ImpactSystem
from pedcert.impact.vehicle import FOAM_REGIONS, GenericVehicle

__all__ = ["ENERGY_TERMS", "IntegratorSettings", "RawRun", "integrate"]

#: Columns of the energy account [J]: kinetic, gravitational potential and joint-spring energy (stored), the
#: cumulative work done on the system by the foam (negative: energy absorbed by the foam, its elastic part and
#: its hysteresis), by the rigid contacts' normal impulses (inelastic impacts), by friction (vehicle and
#: ground) and by joint damping, and the balance error ``stored(t) - stored(0) - works(t)``.
ENERGY_TERMS: tuple[str, ...] = (
    "kinetic",
    "potential",
    "joint_spring",
    "work_foam",
    "work_contact_normal",
    "work_friction",
    "work_joint_damping",
    "balance_error",
)


@dataclass(frozen=True)
class IntegratorSettings:
    """Settings of the time stepper.

    Attributes
    ----------
    dt : float
        Time step [s].
    friction : float
        Coulomb friction pedestrian-vehicle [-].
    ground_friction : float
        Coulomb friction pedestrian-ground [-].
    gravity : bool
        Gravity on (procedure section 4).
    baumgarte : float
        Fraction of a penetration removed per step [-].
    max_probe_speed : float
        Speed bound [m/s] used for the speculative contact margin ``max_probe_speed dt + 1 mm``.
    max_depenetration_speed : float
        Largest normal speed [m/s] at which a penetration is pushed out.
    pgs_sweeps : int
        Largest number of PGS sweeps per step.
    contacts : bool
        Contact with ground and vehicle on (off for free-flight checks).
    energy_blowup : float
        Stop when the energy balance error exceeds this fraction of the initial kinetic energy [-].
    """

    dt: float = 1.0e-4
    friction: float = 0.3
    ground_friction: float = 0.3
    gravity: bool = True
    baumgarte: float = 0.2
    max_probe_speed: float = 25.0
    max_depenetration_speed: float = 0.5
    pgs_sweeps: int = 60
    contacts: bool = True
    energy_blowup: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and 1e-6 <= self.dt <= 2e-3):
            raise ImpactInputError(f"time step dt = {self.dt} s is outside 1e-6 to 2e-3 s; pass e.g. 1e-4")
        for name in ("friction", "ground_friction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 2):
                raise ImpactInputError(f"{name} = {value} must lie in 0 to 2")


@dataclass(frozen=True)
class RawRun:
    """Per-step records of an integration (step ``k`` at time ``k dt``; all SI).

    Attributes
    ----------
    time : np.ndarray
        (N,) [s].
    sensors : np.ndarray
        (N, S, 3) sensor positions, global frame [m] (order of ``sensor_names``).
    sensor_names : tuple[str, ...]
        Names of the sensors.
    x_vehicle, v_vehicle : np.ndarray
        (N,) vehicle position [m] and speed [m/s].
    region_force : np.ndarray
        (N, R, 2) contact force (x, z) of each vehicle region on the pedestrian [N].
    region_names : tuple[str, ...]
        Names of the regions.
    head_force : np.ndarray
        (N, 2) vehicle contact force (x, z) on the head [N].
    head_contact : np.ndarray
        (N, 4) first head-vehicle contact point per step (x, z in the vehicle frame [m]) and the head's
        velocity relative to the vehicle (x, z) [m/s]; NaN where the head does not touch.
    ground_force : np.ndarray
        (N, 3) ground reaction on the pedestrian [N].
    energy : np.ndarray
        (N, len(ENERGY_TERMS)) the energy account [J], cumulative works.
    q : np.ndarray
        (N, nq) configurations.
    v : np.ndarray
        (N, nv) velocities.
    """

    time: np.ndarray
    sensors: np.ndarray
    sensor_names: tuple[str, ...]
    x_vehicle: np.ndarray
    v_vehicle: np.ndarray
    region_force: np.ndarray
    region_names: tuple[str, ...]
    head_force: np.ndarray
    head_contact: np.ndarray
    ground_force: np.ndarray
    energy: np.ndarray
    q: np.ndarray
    v: np.ndarray


_EX = np.array([1.0, 0.0, 0.0])
_EY = np.array([0.0, 1.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])
_ZERO3 = (0.0, 0.0, 0.0)


def _targets(gaps: np.ndarray, dt: float, settings: IntegratorSettings) -> np.ndarray:
    """Vectorised :func:`_target`."""
    gaps = np.asarray(gaps, dtype=float)
    push = np.minimum(-settings.baumgarte * gaps / dt, settings.max_depenetration_speed)
    return np.where(gaps >= 0, -gaps / dt, push)


class _HeightBound:
    """Upper bound of the profile height near a vehicle-frame x: a probe above it cannot touch the front.

    ``bound(x)`` is the largest z of the profile over ``[x - reach, x + reach]`` (1 cm bins, the polyline's
    vertices lie closer than that), so a probe of radius <= ``reach`` whose bottom is higher is clear of the
    profile. Outside the profile's x range the bound is -inf (nothing to touch).
    """

    def __init__(self, polyline: np.ndarray, reach: float, step: float = 0.01) -> None:
        self.x0 = float(polyline[:, 0].min()) - reach - step
        n = int(np.ceil((float(polyline[:, 0].max()) + reach + step - self.x0) / step)) + 1
        top = np.full(n, -np.inf)
        np.maximum.at(top, ((polyline[:, 0] - self.x0) / step).astype(int), polyline[:, 1])
        w = int(np.ceil(reach / step)) + 1
        padded = np.concatenate([np.full(w, -np.inf), top, np.full(w, -np.inf)])
        self.top = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1).max(axis=1)
        self.step = step
        # The bins with one -inf bin either side: bin i is entry i + 1, and any i outside maps to -inf.
        self._table = np.concatenate([[-np.inf], self.top, [-np.inf]])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        i = ((x - self.x0) / self.step).astype(int)
        return self._table.take(np.clip(i + 1, 0, len(self._table) - 1))


class _Contacts:
    """The contacts of one step (one entry per contact).

    Contact order: ground, rigid vehicle regions, foam (friction only), compaction end stops.

    A step has a handful of contacts, so they are assembled as Python lists (scalar arithmetic is far
    cheaper than numpy's per-call cost at this size); arrays are built once for the linear algebra.
    """

    __slots__ = (
        "bound",
        "directions",
        "foam",
        "kind",
        "mu",
        "n_ground",
        "normal_force",
        "point",
        "probe",
        "region",
        "rigid",
        "target",
    )

    def __init__(self) -> None:
        self.probe: list[int] = []
        self.point: list[tuple[float, float, float]] = []
        self.directions: list[tuple[tuple[float, float, float], ...]] = []
        self.kind: list[int] = []
        self.region: list[int] = []
        self.target: list[float] = []
        self.mu: list[float] = []
        self.rigid: list[bool] = []
        self.bound: list[float] = []
        self.normal_force: list[float] = []
        self.n_ground = 0
        self.foam: tuple[int, int] | None = None

    def add(self, probe, point, directions, kind, region, target, mu, bound=0.0, normal_force=0.0) -> None:
        self.probe.append(probe)
        self.point.append(point)
        self.directions.append(directions)
        self.kind.append(kind)
        self.region.append(region)
        self.target.append(target)
        self.mu.append(mu)
        self.rigid.append(kind != 2)
        self.bound.append(bound)
        self.normal_force.append(normal_force)


_GROUND_DIRECTIONS = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # normal, tangent 1, tangent 2


def _find_contacts(
    gi,
    points,
    radius,
    hit_probes,
    hit_gap,
    hit_region,
    hit_normal,
    region_is_foam,
    region_params,
    region_offset,
    max_deflection,
    deflection_region,
    layer_force,
    impactors,
    margin,
    settings,
) -> _Contacts:
    """Collect the contacts of one step from the ground candidates ``gi`` and the vehicle hits (lists).

    Updates the foam's deflection memory (``max_deflection``, ``deflection_region``, lists) in place.
    """
    dt = settings.dt
    contacts = _Contacts()
    for i in gi:
        x, y, z = points[i]
        r = radius[i]
        contacts.add(
            i,
            (x, y, z - r),
            _GROUND_DIRECTIONS,
            0,
            -1,
            _target(z - r, dt, settings),
            settings.ground_friction,
        )
    contacts.n_ground = len(gi)
    friction = settings.friction
    foam_rows = []
    stop_rows = []
    for i, gap, region, (nx, nz) in zip(hit_probes, hit_gap, hit_region, hit_normal, strict=True):
        x, y, z = points[i]
        r = radius[i]
        point = (x - r * nx, y, z - r * nz)
        directions = ((nx, 0.0, nz), (0.0, 1.0, 0.0), (nz, 0.0, -nx))
        if not region_is_foam[region]:
            contacts.add(i, point, directions, 1, region, _target(gap, dt, settings), friction)
            continue
        depth = -gap
        if deflection_region[i] != region:
            max_deflection[i] = 0.0
        deflection_region[i] = region
        peak = max_deflection[i] = max(max_deflection[i], depth)
        if depth > 0:
            fn = layer_force(region_params[region], depth, peak, impactors[i], include_end_stop=False)
            if fn > 0:
                foam_rows.append((i, point, directions, region, fn))
        stop_gap = region_offset[region] - depth
        if stop_gap < margin:
            stop_rows.append((i, point, directions, region, stop_gap))
    if foam_rows:
        start = len(contacts.probe)
        for i, point, directions, region, fn in foam_rows:
            contacts.add(i, point, directions, 2, region, 0.0, friction, friction * fn * dt, fn)
        contacts.foam = (start, start + len(foam_rows))
    for i, point, directions, region, stop_gap in stop_rows:
        contacts.add(i, point, directions, 3, region, _target(stop_gap, dt, settings), friction)
    return contacts


def _jacobian(
    contacts: _Contacts, model, data, probes, frame_index, origins, iv_vehicle: int, stack
) -> np.ndarray:
    """Contact-frame Jacobian rows (n, t1, t2 per contact) of the relative velocity, shape (3C, nv).

    ``frame_index`` is the probes' frame slots (a list), ``origins`` the frames' origins (lists),
    ``stack`` a (F, 6, nv) buffer for frame Jacobians.
    """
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
        rows[ng:, :, iv_vehicle] -= [[axis[0] for axis in axes] for axes in contacts.directions[ng:]]
    return rows.reshape(-1, model.nv)


def integrate(
    system: ImpactSystem,
    vehicle: GenericVehicle,
    q0: np.ndarray,
    v0: np.ndarray,
    t_end: float,
    settings: IntegratorSettings,
    joints: BoundJointResistance | None,
    foam: Mapping[str, Any],
    layer_force: Any = None,
    impactor_type: Any = None,
    stop_after_head_contact: float | None = None,
) -> RawRun:
    """Integrate from ``(q0, v0)`` to ``t_end`` [s] and return the per-step records.

    Parameters
    ----------
    system
        The combined model.
    vehicle
        Its vehicle (geometry and regions).
    q0, v0
        Initial configuration and velocity of the combined model.
    t_end
        End time [s].
    settings
        Stepper settings.
    joints
        Bound passive joint resistance, or None for free joints.
    foam
        Region -> ``FoamParameters`` of the foam regions.
    layer_force, impactor_type
        ``pedcert.corridors.layer_force`` and ``Impactor`` (passed in, so this module has no hard import).
    stop_after_head_contact
        Stop this long [s] after the first head-vehicle contact (None: run to ``t_end``).
    """
    model, data = system.model, system.data
    dt = settings.dt
    n_steps = round(t_end / dt) + 1
    nv = model.nv
    probes = system.probes
    radius = probes.radius
    n_probes = probes.count
    iv_vehicle = system.iv_vehicle
    iq_vehicle = system.iq_vehicle
    gravity_backup = model.gravity.linear.copy()
    if not settings.gravity:
        model.gravity.linear = np.zeros(3)
    region_names = vehicle.region_names
    n_regions = len(region_names)
    segment_region = vehicle.region_of_segment(np.arange(vehicle.profile.n_segments))
    region_is_foam = np.array([r in FOAM_REGIONS for r in region_names])
    region_params = [foam.get(r) for r in region_names]
    region_offset = np.array([p.offset if p is not None else np.inf for p in region_params])
    for r, is_foam, p in zip(region_names, region_is_foam, region_params, strict=True):
        if settings.contacts and is_foam and p is None:
            raise ImpactInputError(
                f"no foam parameters for region {r!r}; pass them or use the published ones"
            )
    impactors = (
        [impactor_type(radius=float(radius[i]), length=float(probes.width[i])) for i in range(n_probes)]
        if impactor_type is not None
        else None
    )
    head_probes = np.array([name == "head" for name in probes.primitive])
    head_list = head_probes.tolist()
    sensor_ids = [system.sensor_frames[s] for s in system.sensor_frames]
    sensor_names = tuple(system.sensor_frames)
    # Frames placed every step: the probes' (first, in probe order) and the sensors'. One
    # updateFramePlacement per frame is cheaper than updateFramePlacements plus indexing data.oMf.
    placed_frames = list(dict.fromkeys([*probes.frame_ids, *sensor_ids]))
    n_probe_frames = len(probes.frame_ids)
    sensor_slot = np.array([placed_frames.index(f) for f in sensor_ids], dtype=int)
    frame_placement = pin.updateFramePlacement
    height_bound = _HeightBound(vehicle.profile.polyline, float(np.max(radius)) + 0.05)
    first_knot = vehicle.profile.knots[0]
    profile_length = vehicle.profile.length

    # Records.
    rec_sensors = np.zeros((n_steps, len(sensor_ids), 3))
    rec_region = np.zeros((n_steps, n_regions, 2))
    rec_head = np.zeros((n_steps, 2))
    rec_head_contact = np.full((n_steps, 4), np.nan)
    rec_ground = np.zeros((n_steps, 3))
    rec_energy = np.zeros((n_steps, len(ENERGY_TERMS)))
    rec_q = np.zeros((n_steps, model.nq))
    rec_v = np.zeros((n_steps, nv))

    q = np.array(q0, dtype=float)
    v = np.array(v0, dtype=float)
    max_deflection = [0.0] * n_probes  # per probe: largest foam deflection [m] in deflection_region
    deflection_region = [-1] * n_probes
    radius_list = radius.tolist()
    frame_index = probes.frame_index.tolist()
    region_is_foam_list = region_is_foam.tolist()
    region_offset_list = region_offset.tolist()
    jacobian_stack = np.zeros((len(probes.frame_ids), 6, nv))
    warm: dict[tuple[int, int], np.ndarray] = {}
    works = [0.0, 0.0, 0.0, 0.0]  # foam, contact normal, friction, damping (Python floats)
    e0 = None
    ke0 = None
    head_time = None
    margin = settings.max_probe_speed * dt + 1e-3
    tangent_key: tuple = (None, None)
    tangent_diag = np.zeros(nv)
    # Small dense linear algebra: BLAS threads only add overhead (and contend on shared machines).
    limiter = threadpool_limits(limits=1, user_api="blas")
    try:
        for k in range(n_steps):
            t = k * dt
            pin.computeJointJacobians(model, data, q)
            placements = np.array([frame_placement(model, data, f).homogeneous for f in placed_frames])
            mass = pin.crba(model, data, q)  # pin >= 3: the full symmetric matrix
            bias = pin.nonLinearEffects(model, data, q, v)
            kinetic = 0.5 * float(v @ mass @ v)
            potential = float(pin.computePotentialEnergy(model, data, q)) if settings.gravity else 0.0
            terms = joints.evaluate(q, v) if joints is not None else None
            spring = terms.spring_energy if terms is not None else 0.0
            if e0 is None:
                e0 = kinetic + potential + spring
                ke0 = kinetic
            total = kinetic + potential + spring
            error = total - e0 - sum(works)
            rec_energy[k] = (kinetic, potential, spring, *works, error)
            rec_q[k] = q
            rec_v[k] = v
            rec_sensors[k] = placements[sensor_slot, :3, 3]
            # A finite q.q + v.v means a finite state (NaN and inf propagate); else the full test decides.
            if not math.isfinite(q @ q + v @ v) and not (np.isfinite(q).all() and np.isfinite(v).all()):
                bad = int(np.flatnonzero(~np.isfinite(v))[0]) if not np.all(np.isfinite(v)) else -1
                raise SimulationUnstableError(
                    f"simulation went unstable at t = {t * 1e3:.2f} ms: non-finite state "
                    f"(velocity index {bad}, joint {_joint_of_v(model, bad)}); try a smaller dt",
                    time=t,
                    where=f"velocity index {bad}",
                )
            if abs(error) > settings.energy_blowup * max(ke0, 1.0) + 1e3:
                raise SimulationUnstableError(
                    f"simulation went unstable at t = {t * 1e3:.2f} ms: energy balance error {error:.1f} J "
                    f"(initial kinetic energy {ke0:.1f} J); try a smaller dt",
                    time=t,
                    where="energy balance",
                )
            if head_time is None and k > 0 and (rec_head[k - 1, 0] != 0 or rec_head[k - 1, 1] != 0):
                head_time = t
            late = stop_after_head_contact is not None and head_time is not None
            if k == n_steps - 1 or (late and t >= head_time + stop_after_head_contact):
                n_steps = k + 1
                break

            # --- forces: gravity/bias, joints, foam
            force = -bias
            diag = np.zeros(nv)
            if terms is not None:
                force = force + terms.torque - terms.damping_torque
                if terms.damping is not tangent_key[0] or terms.stiffness is not tangent_key[1]:
                    # The tangent arrays are shared (read-only) while no joint is in a stop: reuse.
                    tangent_key = (terms.damping, terms.stiffness)
                    tangent_diag = dt * terms.damping + dt * dt * terms.stiffness
                diag = tangent_diag
            tau_foam = np.zeros(nv)
            foam_forces = None  # per region (x, z) [N] of the foam, Python floats
            head_touch = None
            contacts = None
            if settings.contacts:
                rot = placements[:n_probe_frames, :3, :3]
                pos = placements[:n_probe_frames, :3, 3]
                points = probes.world_positions(rot, pos)
                pz = points[:, 2]
                bottom = pz - radius
                # Ground: normal +z, tangents x and y.
                gi = (bottom < margin).nonzero()[0]
                ng = len(gi)
                # Vehicle (broad phase: ahead of the front's leading x, under its height bound, within
                # its width; then the exact distance to the profile).
                rel_x = points[:, 0] - q[iq_vehicle]
                near = (
                    (rel_x - radius < margin + 0.02)
                    & (bottom < height_bound(rel_x) + margin)
                    & (np.abs(points[:, 1]) <= vehicle.half_width)
                )
                idx = near.nonzero()[0]
                hits = ()
                if len(idx):
                    dist = vehicle.distance(np.column_stack([rel_x[idx], pz[idx]]))
                    r_idx = radius[idx]
                    clearance = dist.distance - r_idx
                    at_start = (dist.arclength <= 1e-9) & (pz[idx] < first_knot[1])
                    at_end = dist.arclength >= profile_length - 1e-9
                    clearance = np.where(at_start | at_end, np.abs(dist.distance) - r_idx, clearance)
                    hit = (clearance < margin).nonzero()[0]
                    if len(hit):
                        vi, gap = idx[hit], clearance[hit]
                        hits = (
                            vi.tolist(),
                            gap.tolist(),
                            segment_region[dist.segment[hit]].tolist(),
                            dist.normal[hit].tolist(),
                        )
                        heads = head_probes[vi].nonzero()[0]
                        if len(heads):
                            head_touch = dist.closest[hit[heads[gap[heads].argmin()]]]
                if ng or hits:
                    found = _find_contacts(
                        gi.tolist(),
                        points.tolist(),
                        radius_list,
                        *(hits or ((), (), (), ())),
                        region_is_foam_list,
                        region_params,
                        region_offset_list,
                        max_deflection,
                        deflection_region,
                        layer_force,
                        impactors,
                        margin,
                        settings,
                    )
                    if found.probe:
                        contacts = found
                        jac = _jacobian(
                            contacts,
                            model,
                            data,
                            probes,
                            frame_index,
                            pos.tolist(),
                            iv_vehicle,
                            jacobian_stack,
                        )
                        if contacts.foam is not None:
                            f0, f1 = contacts.foam
                            fn = np.array(contacts.normal_force[f0:f1])
                            tau_foam = jac[3 * f0 : 3 * f1 : 3].T @ fn
                            head_sum = None
                            foam_forces = [[0.0, 0.0] for _ in range(n_regions)]
                            for c in range(f0, f1):
                                (nx, _, nz), force_n = contacts.directions[c][0], contacts.normal_force[c]
                                fx, fz = nx * force_n, nz * force_n
                                acc = foam_forces[contacts.region[c]]
                                acc[0] += fx
                                acc[1] += fz
                                if head_list[contacts.probe[c]]:
                                    head_sum = (
                                        [fx, fz] if head_sum is None else [head_sum[0] + fx, head_sum[1] + fz]
                                    )
                            if head_sum is not None:
                                rec_head[k] += head_sum
            # --- implicit solve
            m_tilde = mass.copy()
            m_tilde.flat[:: nv + 1] += diag
            factor, info_chol = dpotrf(m_tilde, lower=0, clean=0)
            if info_chol != 0:
                raise SimulationUnstableError(
                    f"simulation went unstable at t = {t * 1e3:.2f} ms: the iteration matrix is not positive "
                    f"definite (LAPACK dpotrf info {info_chol}); try a smaller dt",
                    time=t,
                    where="iteration matrix",
                )
            rhs = mass @ v + dt * (force + tau_foam)
            v_free = dpotrs(factor, rhs, lower=0)[0]
            impulses = None
            if contacts is not None:
                minv_jt = dpotrs(factor, jac.T, lower=0)[0]
                problem = ContactProblem(
                    delassus=jac @ minv_jt,
                    free_velocity=jac @ v_free,
                    target=contacts.target,
                    mu=contacts.mu,
                    rigid=contacts.rigid,
                    bound=contacts.bound,
                )
                keys = list(zip(contacts.probe, contacts.kind, strict=True))
                start = [x for key in keys for x in warm.get(key, _ZERO3)]
                impulses, _ = solve_pgs(problem, start, max_sweeps=settings.pgs_sweeps)
                v_new = v_free + minv_jt @ impulses
                lam = impulses.tolist()
                warm = {key: lam[3 * c : 3 * c + 3] for c, key in enumerate(keys)}
            else:
                v_new = v_free
                warm = {}
            v_mid = 0.5 * (v + v_new)
            # --- energy account and force records
            works[0] += dt * float(tau_foam @ v_mid)
            if terms is not None:
                works[3] += -dt * float((terms.damping * v_new) @ v_mid)
            if impulses is not None:
                u_mid = jac @ v_mid
                normal_work = impulses[0::3] @ u_mid[0::3]
                friction_work = impulses[1::3] @ u_mid[1::3] + impulses[2::3] @ u_mid[2::3]
                works[1] += float(normal_work)
                works[2] += float(friction_work)
                # Contact forces (impulse / dt) in the world, summed per class in contact order.
                ng = contacts.n_ground  # ground contacts come first
                ground_sum = head_sum = None
                region_sum = [[0.0, 0.0] for _ in range(n_regions)]
                for c, ((nx, ny, nz), (ax, ay, az), (bx, by, bz)) in enumerate(contacts.directions):
                    l0, l1, l2 = lam[3 * c : 3 * c + 3]
                    fx = (l0 * nx + l1 * ax + l2 * bx) / dt
                    fz = (l0 * nz + l1 * az + l2 * bz) / dt
                    if c < ng:
                        fy = (l0 * ny + l1 * ay + l2 * by) / dt
                        if ground_sum is None:
                            ground_sum = [fx, fy, fz]
                        else:
                            ground_sum = [ground_sum[0] + fx, ground_sum[1] + fy, ground_sum[2] + fz]
                        continue
                    acc = region_sum[contacts.region[c]]
                    acc[0] += fx
                    acc[1] += fz
                    if head_list[contacts.probe[c]]:
                        head_sum = [fx, fz] if head_sum is None else [head_sum[0] + fx, head_sum[1] + fz]
                if ground_sum is not None:
                    rec_ground[k] += ground_sum
                if foam_forces is not None:
                    region_sum = [
                        [a[0] + b[0], a[1] + b[1]] for a, b in zip(region_sum, foam_forces, strict=True)
                    ]
                rec_region[k] = region_sum
                if head_sum is not None:
                    rec_head[k] += head_sum
            elif foam_forces is not None:
                rec_region[k] = foam_forces
            if head_touch is not None:
                point = head_touch
                head_frame = system.sensor_frames["HC"]
                jh = pin.getFrameJacobian(model, data, head_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                vel = jh[:3] @ v
                rec_head_contact[k] = (point[0], point[1], vel[0] - v[iv_vehicle], vel[2])
            q = pin.integrate(model, q, v_new * dt)
            v = v_new
    finally:
        model.gravity.linear = gravity_backup
        limiter.restore_original_limits()
    sl = slice(0, n_steps)
    return RawRun(
        time=np.arange(n_steps) * dt,
        sensors=rec_sensors[sl],
        sensor_names=sensor_names,
        x_vehicle=rec_q[sl, iq_vehicle].copy(),
        v_vehicle=rec_v[sl, iv_vehicle].copy(),
        region_force=rec_region[sl],
        region_names=region_names,
        head_force=rec_head[sl],
        head_contact=rec_head_contact[sl],
        ground_force=rec_ground[sl],
        energy=rec_energy[sl],
        q=rec_q[sl],
        v=rec_v[sl],
    )


def _target(gap: float, dt: float, settings: IntegratorSettings) -> float:
    """Lower bound of the normal velocity after the step [m/s] for a rigid contact with ``gap`` [m].

    Open (gap >= 0): the contact may close exactly within the step (speculative contact). Penetrated: the
    penetration is removed at ``baumgarte gap / dt``, capped at ``max_depenetration_speed``.
    """
    if gap >= 0:
        return -gap / dt
    return min(-settings.baumgarte * gap / dt, settings.max_depenetration_speed)


def _joint_of_v(model: pin.Model, index: int) -> str:
    if index < 0:
        return "none"
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.idx_v <= index < joint.idx_v + joint.nv:
            return model.names[j]
    return "unknown"
