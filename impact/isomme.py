"""ISO-MME (ISO/TS 13499) export of a run, written with ``pyisomme``, for the crash-analysis tools in use.

``pyisomme`` 1.1.0 pins numpy ~= 1.26 in its metadata but works with numpy 2; install it without its pins,
beside the packages it imports (see :data:`INSTALL_LINE`). When it is missing, :func:`write_isomme` raises
:class:`IsoMmeMissingError` naming that line.

Channels (16-character ISO codes; test object ``D`` = the pedestrian, ``1`` = the vehicle; fine location 3
``VH`` = 50th percentile human male; filter class ``0`` = unfiltered; SI units, time in s, every 0.1 ms):

=========================  ==================================================================
``D0HEADCG00VHDS{X,Y,Z}0``  HC position [m], stationary-vehicle view (likewise for the sensors below)
``D0CESP0100VHDS?0``        C1;   ``D0CESP0700VHDS?0`` C7;   ``D0THSP1200VHDS?0`` T12
``D0ACTB0000VHDS?0``        AC (midpoint of the acetabula)
``D0KNEE{RI,LE}00VHDS?0``   KR, KL (patella centres)
``D0ANKL{RI,LE}00VHDS?0``   MR, ML (inter-malleolar points)
``D0HEADCG00VHAC{X,Y,Z,R}0`` head (HC) acceleration [m/s^2], global frame, components and resultant
``D0HEADCG00VHFOR0``        head-vehicle contact force, resultant [N]
``10VEHC<NN>0000FOR0``      contact force of vehicle region NN on the pedestrian, resultant [N], numbered
                           along the profile: 01 spoiler, 02 bumper, 03 grill, 04 bonnet leading edge,
                           05 bonnet, 06 windscreen, 07 roof; SU = the total
``10VEHCCG0000VEX0``        vehicle speed [m/s];  ``10VEHCCG0000DSX0`` vehicle displacement [m]
=========================  ==================================================================
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pedcert.impact.errors import ImpactInputError

__all__ = ["INSTALL_LINE", "IsoMmeMissingError", "channel_codes", "read_isomme", "write_isomme"]

#: How to install pyisomme beside numpy 2 (its own metadata pins numpy ~= 1.26).
INSTALL_LINE = (
    "pip install pandas astropy plotly python-pptx jinja2 tqdm typing_extensions && "
    "pip install --no-deps pyisomme==1.1.0"
)

_SENSOR_CODES = {
    "HC": "D0HEADCG00VHDS",
    "C1": "D0CESP0100VHDS",
    "C7": "D0CESP0700VHDS",
    "T12": "D0THSP1200VHDS",
    "AC": "D0ACTB0000VHDS",
    "KR": "D0KNEERI00VHDS",
    "KL": "D0KNEELE00VHDS",
    "MR": "D0ANKLRI00VHDS",
    "ML": "D0ANKLLE00VHDS",
}
_REGION_CODES = {
    "spoiler": "01",
    "bumper": "02",
    "grill": "03",
    "bonnet_leading_edge": "04",
    "bonnet": "05",
    "windscreen": "06",
    "roof": "07",
    "total": "SU",
}


class IsoMmeMissingError(ImpactInputError):
    """``pyisomme`` is not installed; the message gives the install line."""


def _pyisomme() -> Any:
    try:
        import pyisomme
    except ImportError as error:
        raise IsoMmeMissingError(
            f"writing ISO-MME needs pyisomme, which is not importable ({error}); "
            f"install it with: {INSTALL_LINE}"
        ) from None
    return pyisomme


def channel_codes(result: Any) -> dict[str, tuple[np.ndarray, str]]:
    """Return the run's channels: ISO code -> (values, unit) on ``result.time`` (SI)."""
    channels: dict[str, tuple[np.ndarray, str]] = {}
    for name, code in _SENSOR_CODES.items():
        if name in result.sensors:
            track = result.sensor(name)
            for a, axis in enumerate("XYZ"):
                channels[f"{code}{axis}0"] = (track[:, a], "m")
    acc = np.asarray(result.head_acceleration_components)
    for a, axis in enumerate("XYZ"):
        channels[f"D0HEADCG00VHAC{axis}0"] = (acc[:, a], "m/s^2")
    channels["D0HEADCG00VHACR0"] = (np.asarray(result.head_acceleration), "m/s^2")
    channels["D0HEADCG00VHFOR0"] = (np.asarray(result.head_force), "N")
    for region, code in _REGION_CODES.items():
        values = result.total_force if region == "total" else None
        if region in result.regions:
            values = result.force(region)
        if values is not None:
            channels[f"10VEHC{code}0000FOR0"] = (np.asarray(values), "N")
    channels["10VEHCCG0000VEX0"] = (np.asarray(result.vehicle_speed), "m/s")
    channels["10VEHCCG0000DSX0"] = (np.asarray(result.vehicle_displacement), "m")
    return channels


def write_isomme(result: Any, folder: str | os.PathLike[str], test_number: str = "PEDCERT") -> Path:
    """Write the ISO-MME data set of ``result`` (:class:`~pedcert.impact.result.ImpactResult`) to ``folder``.

    The folder holds ``<test_number>.mme`` and ``Channel/<test_number>.chn``, ``.001``, ... It is written
    into a temporary folder beside ``folder`` and renamed into place (the pedcert.atomic rule for folders),
    so it is complete or absent.
    """
    pyisomme = _pyisomme()
    import pandas as pd

    folder = Path(folder)
    time = np.asarray(result.time, dtype=float)
    channels = []
    names = {f"10VEHC{c}0000FOR0": f"contact force {r}" for r, c in _REGION_CODES.items()}
    for code, (values, unit) in channel_codes(result).items():
        frame = pd.DataFrame({"value": np.asarray(values, dtype=float)}, index=time)
        info = [("Name of the channel", names.get(code, code)), ("Reference channel", "implicit")]
        channels.append(pyisomme.Channel(code, frame, unit=unit, info=info))
    test_info = [
        ("Data format edition number", "1.6"),
        ("Laboratory name", "pedcert"),
        (
            "Title",
            f"pedcert pedestrian impact {result.vehicle} {result.speed * 3.6:.1f} km/h {result.posture}",
        ),
        ("Type of the test", "Pedestrian impact simulation (multibody)"),
        ("Number of test objects", 2),
        ("Name of test object 1", f"generic vehicle {result.vehicle}"),
        ("Velocity test object 1", f"{result.speed:.6g}"),
        ("Name of test object 2", f"pedestrian {result.posture}"),
    ]
    iso = pyisomme.Isomme(test_number=test_number, test_info=test_info, channels=channels)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    try:
        iso.write(tmp / "data")
        old = None
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=folder.parent))
            os.replace(folder, old / "data")
        os.replace(tmp / "data", folder)
        if old is not None:
            shutil.rmtree(old)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def read_isomme(folder: str | os.PathLike[str]) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    """Read an ISO-MME folder back with pyisomme: code -> (time [s], values, unit)."""
    pyisomme = _pyisomme()
    iso = pyisomme.Isomme().read(Path(folder))
    out = {}
    for channel in iso.channels:
        data = channel.data
        out[str(channel.code)] = (
            np.asarray(data.index, dtype=float),
            data.iloc[:, 0].to_numpy(float),
            str(channel.unit),
        )
    return out
