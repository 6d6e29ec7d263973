"""The calibration reference: full-FE head contact times of procedure section 6 (family car only).

Klug et al., IRCOBI 2017 (IRC-17-64), as quoted in the project's ``procedure.md`` section 6: HCT of THUMS
and GHBMC, posture 3, friction 0.3, struck by the family car (FC) at 30, 40 and 50 km/h. It is the only
data pedcert calibrates against (:data:`pedcert.impact.CALIBRATION`); the report and the notebooks compare
the FC row with it. Other published results are kept out of the repository on purpose: the project is
validated against them.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["REFERENCE_HCT", "REFERENCE_POSTURE", "reference_hct"]

#: Posture row of the reference runs (posture 3 of each model's table).
REFERENCE_POSTURE = 3

#: (model, vehicle, speed [km/h]) -> HCT [s] of the full-FE reference runs.
REFERENCE_HCT: Mapping[tuple[str, str, float], float] = MappingProxyType(
    {
        ("THUMS", "FC", 30.0): 0.1733,
        ("THUMS", "FC", 40.0): 0.1390,
        ("THUMS", "FC", 50.0): 0.1150,
        ("GHBMC", "FC", 30.0): 0.1749,
        ("GHBMC", "FC", 40.0): 0.1397,
        ("GHBMC", "FC", 50.0): 0.1159,
    }
)


def reference_hct(model: str, vehicle: str, speed_kmh: float) -> float | None:
    """Return the reference HCT [s] of a model (THUMS, GHBMC) on a vehicle at a speed [km/h], or None."""
    return REFERENCE_HCT.get((str(model).upper(), str(vehicle), float(speed_kmh)))
