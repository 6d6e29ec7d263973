"""The simulated multibody system: the pedestrian's free-flyer tree plus the vehicle, a 1-DoF body.

The vehicle is one more joint of the same Pinocchio model (``vehicle_x``, prismatic along world x, child of
the universe) carrying a point body of the vehicle's test mass (moments of inertia ignored, as the procedure
says). Every contact impulse and force acts on both bodies through the same Jacobian, so momentum exchange
between pedestrian and vehicle is exact.

Pinocchio model and data are built once per system; the integrator reuses them every step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from pedcert.impact.errors import ImpactInputError
from pedcert.impact.probes import ContactProbes, probes_from_primitives

__all__ = ["SENSORS", "VEHICLE_JOINT", "ImpactSystem"]

#: The procedure's sensors (tracking points), section 2.
SENSORS: tuple[str, ...] = ("HC", "C1", "C7", "T12", "AC", "KR", "KL", "MR", "ML")
#: Name of the vehicle's prismatic joint in the combined model.
VEHICLE_JOINT = "vehicle_x"


@dataclass(frozen=True, eq=False)
class ImpactSystem:
    """Pedestrian and vehicle in one Pinocchio model.

    Attributes
    ----------
    model : pin.Model
        Pedestrian joints (indices unchanged) followed by the vehicle's prismatic joint.
    data : pin.Data
        Data of ``model``, created once.
    probes : ContactProbes
        Probe spheres covering the pedestrian's collision primitives.
    sensor_frames : dict[str, int]
        Frame id of every sensor of :data:`SENSORS` (and "head" for the head primitive's frame).
    vehicle_mass : float
        Test mass [kg].
    iq_vehicle, iv_vehicle : int
        Index of the vehicle coordinate in q and v.
    pedestrian_nq, pedestrian_nv : int
        Sizes of the pedestrian's part (q[:nq], v[:nv]).
    """

    model: pin.Model
    data: pin.Data
    probes: ContactProbes
    sensor_frames: dict[str, int]
    vehicle_mass: float
    iq_vehicle: int
    iv_vehicle: int
    pedestrian_nq: int
    pedestrian_nv: int
    pedestrian: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, pedestrian: Any, vehicle_mass: float) -> ImpactSystem:
        """Combine a ``pedcert.posture.Pedestrian`` (model, landmark frames, primitives) with the vehicle."""
        if not (np.isfinite(vehicle_mass) and vehicle_mass > 0):
            raise ImpactInputError(f"vehicle mass must be > 0 kg, got {vehicle_mass}")
        base: pin.Model = pedestrian.model
        model = pin.Model(base)
        joint = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), VEHICLE_JOINT)
        model.appendBodyToJoint(
            joint, pin.Inertia(float(vehicle_mass), np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity()
        )
        model.addBodyFrame("vehicle", joint, pin.SE3.Identity(), 0)
        model.lowerPositionLimit[model.joints[joint].idx_q] = -1e3
        model.upperPositionLimit[model.joints[joint].idx_q] = 1e3
        missing = [s for s in SENSORS if s not in pedestrian.landmark_frames]
        if missing:
            raise ImpactInputError(f"the pedestrian has no landmark frames for the sensors {missing}")
        sensors = {name: int(pedestrian.landmark_frames[name]) for name in SENSORS}
        probes = probes_from_primitives(pedestrian.collision_primitives)
        return cls(
            model=model,
            data=model.createData(),
            probes=probes,
            sensor_frames=sensors,
            vehicle_mass=float(vehicle_mass),
            iq_vehicle=model.joints[joint].idx_q,
            iv_vehicle=model.joints[joint].idx_v,
            pedestrian_nq=base.nq,
            pedestrian_nv=base.nv,
            pedestrian=pedestrian,
        )

    def state(self, q_pedestrian: np.ndarray, x_vehicle: float) -> np.ndarray:
        """Return the combined configuration from the pedestrian's q and the vehicle position [m]."""
        q = np.zeros(self.model.nq)
        q[: self.pedestrian_nq] = q_pedestrian
        q[self.iq_vehicle] = x_vehicle
        return q

    def pedestrian_mass(self) -> float:
        """Total mass of the pedestrian [kg]."""
        return float(sum(i.mass for i in self.model.inertias)) - self.vehicle_mass
