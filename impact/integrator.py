"""Impulse-based time stepping of the pedestrian-vehicle system on Pinocchio's dynamics.

One step of length ``dt`` from ``(q, v)`` (semi-implicit, velocity level, Moreau-Jean type) is a sequence
of stages, each a function of the per-run :class:`StepContext` (built once by :func:`build_context`) and
the mutable :class:`StepState` (:func:`initial_state`: ``q``, ``v``, the foam's deflection memory, PGS warm
starts and the cumulative works):

1. :func:`kinematics_dynamics`: kinematics, joint Jacobians, the joint-space inertia ``M`` (CRBA) and the
   bias ``b = C(q, v) v + g(q)`` (RNEA) from Pinocchio; probe positions from the frame placements.
2. :func:`detect_contacts`: contact detection, vectorised over all probes: ground plane (``z - r``) and the
   vehicle's extruded midsection (signed distance minus ``r``, region of the closest point).
3. :func:`compliant_forces`: compliant foam forces on probes pressed into a foam region, the GV layer model
   :func:`pedcert.corridors.layer_force` (loading or unloading branch from each probe's largest deflection,
   so the hysteresis of the foam is kept), without its end stop, mapped to joint space through the contact
   Jacobian (:func:`contact_jacobian`); and the passive joint resistance (:func:`joint_terms`,
   :func:`joint_forces`), whose damping and stiffness are treated implicitly in the next stage.
4. :func:`solve_step`: the implicit solve ``(M + dt C + dt^2 K) v_free = M v + dt (tau_spring - b +
   tau_foam)``; rigid contacts (ground, compaction end stop at depth OF, windscreen, roof) as unilateral
   constraints with Coulomb friction, plus Coulomb friction of the foam contacts (bounded by
   ``mu F_n dt``), solved together for impulses by projected Gauss-Seidel on the Delassus matrix
   ``J M~^-1 J^T`` (:mod:`pedcert.impact.pgs`). Contacts are inelastic; a speculative target
   ``u_n >= -gap/dt`` lets a contact close exactly, and penetration is removed at the rate
   ``beta gap / dt``. Then ``v+ = v_free + M~^-1 J^T lambda``, ``q+ = integrate(q, v+ dt)``.
5. :func:`record_state` (energies, ``q``, ``v`` and sensors at the start of the step, with the stability
   checks) and :func:`record_step` (works of the step and the contact force records).

:func:`step` composes the stages (it stops after :func:`record_state` on the last step, see
:func:`finished`), and :func:`integrate` is the loop over steps plus the assembly of the :class:`RawRun`.

The energy account uses the mid-step velocity ``(v + v+)/2``, so the work of every impulse and force class
adds up exactly to the change of kinetic energy at fixed ``M``: the balance error is the integrator's own
(configuration dependence of ``M`` and gravity over a step, implicit springs).

The stages do their small-size arithmetic on Python floats and lists where a handful of contacts make
numpy's per-call cost dominate; the order of the floating-point operations is part of the results (runs
are reproducible bit for bit), so keep it when changing a stage.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs
from threadpoolctl import threadpool_limits

from pedcert.impact.errors import ImpactInputError, SimulationUnstableError
from pedcert.impact.joint_resistance import BoundJointResistance, JointTerms
from pedcert.impact.pgs import ContactProblem, solve_pgs
from pedcert.impact.probes import ContactProbes
from pedcert.impact.system import ImpactSystem
from pedcert.impact.vehicle import FOAM_REGIONS, GenericVehicle

__all__ = [
    "ENERGY_TERMS",
    "CompliantForces",
    "ContactCandidates",
    "Dynamics",
    "IntegratorSettings",
    "RawRun",
    "RunRecords",
    "StepContext",
    "StepSolution",
    "StepState",
    "build_context",
    "compliant_forces",
    "contact_jacobian",
    "detect_contacts",
    "finished",
    "initial_state",
    "integrate",
    "joint_forces",
    "joint_terms",
    "kinematics_dynamics",
    "record_state",
    "record_step",
    "solve_step",
    "step",
    "stepping",
]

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


_ZERO3 = (0.0, 0.0, 0.0)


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

    Contact order: ground, rigid vehicle regions, foam (friction only), compaction end stops. ``kind`` is
    0 (ground), 1 (rigid region), 2 (foam) or 3 (end stop); ``foam`` the slice ``(start, stop)`` of the foam
    contacts, if any; ``n_ground`` the number of ground contacts (the first ones).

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

    def copy(self) -> _Contacts:
        """Return a copy whose lists can be extended without changing this one."""
        other = _Contacts.__new__(_Contacts)
        for name in _Contacts.__slots__:
            value = getattr(self, name)
            setattr(other, name, value.copy() if type(value) is list else value)
        return other


_GROUND_DIRECTIONS = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # normal, tangent 1, tangent 2


# ---------------------------------------------------------------- per-run context and per-step state
@dataclass(frozen=True, slots=True)
class RunRecords:
    """Preallocated per-step records of a run (row ``k`` at time ``k dt``; see :class:`RawRun`).

    Attributes
    ----------
    sensors : np.ndarray
        (N, S, 3) sensor positions [m].
    region : np.ndarray
        (N, R, 2) contact force (x, z) per vehicle region [N].
    head : np.ndarray
        (N, 2) vehicle contact force (x, z) on the head [N].
    head_contact : np.ndarray
        (N, 4) head contact point (vehicle frame) and head velocity relative to the vehicle; NaN if none.
    ground : np.ndarray
        (N, 3) ground reaction [N].
    energy : np.ndarray
        (N, len(ENERGY_TERMS)) the energy account [J].
    q, v : np.ndarray
        (N, nq) configurations and (N, nv) velocities.
    """

    sensors: np.ndarray
    region: np.ndarray
    head: np.ndarray
    head_contact: np.ndarray
    ground: np.ndarray
    energy: np.ndarray
    q: np.ndarray
    v: np.ndarray

    @classmethod
    def allocate(cls, n_steps: int, n_sensors: int, n_regions: int, nq: int, nv: int) -> RunRecords:
        """Zero records (NaN head contact) for ``n_steps`` steps."""
        return cls(
            sensors=np.zeros((n_steps, n_sensors, 3)),
            region=np.zeros((n_steps, n_regions, 2)),
            head=np.zeros((n_steps, 2)),
            head_contact=np.full((n_steps, 4), np.nan),
            ground=np.zeros((n_steps, 3)),
            energy=np.zeros((n_steps, len(ENERGY_TERMS))),
            q=np.zeros((n_steps, nq)),
            v=np.zeros((n_steps, nv)),
        )


@dataclass(frozen=True, slots=True)
class StepContext:
    """What one run computes once before its time loop (:func:`build_context`); read-only but for buffers.

    Attributes
    ----------
    model, data : pin.Model, pin.Data
        The combined model and its data (the stages write ``data``).
    system, vehicle, settings, joints
        The run's inputs (``joints`` None: free joints).
    layer_force, impactors
        ``pedcert.corridors.layer_force`` and one ``Impactor`` per probe (None without foam).
    dt, n_steps, nv, iq_vehicle, iv_vehicle
        Time step [s], number of records, velocity dimension, the vehicle's q and v index.
    probes, radius, radius_list, frame_index
        The probes, their radii (array and list) and frame slots (list).
    head_probes, head_list
        Which probes belong to the head (array and list).
    placed_frames, n_probe_frames, sensor_slot, sensor_names, head_frame
        Frames placed every step (probe frames first), the sensors' slots among them, the sensor names and
        the head-centre frame.
    region_names, n_regions, segment_region, region_is_foam, region_params, region_offset
        Vehicle regions, the region of each profile segment, and per region: foam or rigid, its foam
        parameters (None if rigid) and the depth of its compaction end stop [m] (inf if rigid).
    height_bound, first_knot_z, profile_length, half_width
        Broad-phase bound of the profile height, the profile's first knot height [m], its length [m] and
        the vehicle's half width [m].
    margin
        Speculative contact margin [m] (``max_probe_speed dt + 1 mm``).
    stop_after_head_contact
        Stop this long [s] after the first head contact (None: run to the end).
    records
        The preallocated records.
    jacobian_stack
        (F, 6, nv) buffer of the probe frames' Jacobians.
    """

    model: pin.Model
    data: pin.Data
    system: ImpactSystem
    vehicle: GenericVehicle
    settings: IntegratorSettings
    joints: BoundJointResistance | None
    layer_force: Any
    impactors: list[Any] | None
    dt: float
    n_steps: int
    nv: int
    iq_vehicle: int
    iv_vehicle: int
    probes: ContactProbes
    radius: np.ndarray
    radius_list: list[float]
    frame_index: list[int]
    head_probes: np.ndarray
    head_list: list[bool]
    placed_frames: list[int]
    n_probe_frames: int
    sensor_slot: np.ndarray
    sensor_names: tuple[str, ...]
    head_frame: int | None
    region_names: tuple[str, ...]
    n_regions: int
    segment_region: np.ndarray
    region_is_foam: list[bool]
    region_params: list[Any]
    region_offset: list[float]
    height_bound: _HeightBound
    first_knot_z: Any
    profile_length: Any
    half_width: float
    margin: float
    stop_after_head_contact: float | None
    records: RunRecords
    jacobian_stack: np.ndarray


@dataclass(slots=True)
class StepState:
    """The mutable state of a run at step ``k`` (time ``k dt``).

    Attributes
    ----------
    k : int
        Step index (the records' row of this state).
    q, v : np.ndarray
        Configuration and velocity.
    max_deflection : list[float]
        Per probe: the largest foam deflection [m] reached in ``deflection_region`` (hysteresis memory).
    deflection_region : list[int]
        Per probe: the foam region of that memory (-1: none).
    warm : dict
        PGS warm start: (probe, kind) -> the impulses (n, t1, t2) of the previous step [N s].
    works : list[float]
        Cumulative works [J]: foam, contact normal, friction, joint damping.
    e0, ke0 : float or None
        Stored and kinetic energy at the first step [J] (None before it).
    head_time : float or None
        Time of the first step after a head-vehicle force [s].
    tangent_key : tuple
        The joint tangent arrays ``tangent_diag`` was computed from (identity cache).
    tangent_diag : np.ndarray
        ``dt C + dt^2 K`` (diagonal) of those arrays.
    done : bool
        The last record has been written.
    """

    k: int
    q: np.ndarray
    v: np.ndarray
    max_deflection: list[float]
    deflection_region: list[int]
    warm: dict[tuple[int, int], list[float]]
    works: list[float]
    e0: float | None = None
    ke0: float | None = None
    head_time: float | None = None
    tangent_key: tuple = (None, None)
    tangent_diag: np.ndarray | None = None
    done: bool = False


@dataclass(slots=True)
class Dynamics:
    """Stage 1 (:func:`kinematics_dynamics`): the dynamics terms at the step's state.

    Attributes
    ----------
    placements : np.ndarray
        (F, 4, 4) homogeneous placements of ``StepContext.placed_frames``.
    mass : np.ndarray
        (nv, nv) joint-space inertia ``M`` (CRBA).
    bias : np.ndarray
        (nv,) bias ``C(q, v) v + g(q)`` (RNEA at zero acceleration).
    origins : np.ndarray or None
        (F_probe, 3) origins of the probe frames (None when contacts are off).
    points : np.ndarray or None
        (P, 3) probe centres in the world [m] (None when contacts are off).
    """

    placements: np.ndarray
    mass: np.ndarray
    bias: np.ndarray
    origins: np.ndarray | None
    points: np.ndarray | None


@dataclass(slots=True)
class ContactCandidates:
    """Stage 2 (:func:`detect_contacts`): the contacts found, before the foam forces.

    Attributes
    ----------
    contacts : _Contacts
        The ground and rigid-region contacts (in this order).
    foam_hits : list[tuple]
        ``(probe, point, directions, region, depth)`` of the probes near or in a foam region.
    stops : list[tuple]
        ``(probe, point, directions, region, stop_gap)`` of the foam probes near their end stop.
    head_touch : np.ndarray or None
        Closest profile point (x, z) of the head probe nearest the vehicle, if one is within the margin.
    """

    contacts: _Contacts
    foam_hits: list[tuple]
    stops: list[tuple]
    head_touch: np.ndarray | None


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
    contacts : _Contacts or None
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
    contacts: _Contacts | None
    jac: np.ndarray | None
    foam_forces: list[list[float]] | None
    head_foam: list[float] | None


@dataclass(slots=True)
class StepSolution:
    """Stage 4 (:func:`solve_step`): the velocity and configuration after the step.

    Attributes
    ----------
    v_free : np.ndarray
        Velocity of the implicit solve without contact impulses.
    v_new, q_new : np.ndarray
        Velocity and configuration after the step.
    impulses : np.ndarray or None
        Contact impulses (n, t1, t2 per contact) [N s], None without contacts.
    lam : list[float] or None
        The same as Python floats.
    warm : dict
        The next step's PGS warm start.
    """

    v_free: np.ndarray
    v_new: np.ndarray
    q_new: np.ndarray
    impulses: np.ndarray | None
    lam: list[float] | None
    warm: dict[tuple[int, int], list[float]]


def build_context(
    system: ImpactSystem,
    vehicle: GenericVehicle,
    t_end: float,
    settings: IntegratorSettings,
    joints: BoundJointResistance | None,
    foam: Mapping[str, Any],
    layer_force: Any = None,
    impactor_type: Any = None,
    stop_after_head_contact: float | None = None,
) -> StepContext:
    """Build the per-run context of :func:`integrate` (same parameters, see there).

    Returns
    -------
    StepContext
        Tables, bound evaluators, settings-derived constants and the preallocated records.

    Raises
    ------
    ImpactInputError
        When contacts are on and a foam region of the vehicle has no foam parameters.
    """
    model = system.model
    dt = settings.dt
    n_steps = round(t_end / dt) + 1
    probes = system.probes
    radius = probes.radius
    region_names = vehicle.region_names
    region_is_foam = [r in FOAM_REGIONS for r in region_names]
    region_params = [foam.get(r) for r in region_names]
    for r, is_foam, p in zip(region_names, region_is_foam, region_params, strict=True):
        if settings.contacts and is_foam and p is None:
            raise ImpactInputError(
                f"no foam parameters for region {r!r}; pass them or use the published ones"
            )
    impactors = (
        [impactor_type(radius=float(radius[i]), length=float(probes.width[i])) for i in range(probes.count)]
        if impactor_type is not None
        else None
    )
    head_probes = np.array([name == "head" for name in probes.primitive])
    sensor_ids = [system.sensor_frames[s] for s in system.sensor_frames]
    # Frames placed every step: the probes' (first, in probe order) and the sensors'. One
    # updateFramePlacement per frame is cheaper than updateFramePlacements plus indexing data.oMf.
    placed_frames = list(dict.fromkeys([*probes.frame_ids, *sensor_ids]))
    return StepContext(
        model=model,
        data=system.data,
        system=system,
        vehicle=vehicle,
        settings=settings,
        joints=joints,
        layer_force=layer_force,
        impactors=impactors,
        dt=dt,
        n_steps=n_steps,
        nv=model.nv,
        iq_vehicle=system.iq_vehicle,
        iv_vehicle=system.iv_vehicle,
        probes=probes,
        radius=radius,
        radius_list=radius.tolist(),
        frame_index=probes.frame_index.tolist(),
        head_probes=head_probes,
        head_list=head_probes.tolist(),
        placed_frames=placed_frames,
        n_probe_frames=len(probes.frame_ids),
        sensor_slot=np.array([placed_frames.index(f) for f in sensor_ids], dtype=int),
        sensor_names=tuple(system.sensor_frames),
        head_frame=system.sensor_frames.get("HC"),
        region_names=region_names,
        n_regions=len(region_names),
        segment_region=vehicle.region_of_segment(np.arange(vehicle.profile.n_segments)),
        region_is_foam=region_is_foam,
        region_params=region_params,
        region_offset=[float(p.offset) if p is not None else math.inf for p in region_params],
        height_bound=_HeightBound(vehicle.profile.polyline, float(np.max(radius)) + 0.05),
        first_knot_z=vehicle.profile.knots[0][1],
        profile_length=vehicle.profile.length,
        half_width=vehicle.half_width,
        margin=settings.max_probe_speed * dt + 1e-3,
        stop_after_head_contact=stop_after_head_contact,
        records=RunRecords.allocate(n_steps, len(sensor_ids), len(region_names), model.nq, model.nv),
        jacobian_stack=np.zeros((len(probes.frame_ids), 6, model.nv)),
    )


def initial_state(context: StepContext, q0: np.ndarray, v0: np.ndarray) -> StepState:
    """Return the state at step 0: ``(q0, v0)`` (copied), no foam memory, no warm start, no work done."""
    n_probes = context.probes.count
    return StepState(
        k=0,
        q=np.array(q0, dtype=float),
        v=np.array(v0, dtype=float),
        max_deflection=[0.0] * n_probes,
        deflection_region=[-1] * n_probes,
        warm={},
        works=[0.0, 0.0, 0.0, 0.0],
        tangent_diag=np.zeros(context.nv),
    )


@contextmanager
def stepping(context: StepContext) -> Iterator[StepContext]:
    """Set up the model for stepping (gravity per the settings, one BLAS thread) and restore it after.

    Small dense linear algebra: BLAS threads only add overhead (and contend on shared machines).
    """
    model = context.model
    gravity_backup = model.gravity.linear.copy()
    limiter = None
    try:
        if not context.settings.gravity:
            model.gravity.linear = np.zeros(3)
        limiter = threadpool_limits(limits=1, user_api="blas")
        yield context
    finally:
        model.gravity.linear = gravity_backup
        if limiter is not None:
            limiter.restore_original_limits()


# ---------------------------------------------------------------- stage 1: kinematics and dynamics
def kinematics_dynamics(context: StepContext, state: StepState) -> Dynamics:
    """Kinematics, joint Jacobians, ``M`` (CRBA), the bias (RNEA) and the probe positions at the state.

    Leaves the kinematics and the joint Jacobians at ``state.q`` in ``context.data`` (the contact Jacobians
    of the later stages read them).
    """
    model, data, q = context.model, context.data, state.q
    pin.computeJointJacobians(model, data, q)
    frame_placement = pin.updateFramePlacement
    placements = np.array([frame_placement(model, data, f).homogeneous for f in context.placed_frames])
    mass = pin.crba(model, data, q)  # pin >= 3: the full symmetric matrix
    bias = pin.nonLinearEffects(model, data, q, state.v)
    origins = points = None
    if context.settings.contacts:
        n = context.n_probe_frames
        origins = placements[:n, :3, 3]
        points = context.probes.world_positions(placements[:n, :3, :3], origins)
    return Dynamics(placements, mass, bias, origins, points)


# ---------------------------------------------------------------- stage 2: contact detection
def detect_contacts(context: StepContext, state: StepState, dynamics: Dynamics) -> ContactCandidates:
    """Find the ground and vehicle contacts of the probes (within the speculative margin).

    Ground: normal +z, tangents x and y. Vehicle: broad phase (ahead of the front's leading x, under its
    height bound, within its width), then the exact distance to the profile and the region of the closest
    point. Probes in (or near) a foam region become foam candidates (their force is stage 3's), and end-stop
    contacts where they are near the foam's compaction depth.
    """
    points, radius, margin = dynamics.points, context.radius, context.margin
    pz = points[:, 2]
    bottom = pz - radius
    gi = (bottom < margin).nonzero()[0]
    rel_x = points[:, 0] - state.q[context.iq_vehicle]
    near = (
        (rel_x - radius < margin + 0.02)
        & (bottom < context.height_bound(rel_x) + margin)
        & (np.abs(points[:, 1]) <= context.half_width)
    )
    idx = near.nonzero()[0]
    hits, head_touch = _vehicle_hits(context, rel_x, pz, idx) if len(idx) else ((), None)
    if not (len(gi) or hits):
        return ContactCandidates(_Contacts(), [], [], None)
    return _candidates(context, gi.tolist(), points.tolist(), hits, head_touch)


def _vehicle_hits(context: StepContext, rel_x: np.ndarray, pz: np.ndarray, idx: np.ndarray) -> tuple:
    """Exact vehicle distances of the broad-phase probes ``idx``; return (hits as lists, head touch)."""
    radius = context.radius
    dist = context.vehicle.distance(np.column_stack([rel_x[idx], pz[idx]]))
    r_idx = radius[idx]
    clearance = dist.distance - r_idx
    at_start = (dist.arclength <= 1e-9) & (pz[idx] < context.first_knot_z)
    at_end = dist.arclength >= context.profile_length - 1e-9
    clearance = np.where(at_start | at_end, np.abs(dist.distance) - r_idx, clearance)
    hit = (clearance < context.margin).nonzero()[0]
    if not len(hit):
        return (), None
    vi, gap = idx[hit], clearance[hit]
    hits = (
        vi.tolist(),
        gap.tolist(),
        context.segment_region[dist.segment[hit]].tolist(),
        dist.normal[hit].tolist(),
    )
    heads = context.head_probes[vi].nonzero()[0]
    head_touch = dist.closest[hit[heads[gap[heads].argmin()]]] if len(heads) else None
    return hits, head_touch


def _candidates(context: StepContext, gi: list, points: list, hits: tuple, head_touch) -> ContactCandidates:
    """Ground and rigid contacts, foam candidates and end stops from the ground probes and vehicle hits."""
    settings = context.settings
    dt = settings.dt
    radius, margin = context.radius_list, context.margin
    region_is_foam, region_offset = context.region_is_foam, context.region_offset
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
    foam_hits = []
    stops = []
    for i, gap, region, (nx, nz) in zip(*(hits or ((), (), (), ())), strict=True):
        x, y, z = points[i]
        r = radius[i]
        point = (x - r * nx, y, z - r * nz)
        directions = ((nx, 0.0, nz), (0.0, 1.0, 0.0), (nz, 0.0, -nx))
        if not region_is_foam[region]:
            contacts.add(i, point, directions, 1, region, _target(gap, dt, settings), friction)
            continue
        depth = -gap
        foam_hits.append((i, point, directions, region, depth))
        stop_gap = region_offset[region] - depth
        if stop_gap < margin:
            stops.append((i, point, directions, region, stop_gap))
    return ContactCandidates(contacts, foam_hits, stops, head_touch)


# ---------------------------------------------------------------- stage 3: compliant forces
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


def _foam_contacts(context: StepContext, state: StepState, candidates: ContactCandidates) -> _Contacts:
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
        contacts.add(i, point, directions, 3, region, _target(stop_gap, dt, context.settings), friction)
    return contacts


def contact_jacobian(context: StepContext, contacts: _Contacts, origins: list) -> np.ndarray:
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


def _foam_generalised(context: StepContext, contacts: _Contacts, jac: np.ndarray) -> tuple:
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


# ---------------------------------------------------------------- stage 4: implicit solve and impulses
def solve_step(
    context: StepContext, state: StepState, dynamics: Dynamics, forces: CompliantForces
) -> StepSolution:
    """Implicit joint solve, contact impulses by PGS, velocity update and ``q`` integration.

    ``(M + diag) v_free = M v + dt (force + tau_foam)``; with contacts, impulses ``lambda`` from the PGS
    on ``J M~^-1 J^T`` (warm-started from ``state.warm``) and ``v+ = v_free + M~^-1 J^T lambda``.

    Raises
    ------
    SimulationUnstableError
        When ``M + diag`` is not positive definite.
    """
    dt, nv, mass = context.dt, context.nv, dynamics.mass
    m_tilde = mass.copy()
    m_tilde.flat[:: nv + 1] += forces.diag
    factor, info_chol = dpotrf(m_tilde, lower=0, clean=0)
    if info_chol != 0:
        t = state.k * dt
        raise SimulationUnstableError(
            f"simulation went unstable at t = {t * 1e3:.2f} ms: the iteration matrix is not positive "
            f"definite (LAPACK dpotrf info {info_chol}); try a smaller dt",
            time=t,
            where="iteration matrix",
        )
    rhs = mass @ state.v + dt * (forces.force + forces.tau_foam)
    v_free = dpotrs(factor, rhs, lower=0)[0]
    impulses = lam = None
    contacts = forces.contacts
    if contacts is not None:
        jac = forces.jac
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
        warm = state.warm
        start = [x for key in keys for x in warm.get(key, _ZERO3)]
        impulses, _ = solve_pgs(problem, start, max_sweeps=context.settings.pgs_sweeps)
        v_new = v_free + minv_jt @ impulses
        lam = impulses.tolist()
        warm = {key: lam[3 * c : 3 * c + 3] for c, key in enumerate(keys)}
    else:
        v_new = v_free
        warm = {}
    q_new = pin.integrate(context.model, state.q, v_new * dt)
    return StepSolution(v_free, v_new, q_new, impulses, lam, warm)


# ---------------------------------------------------------------- stage 5: energy account and records
def record_state(
    context: StepContext, state: StepState, dynamics: Dynamics, terms: JointTerms | None
) -> None:
    """Write row ``state.k`` of the energy account, ``q``, ``v`` and the sensors; check the state.

    Sets ``state.e0`` and ``state.ke0`` at the first call.

    Raises
    ------
    SimulationUnstableError
        For a non-finite state or an energy balance error beyond ``settings.energy_blowup``.
    """
    model, data, q, v, k = context.model, context.data, state.q, state.v, state.k
    kinetic = 0.5 * float(v @ dynamics.mass @ v)
    potential = float(pin.computePotentialEnergy(model, data, q)) if context.settings.gravity else 0.0
    spring = terms.spring_energy if terms is not None else 0.0
    if state.e0 is None:
        state.e0 = kinetic + potential + spring
        state.ke0 = kinetic
    total = kinetic + potential + spring
    works = state.works
    error = total - state.e0 - sum(works)
    records = context.records
    records.energy[k] = (kinetic, potential, spring, *works, error)
    records.q[k] = q
    records.v[k] = v
    records.sensors[k] = dynamics.placements[context.sensor_slot, :3, 3]
    t = k * context.dt
    # A finite q.q + v.v means a finite state (NaN and inf propagate); else the full test decides.
    if not math.isfinite(q @ q + v @ v) and not (np.isfinite(q).all() and np.isfinite(v).all()):
        bad = int(np.flatnonzero(~np.isfinite(v))[0]) if not np.all(np.isfinite(v)) else -1
        raise SimulationUnstableError(
            f"simulation went unstable at t = {t * 1e3:.2f} ms: non-finite state "
            f"(velocity index {bad}, joint {_joint_of_v(model, bad)}); try a smaller dt",
            time=t,
            where=f"velocity index {bad}",
        )
    if abs(error) > context.settings.energy_blowup * max(state.ke0, 1.0) + 1e3:
        raise SimulationUnstableError(
            f"simulation went unstable at t = {t * 1e3:.2f} ms: energy balance error {error:.1f} J "
            f"(initial kinetic energy {state.ke0:.1f} J); try a smaller dt",
            time=t,
            where="energy balance",
        )


def finished(context: StepContext, state: StepState) -> bool:
    """Whether row ``state.k`` is the last: the end time, or ``stop_after_head_contact`` after head contact.

    Sets ``state.head_time`` at the first step after one with a head-vehicle force.
    """
    k = state.k
    t = k * context.dt
    head = context.records.head
    if state.head_time is None and k > 0 and (head[k - 1, 0] != 0 or head[k - 1, 1] != 0):
        state.head_time = t
    late = context.stop_after_head_contact is not None and state.head_time is not None
    return k == context.n_steps - 1 or (late and t >= state.head_time + context.stop_after_head_contact)


def record_step(
    context: StepContext,
    state: StepState,
    candidates: ContactCandidates | None,
    forces: CompliantForces,
    solution: StepSolution,
) -> None:
    """Add the step's works to ``state.works`` and write row ``state.k`` of the force records.

    The works use the mid-step velocity ``(v + v+) / 2``: foam ``dt tau_foam . v_mid``, joint damping
    ``-dt (C v+) . v_mid``, and per contact impulse its normal and friction part of ``lambda . J v_mid``.
    """
    records, k, dt = context.records, state.k, context.dt
    v, v_new = state.v, solution.v_new
    v_mid = 0.5 * (v + v_new)
    works = state.works
    works[0] += dt * float(forces.tau_foam @ v_mid)
    if forces.terms is not None:
        works[3] += -dt * float((forces.terms.damping * v_new) @ v_mid)
    if forces.head_foam is not None:
        records.head[k] += forces.head_foam
    if solution.impulses is not None:
        _record_impulses(context, state, forces, solution, v_mid)
    elif forces.foam_forces is not None:
        records.region[k] = forces.foam_forces
    head_touch = candidates.head_touch if candidates is not None else None
    if head_touch is not None:
        jh = pin.getFrameJacobian(
            context.model, context.data, context.head_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        vel = jh[:3] @ v
        records.head_contact[k] = (head_touch[0], head_touch[1], vel[0] - v[context.iv_vehicle], vel[2])


def _record_impulses(
    context: StepContext, state: StepState, forces: CompliantForces, solution: StepSolution, v_mid
) -> None:
    """Works of the contact impulses and the contact forces (impulse / dt) per class, in contact order."""
    records, k, dt = context.records, state.k, context.dt
    impulses, lam, contacts = solution.impulses, solution.lam, forces.contacts
    works = state.works
    u_mid = forces.jac @ v_mid
    normal_work = impulses[0::3] @ u_mid[0::3]
    friction_work = impulses[1::3] @ u_mid[1::3] + impulses[2::3] @ u_mid[2::3]
    works[1] += float(normal_work)
    works[2] += float(friction_work)
    head_list = context.head_list
    ng = contacts.n_ground  # ground contacts come first
    ground_sum = head_sum = None
    region_sum = [[0.0, 0.0] for _ in range(context.n_regions)]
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
        records.ground[k] += ground_sum
    foam_forces = forces.foam_forces
    if foam_forces is not None:
        region_sum = [[a[0] + b[0], a[1] + b[1]] for a, b in zip(region_sum, foam_forces, strict=True)]
    records.region[k] = region_sum
    if head_sum is not None:
        records.head[k] += head_sum


# ---------------------------------------------------------------- the step and the loop
def step(context: StepContext, state: StepState) -> StepState:
    """Record step ``state.k`` and advance the state by one step (in place; returned for chaining).

    On the last step (:func:`finished`) only the records of the state are written and ``state.done`` is set.
    Call inside :func:`stepping`.
    """
    dynamics = kinematics_dynamics(context, state)
    terms = joint_terms(context, state)
    record_state(context, state, dynamics, terms)
    if finished(context, state):
        state.done = True
        return state
    candidates = detect_contacts(context, state, dynamics) if context.settings.contacts else None
    forces = compliant_forces(context, state, dynamics, candidates, terms)
    solution = solve_step(context, state, dynamics, forces)
    record_step(context, state, candidates, forces, solution)
    state.q = solution.q_new
    state.v = solution.v_new
    state.warm = solution.warm
    state.k += 1
    return state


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
    context = build_context(
        system, vehicle, t_end, settings, joints, foam, layer_force, impactor_type, stop_after_head_contact
    )
    state = initial_state(context, q0, v0)
    with stepping(context):
        while not state.done:
            state = step(context, state)
    return _raw_run(context, state.k + 1)


def _raw_run(context: StepContext, n_steps: int) -> RawRun:
    """Return the first ``n_steps`` rows of the records as a :class:`RawRun`."""
    records = context.records
    sl = slice(0, n_steps)
    return RawRun(
        time=np.arange(n_steps) * context.dt,
        sensors=records.sensors[sl],
        sensor_names=context.sensor_names,
        x_vehicle=records.q[sl, context.iq_vehicle].copy(),
        v_vehicle=records.v[sl, context.iv_vehicle].copy(),
        region_force=records.region[sl],
        region_names=context.region_names,
        head_force=records.head[sl],
        head_contact=records.head_contact[sl],
        ground_force=records.ground[sl],
        energy=records.energy[sl],
        q=records.q[sl],
        v=records.v[sl],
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
