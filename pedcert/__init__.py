"""pedcert: the simulation procedure of Euro NCAP's pedestrian human-body-model certification.

Three subpackages, one per stage of the procedure:

- :mod:`pedcert.corridors`: impactor force-deflection corridors and the CasADi calibration of the
  generic-vehicle (GV) foam, exported as LS-DYNA cards;
- :mod:`pedcert.posture`: inverse kinematics of the pedestrian to the posture table;
- :mod:`pedcert.impact`: the vehicle-pedestrian impact, head contact time, trajectories and contact forces.

This core holds only what all three share: the error hierarchy (:mod:`pedcert.errors`), atomic file output
(:mod:`pedcert.atomic`) and the ``pedcert`` command line (:mod:`pedcert.cli`).
"""

from importlib.metadata import PackageNotFoundError, version

from pedcert.errors import InputError, PedcertError, SolverError

try:
    __version__ = version("pedcert")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["InputError", "PedcertError", "SolverError", "__version__"]
