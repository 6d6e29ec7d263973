"""Stage 2 of the time stepper: contact detection, and the contact set of a step with its velocity targets.

:func:`detect_contacts` is vectorised over all probes (spheres, :mod:`pedcert.impact.probes`): the ground
plane (gap ``z - r``; normal +z, tangents x and y) and the vehicle's front, the midsection extruded laterally
(:mod:`pedcert.impact.vehicle`; gap: signed distance to the profile minus ``r``, region of the closest
point). A broad phase (ahead of the front's leading x, under its height bound, within its width) selects the
probes whose exact distance is computed. Contacts are kept within the speculative margin
``max_probe_speed dt + 1 mm``. A probe in (or near) a foam region becomes a foam candidate, whose compliant
force is stage 3's (:mod:`pedcert.impact.step_forces`), plus a rigid end-stop contact where it nears the
foam's compaction depth OF; ground, windscreen and roof contacts are rigid.

:class:`ContactSet` holds one step's contacts in the order ground, rigid regions, foam (friction only), end
stops, as Python lists (a handful of contacts: scalar arithmetic is far cheaper than numpy's per-call cost).
Each rigid contact gets the lower bound of its normal velocity after the step, :func:`rigid_target`:
speculative contact for an open gap (``u_n >= -gap/dt``, so a contact closes exactly within the step) and
Baumgarte-type stabilisation for a penetration (removed at the rate ``beta gap / dt``, capped; J. Baumgarte,
"Stabilization of constraints and integrals of motion in dynamical systems", CMAME 1, 1972). Contacts are
inelastic; the impulses are solved in stage 4 (:mod:`pedcert.impact.step_solve`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pedcert.impact.integrator_settings import IntegratorSettings
from pedcert.impact.step_context import StepContext, StepState
from pedcert.impact.step_dynamics import Dynamics

__all__ = ["ContactCandidates", "ContactSet", "detect_contacts", "rigid_target"]


class ContactSet:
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
        """Append one contact (``rigid`` follows from ``kind``: all but foam contacts are rigid)."""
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

    def copy(self) -> ContactSet:
        """Return a copy whose lists can be extended without changing this one."""
        other = ContactSet.__new__(ContactSet)
        for name in ContactSet.__slots__:
            value = getattr(self, name)
            setattr(other, name, value.copy() if type(value) is list else value)
        return other


_GROUND_DIRECTIONS = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # normal, tangent 1, tangent 2


def rigid_target(gap: float, dt: float, settings: IntegratorSettings) -> float:
    """Lower bound of the normal velocity after the step [m/s] for a rigid contact with ``gap`` [m].

    Open (gap >= 0): the contact may close exactly within the step (speculative contact). Penetrated: the
    penetration is removed at ``baumgarte gap / dt``, capped at ``max_depenetration_speed``.
    """
    if gap >= 0:
        return -gap / dt
    return min(-settings.baumgarte * gap / dt, settings.max_depenetration_speed)


@dataclass(slots=True)
class ContactCandidates:
    """Stage 2 (:func:`detect_contacts`): the contacts found, before the foam forces.

    Attributes
    ----------
    contacts : ContactSet
        The ground and rigid-region contacts (in this order).
    foam_hits : list[tuple]
        ``(probe, point, directions, region, depth)`` of the probes near or in a foam region.
    stops : list[tuple]
        ``(probe, point, directions, region, stop_gap)`` of the foam probes near their end stop.
    head_touch : np.ndarray or None
        Closest profile point (x, z) of the head probe nearest the vehicle, if one is within the margin.
    """

    contacts: ContactSet
    foam_hits: list[tuple]
    stops: list[tuple]
    head_touch: np.ndarray | None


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
        return ContactCandidates(ContactSet(), [], [], None)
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
    contacts = ContactSet()
    for i in gi:
        x, y, z = points[i]
        r = radius[i]
        contacts.add(
            i,
            (x, y, z - r),
            _GROUND_DIRECTIONS,
            0,
            -1,
            rigid_target(z - r, dt, settings),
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
            contacts.add(i, point, directions, 1, region, rigid_target(gap, dt, settings), friction)
            continue
        depth = -gap
        foam_hits.append((i, point, directions, region, depth))
        stop_gap = region_offset[region] - depth
        if stop_gap < margin:
            stops.append((i, point, directions, region, stop_gap))
    return ContactCandidates(contacts, foam_hits, stops, head_touch)
