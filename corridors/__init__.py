"""Stiffness corridors and generic-vehicle (GV) foam calibration (procedure section 1).

Package data: ``data/gv_foam_parameters.csv``, the published GV foam and interface parameters.
"""

from pedcert.corridors.errors import CorridorInputError, FitError
from pedcert.corridors.impactor import Impactor
from pedcert.corridors.layer_model import layer_force, layer_force_function
from pedcert.corridors.parameters import (
    LOAD_CASES,
    REGION_LOAD_CASES,
    REGIONS,
    FoamParameters,
    published_parameters,
    region_of_load_case,
)

__all__ = [
    "LOAD_CASES",
    "REGIONS",
    "REGION_LOAD_CASES",
    "CorridorInputError",
    "FitError",
    "FoamParameters",
    "Impactor",
    "layer_force",
    "layer_force_function",
    "published_parameters",
    "region_of_load_case",
]
