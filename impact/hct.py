"""Head contact time (HCT) as procedure section 5 defines it, and the head-impact figures of a run.

``HCT = H - C``:

- ``C``: the first increase of the bumper contact force: the first sample at which it exceeds
  ``force_threshold`` (the bumper force is exactly zero before contact in pedcert).
- ``H`` from the head-vehicle contact force: the first sample at which it exceeds ``force_threshold``.
- ``H`` from the resultant head acceleration: the start of the rise that leads to its maximum (head impact):
  from the maximum within ``window`` after the first head contact, walk back while the acceleration keeps
  falling; the sample where it stops falling is the start of the rise.

pedcert's bodies are rigid, so the head's acceleration at impact is an impulse that starts with the contact
force; before it, the neck already accelerates the head. The acceleration onset is therefore reported, but
:attr:`HeadContactTimes.hct` uses ``H`` from the contact force, the procedure's fallback "where that is not
clear", which is also the definition that is independent of the output filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["HeadContactTimes", "head_contact_times"]

#: Force above which a contact force counts as non-zero [N].
FORCE_THRESHOLD = 1.0
#: Time after the first head contact within which the head-acceleration maximum of the impact is sought [s].
ACCELERATION_WINDOW = 0.02


@dataclass(frozen=True)
class HeadContactTimes:
    """C, H and HCT of one run [s] (None where the event does not occur).

    Attributes
    ----------
    c : float | None
        First increase of the bumper contact force [s].
    h_force : float | None
        First non-zero head-vehicle contact force [s].
    h_acceleration : float | None
        Start of the rise of the resultant head acceleration to its impact maximum [s].
    hct : float | None
        ``h_force - c`` [s].
    """

    c: float | None
    h_force: float | None
    h_acceleration: float | None
    hct: float | None


def _first_above(signal: np.ndarray, threshold: float) -> int | None:
    hits = np.flatnonzero(np.asarray(signal) > threshold)
    return int(hits[0]) if len(hits) else None


def head_contact_times(
    time: np.ndarray,
    bumper_force: np.ndarray,
    head_force: np.ndarray,
    head_acceleration: np.ndarray,
    force_threshold: float = FORCE_THRESHOLD,
    window: float = ACCELERATION_WINDOW,
) -> HeadContactTimes:
    """C, H (force and acceleration) and HCT from time histories (SI, same time base)."""
    time = np.asarray(time, dtype=float)
    ic = _first_above(bumper_force, force_threshold)
    ih = _first_above(head_force, force_threshold)
    c = None if ic is None else float(time[ic])
    h_force = None if ih is None else float(time[ih])
    h_acc = None
    if ih is not None:
        acc = np.asarray(head_acceleration, dtype=float)
        stop = int(np.searchsorted(time, time[ih] + window, side="right"))
        peak = ih + int(np.argmax(acc[ih:stop]))
        k = peak
        while k > 0 and acc[k - 1] <= acc[k]:
            k -= 1
        h_acc = float(time[k])
    hct = None if (c is None or h_force is None) else h_force - c
    return HeadContactTimes(c=c, h_force=h_force, h_acceleration=h_acc, hct=hct)
