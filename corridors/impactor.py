"""The rigid cylindrical impactor of the stiffness load cases (procedure section 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pedcert.corridors.errors import CorridorInputError

__all__ = ["Impactor"]


@dataclass(frozen=True)
class Impactor:
    """Rigid cylinder pressed into the vehicle front with its axis parallel to the front surface.

    Attributes
    ----------
    mass
        Total mass [kg] (5.95 kg in the procedure).
    radius
        Cylinder radius [m] (diameter 120 mm).
    length
        Cylinder length [m] (400 mm).
    """

    mass: float = 5.95
    radius: float = 0.060
    length: float = 0.400

    def __post_init__(self) -> None:
        for name in ("mass", "radius", "length"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise CorridorInputError(
                    f"Impactor.{name} must be a positive finite number in SI units",
                    value=value,
                    fix=f"pass {name} in {'kg' if name == 'mass' else 'm'}, e.g. Impactor(radius=0.060)",
                )
