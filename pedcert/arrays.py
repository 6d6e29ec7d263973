"""Read-only arrays: how results and parameter sets keep their arrays from being changed after creation."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["read_only"]


def read_only(values: Any, dtype: Any = float) -> np.ndarray:
    """Return a new array of ``values`` (copied, ``dtype``) that cannot be written to.

    Writing to it raises ``ValueError: assignment destination is read-only``; results store their arrays
    through this so that a caller's later change to its input cannot reach them either.
    """
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array
