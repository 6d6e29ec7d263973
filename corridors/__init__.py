"""Stiffness corridors and generic-vehicle (GV) foam calibration (procedure section 1).

Package data: ``data/gv_foam_parameters.csv``, the published GV foam and interface parameters;
``data/demo_fleet.csv``, a SYNTHETIC demo fleet (11 made-up vehicles x 8 load cases) and
``data/make_demo_fleet.py``, the seeded script that made it.
"""

from pedcert.corridors.corridor import (
    DEFAULT_STEP,
    Band,
    Containment,
    Corridor,
    build_corridor,
    build_corridors,
    read_corridors_csv,
    write_corridors_csv,
)
from pedcert.corridors.curves import (
    SYNTHETIC_NOTE,
    ForceDeflectionCurve,
    demo_fleet_curves,
    read_curve_csv,
    read_curves,
    read_curves_table,
)
from pedcert.corridors.errors import CorridorInputError, FitError
from pedcert.corridors.fit import fit_region
from pedcert.corridors.fit_result import FitResult, LoadCaseFit, evaluate_fit, load_fit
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
    "DEFAULT_STEP",
    "LOAD_CASES",
    "REGIONS",
    "REGION_LOAD_CASES",
    "SYNTHETIC_NOTE",
    "Band",
    "Containment",
    "Corridor",
    "CorridorInputError",
    "FitError",
    "FitResult",
    "FoamParameters",
    "ForceDeflectionCurve",
    "Impactor",
    "LoadCaseFit",
    "build_corridor",
    "build_corridors",
    "demo_fleet_curves",
    "evaluate_fit",
    "fit_region",
    "layer_force",
    "layer_force_function",
    "load_fit",
    "published_parameters",
    "read_corridors_csv",
    "read_curve_csv",
    "read_curves",
    "read_curves_table",
    "region_of_load_case",
    "write_corridors_csv",
]
