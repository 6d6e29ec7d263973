r"""LS-DYNA export of a GV foam parameter set: ``*MAT_FU_CHANG_FOAM_LOG_LOG_INTERPOLATION`` with its table.

Written with ``ansys-dyna-core``'s keyword classes (optional extra ``pedcert[dyna]``), in LS-DYNA units
kg, mm, ms (stress GPa, density kg/mm^3). The deck holds, as the procedure describes:

- ``*MAT_FU_CHANG_FOAM_LOG_LOG_INTERPOLATION`` (MID, RO, E = the largest foam slope, TBID, RIULD = 1:
  rate-independent unloading from the first curve of the table; HU = 0);
- ``*DEFINE_TABLE`` with three strain rates [1/ms]: 0 for the unloading curve, then two equal loading
  curves at ``LOADING_RATES``, so the response has no strain-rate dependency;
- three ``*DEFINE_CURVE`` keywords (engineering strain [-] vs. stress [GPa], compression positive).

The loading curve is the piecewise-linear law T1, T2, T3, E1, E2 up to ``MAX_STRAIN``, sampled densely (and
exactly at E1, E2) so that log-log interpolation reproduces it. The unloading curve from ``MAX_STRAIN`` is
:math:`\sigma_L(\varepsilon_m)(\varepsilon/\varepsilon_m)^n` with the exponent that dissipates the
fraction AB of the loading energy, as the layer model does for forces (:mod:`.layer_model`).
Check the RIULD and table conventions against the keyword manual of your LS-DYNA version.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pedcert.atomic import write_text
from pedcert.corridors.errors import CorridorInputError
from pedcert.corridors.parameters import FoamParameters

__all__ = ["LOADING_RATES", "MAX_STRAIN", "foam_keywords", "loading_curve", "unloading_curve", "write_deck"]

#: Strain rates [1/ms] of the two equal loading curves of the table.
LOADING_RATES: tuple[float, float] = (1.0e-3, 1.0e3)
#: Largest strain of the curves [-].
MAX_STRAIN = 0.95
_GPA = 1e-9  # Pa -> GPa


def _dyna():
    try:
        from ansys.dyna.core import Deck
        from ansys.dyna.core import keywords as kwd
    except ImportError:  # pragma: no cover - the extra is in dev
        raise CorridorInputError(
            "LS-DYNA export needs ansys-dyna-core",
            value="ansys.dyna.core",
            fix="pip install 'pedcert[dyna]'",
        ) from None
    return Deck, kwd


def loading_curve(params: FoamParameters, points: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Return the loading curve: strain [-] and stress [Pa] of the piecewise-linear law."""
    strain = np.unique(
        np.concatenate([[0.0], np.geomspace(1e-4, MAX_STRAIN, points), [params.e1, params.e2]])
    )
    strain = strain[strain <= MAX_STRAIN]
    stress = (
        params.t1 * strain
        + (params.t2 - params.t1) * np.maximum(strain - params.e1, 0.0)
        + (params.t3 - params.t2) * np.maximum(strain - params.e2, 0.0)
    )
    return strain, stress


def unloading_curve(params: FoamParameters, points: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Return the unloading curve from MAX_STRAIN: strain [-] and stress [Pa], dissipating AB."""
    strain, stress = loading_curve(params, 400)
    energy = float(np.trapezoid(stress, strain))
    exponent = max(stress[-1] * strain[-1] / ((1.0 - params.absorption) * energy) - 1.0, 0.0)
    grid = np.concatenate([[0.0], np.geomspace(1e-4, MAX_STRAIN, points)])
    return grid, stress[-1] * (grid / MAX_STRAIN) ** exponent


def foam_keywords(params: FoamParameters, material_id: int = 1, first_id: int | None = None) -> list:
    """Return the ansys-dyna-core keywords: material, table, unloading and two loading curves."""
    _, kwd = _dyna()
    import pandas as pd

    if material_id < 1:
        raise CorridorInputError("material id must be positive", value=material_id, fix="pass an id >= 1")
    table_id = first_id if first_id is not None else 100 * material_id
    lsdyna = params.to_lsdyna_units()
    modulus = max(params.t1, params.t2, params.t3) * _GPA
    material = kwd.MatFuChangFoamLogLogInterpolation(
        mid=material_id, ro=lsdyna["RO"], e=modulus, tbid=table_id, riuld=1.0, hu=0.0
    )
    table = kwd.DefineTable(tbid=table_id)
    table.points = [0.0, *LOADING_RATES]
    curves = []
    for offset, (strain, stress) in enumerate(
        (unloading_curve(params), loading_curve(params), loading_curve(params)), start=1
    ):
        curve = kwd.DefineCurve(lcid=table_id + offset)
        curve.curves = pd.DataFrame({"a1": strain, "o1": stress * _GPA})
        curves.append(curve)
    return [material, table, *curves]


def write_deck(
    params: FoamParameters | Sequence[FoamParameters],
    path: str | Path,
    material_id: int = 1,
    title: str | None = None,
) -> Path:
    """Write the foam deck(s) (LS-DYNA units kg, mm, ms, GPa) to ``path`` atomically; return the path.

    Several parameter sets get consecutive material ids from ``material_id`` (tables at 100 x id).
    """
    sets = [params] if isinstance(params, FoamParameters) else list(params)
    if not sets:
        raise CorridorInputError("no parameter set to export", value=[], fix="pass at least one set")
    deck_class, _ = _dyna()
    deck = deck_class()
    regions = ", ".join(p.region for p in sets)
    deck.title = title or f"pedcert GV foam: {regions} (kg, mm, ms, GPa)"
    for index, item in enumerate(sets):
        deck.extend(foam_keywords(item, material_id + index))
    return write_text(path, deck.write())
