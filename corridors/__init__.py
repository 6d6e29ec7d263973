"""Stiffness corridors and generic-vehicle (GV) foam calibration (procedure section 1).

Package data: ``data/gv_foam_parameters.csv``, the published GV foam and interface parameters.
"""

__all__: list[str] = []
