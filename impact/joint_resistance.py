"""Passive joint resistance of the pedestrian: stiffness and damping about the initial posture, joint stops.

Every revolute joint ``j`` of the pedestrian carries the torque

    tau_j = -k_j (q_j - q0_j) - c_j v_j + tau_stop(q_j, v_j),

with ``q0`` the initial posture (the pedestrian stands passively in it: no muscle tone, no pre-simulation).
``tau_stop`` is a progressive stop beyond the joint limits of the model: with ``e`` the excursion past a
limit,
``tau_stop = -k_stop e (1 + e / e_ref) - c_stop v`` (only while past the limit), so the stop stiffens
smoothly from zero and grows without bound.

Source and calibration. The per-group values of :data:`DEFAULT_STIFFNESS` and :data:`DEFAULT_DAMPING` are of
the order of passive joint properties used in multibody pedestrian models (tens of N m/rad at the large
joints of the leg and spine, a few at the arm); the stop constants are *project assumptions*. The global
factors ``stiffness_scale`` and ``damping_scale`` are the free parameters calibrated against the procedure's
HCT table (section 6), see :data:`pedcert.impact.simulation.CALIBRATION`.

Pedestrian sizes (:mod:`pedcert.posture.sizes`) scale the law by geometric similitude,
:meth:`JointResistance.scaled`.

The integrator treats these terms implicitly (their tangent stiffness and damping enter the iteration
matrix, :meth:`JointResistance.tangent`), so stiff stops do not limit the time step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from pedcert.impact.errors import ImpactInputError

__all__ = ["DEFAULT_DAMPING", "DEFAULT_STIFFNESS", "JOINT_GROUPS", "JointResistance", "JointTerms"]

#: Joint groups by a fragment of the joint name of example-robot-data's ``human``.
JOINT_GROUPS: tuple[str, ...] = (
    "hip",
    "knee",
    "ankle",
    "lumbar",
    "thoracic",
    "cervical",
    "clavicle",
    "shoulder",
    "elbow",
    "wrist",
)
#: Stiffness about the initial posture [N m/rad] per group.
DEFAULT_STIFFNESS: Mapping[str, float] = MappingProxyType(
    {
        "hip": 60.0,
        "knee": 40.0,
        "ankle": 40.0,
        "lumbar": 150.0,
        "thoracic": 150.0,
        "cervical": 30.0,
        "clavicle": 50.0,
        "shoulder": 10.0,
        "elbow": 5.0,
        "wrist": 5.0,
    }
)
#: Viscous damping [N m s/rad] per group.
DEFAULT_DAMPING: Mapping[str, float] = MappingProxyType(
    {
        "hip": 2.0,
        "knee": 1.5,
        "ankle": 1.0,
        "lumbar": 5.0,
        "thoracic": 5.0,
        "cervical": 1.0,
        "clavicle": 1.0,
        "shoulder": 0.5,
        "elbow": 0.3,
        "wrist": 0.1,
    }
)


@dataclass(frozen=True)
class JointTerms:
    """Joint torques and their tangent at one state (arrays of length nv of the simulated system).

    Attributes
    ----------
    torque : np.ndarray
        Generalised joint torque [N m].
    stiffness : np.ndarray
        -d torque / d q (diagonal) [N m/rad].
    damping : np.ndarray
        -d torque / d v (diagonal) [N m s/rad].
    spring_energy : float
        Energy stored in the springs and stops [J].
    damping_torque : np.ndarray
        The viscous part of ``torque`` (posture and stop damping) [N m].
    """

    torque: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    spring_energy: float
    damping_torque: np.ndarray


@dataclass(frozen=True)
class JointResistance:
    """Passive joint resistance parameters (see the module docstring for the law).

    Attributes
    ----------
    stiffness : Mapping[str, float]
        Stiffness about the initial posture per joint group [N m/rad].
    damping : Mapping[str, float]
        Viscous damping per joint group [N m s/rad].
    stiffness_scale, damping_scale : float
        Global factors on ``stiffness`` and ``damping`` [-] (the calibrated free parameters).
    stop_stiffness : float
        Initial stiffness of a joint stop [N m/rad].
    stop_reference : float
        Excursion past the limit at which the stop stiffness has doubled [rad].
    stop_damping : float
        Damping inside a stop [N m s/rad].
    """

    stiffness: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_STIFFNESS))
    damping: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_DAMPING))
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0
    stop_stiffness: float = 200.0
    stop_reference: float = 0.1
    stop_damping: float = 2.0

    def __post_init__(self) -> None:
        for label, table in (("stiffness", self.stiffness), ("damping", self.damping)):
            unknown = set(table) - set(JOINT_GROUPS)
            if unknown:
                raise ImpactInputError(
                    f"joint resistance {label}: unknown groups {sorted(unknown)}; "
                    f"use {', '.join(JOINT_GROUPS)}"
                )
            for group, value in table.items():
                if not (math.isfinite(value) and value >= 0):
                    raise ImpactInputError(f"joint resistance {label}[{group!r}] must be >= 0, got {value}")
            object.__setattr__(self, label, MappingProxyType(dict(table)))
        for name in ("stiffness_scale", "damping_scale", "stop_stiffness", "stop_reference", "stop_damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0) or (name == "stop_reference" and value == 0):
                raise ImpactInputError(f"joint resistance {name} must be a finite number >= 0, got {value}")

    def scaled(self, length_scale: float) -> JointResistance:
        """Return the law of a geometrically similar pedestrian, ``length_scale`` times the AM50's size.

        Similitude rule (dimensional analysis; geometric similitude with equal material, struck at the same
        speed). With the length scale ``L = length_scale`` and equal density the masses scale as ``L**3``
        and, the impact speed being the same, times as ``T = L / 1 = L`` (a time is a length over a speed).
        Equal material at equal strain carries equal stress: forces scale as stress x area, ``L**2``, and
        torques as force x lever, ``L**3``. A joint angle is dimensionless, so

        - rotational stiffness ``k`` [N m/rad] scales as ``L**3`` (torque per radian);
        - damping ``c`` [N m s/rad] as ``L**3 * T = L**4`` (torque per angular rate, the rate scaling as
          ``1 / T``);
        - the stops' stiffness as ``L**3``, their damping as ``L**4``, their reference excursion (an angle)
          not at all.

        Check: segment inertias scale as mass x length squared, ``L**5``, so the natural frequency
        ``sqrt(k / I)`` scales as ``1 / L = 1 / T`` and the damping ratio ``c / (2 sqrt(k I))`` is unchanged:
        the scaled pedestrian's joints respond like the AM50's, in space scaled by ``L`` and in time by ``T``.
        Not similar: gravity (its torques scale as ``L**4``, not ``L**3``), and real tissue (a child's joints
        are not the adult's material; a fixed viscosity would give ``c ~ L**3``).

        Parameters
        ----------
        length_scale : float
            Stature over the AM50's [-] (:func:`pedcert.posture.sizes.joint_length_scale`); 1 returns this
            law unchanged.

        Raises
        ------
        ImpactInputError
            For a length scale that is not a positive finite number.
        """
        scale = float(length_scale)
        if not (math.isfinite(scale) and scale > 0):
            raise ImpactInputError(f"joint-law length scale must be a positive number, got {length_scale!r}")
        if scale == 1.0:
            return self
        return replace(
            self,
            stiffness_scale=self.stiffness_scale * scale**3,
            damping_scale=self.damping_scale * scale**4,
            stop_stiffness=self.stop_stiffness * scale**3,
            stop_damping=self.stop_damping * scale**4,
        )

    def bind(self, model: pin.Model, q0: np.ndarray) -> BoundJointResistance:
        """Arrays of this law for the revolute joints of ``model`` about the posture ``q0``."""
        return BoundJointResistance.build(self, model, q0)


@dataclass(frozen=True)
class BoundJointResistance:
    """The law of a :class:`JointResistance` evaluated on one model (index arrays, per-DoF constants)."""

    iq: np.ndarray
    iv: np.ndarray
    q0: np.ndarray
    k: np.ndarray
    c: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    law: JointResistance
    nv: int

    @classmethod
    def build(cls, law: JointResistance, model: pin.Model, q0: np.ndarray) -> BoundJointResistance:
        iq, iv, k, c, lower, upper = [], [], [], [], [], []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nq != 1 or joint.nv != 1:
                continue
            name = model.names[j]
            group = next((g for g in JOINT_GROUPS if g in name), None)
            if group is None:
                continue
            iq.append(joint.idx_q)
            iv.append(joint.idx_v)
            k.append(law.stiffness.get(group, 0.0) * law.stiffness_scale)
            c.append(law.damping.get(group, 0.0) * law.damping_scale)
            lower.append(model.lowerPositionLimit[joint.idx_q])
            upper.append(model.upperPositionLimit[joint.idx_q])
        iq_a = np.array(iq, dtype=int)
        return cls(
            iq=iq_a,
            iv=np.array(iv, dtype=int),
            q0=np.asarray(q0, dtype=float)[iq_a].copy(),
            k=np.array(k),
            c=np.array(c),
            lower=np.array(lower),
            upper=np.array(upper),
            law=law,
            nv=model.nv,
        )

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> JointTerms:
        """Torques, tangent and stored energy at ``(q, v)`` (vectors of the simulated model)."""
        law = self.law
        qj, vj = q[self.iq], v[self.iv]
        dq = qj - self.q0
        torque = np.zeros(self.nv)
        damping_torque = np.zeros(self.nv)
        if not (np.count_nonzero(qj > self.upper) or np.count_nonzero(qj < self.lower)):
            # No joint in a stop (the usual case): the stop terms vanish; the same arithmetic without them.
            neg_k, neg_c = self._negated
            damping_part = neg_c * vj
            torque[self.iv] = neg_k * dq + damping_part
            damping_torque[self.iv] = damping_part
            energy = 0.5 * float(self.k @ (dq * dq))
            stiffness, damping = self._free_tangent
            return JointTerms(torque, stiffness, damping, energy, damping_torque)
        over = np.maximum(qj - self.upper, 0.0)
        under = np.maximum(self.lower - qj, 0.0)
        excursion = over - under  # signed: positive past the upper limit
        e = np.abs(excursion)
        ks, er = law.stop_stiffness, law.stop_reference
        in_stop = e > 0
        tau_stop = -ks * excursion * (1.0 + e / er)
        k_stop = ks * (1.0 + 2.0 * e / er) * in_stop
        c_stop = law.stop_damping * in_stop
        damping_part = -(self.c + c_stop) * vj
        tau = -self.k * dq + tau_stop + damping_part
        energy = 0.5 * float(self.k @ (dq * dq)) + float(np.sum(ks * (e**2 / 2 + e**3 / (3 * er))))
        stiffness = np.zeros(self.nv)
        damping = np.zeros(self.nv)
        torque[self.iv] = tau
        stiffness[self.iv] = self.k + k_stop
        damping[self.iv] = self.c + c_stop
        damping_torque[self.iv] = damping_part
        return JointTerms(torque, stiffness, damping, energy, damping_torque)

    @cached_property
    def _negated(self) -> tuple[np.ndarray, np.ndarray]:
        """``-k`` and ``-c`` (computed once)."""
        return -self.k, -self.c

    @cached_property
    def _free_tangent(self) -> tuple[np.ndarray, np.ndarray]:
        """Stiffness and damping (read-only, length nv) while no joint is in a stop."""
        stiffness = np.zeros(self.nv)
        damping = np.zeros(self.nv)
        stiffness[self.iv] = self.k
        damping[self.iv] = self.c
        stiffness.setflags(write=False)
        damping.setflags(write=False)
        return stiffness, damping
