"""The one JIT configuration of pedcert's compiled kernels (numba), shared by corridors and impact.

Kernels are plain Python functions on floats, ints and numpy arrays, compiled by numba's ``njit`` (LLVM, no C
compiler on the user's machine) with:

- ``cache=True``: the machine code is written beside the source (``__pycache__``, or numba's user cache
  directory when the package folder is read-only; ``NUMBA_CACHE_DIR`` moves it), so a machine compiles once;
- ``error_model="numpy"``: a division by zero gives inf or NaN as in numpy, no Python exception check in
  the loops (the kernels guard their divisions as the reference code does);
- no ``fastmath``: the floating-point operations stay IEEE and in the written order, so a kernel gives the
  floats of its pure-Python reference (the tests compare them to 1e-12).

``PEDCERT_NO_JIT=1`` in the environment makes :func:`njit` return the plain function: the kernels then run
as the interpreted Python they are written in (slow; for debugging them line by line).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["JIT_ENABLED", "njit"]

F = TypeVar("F", bound=Callable[..., Any])

#: False when ``PEDCERT_NO_JIT`` is set to a non-empty value other than ``0``.
JIT_ENABLED = os.environ.get("PEDCERT_NO_JIT", "") in ("", "0")


def njit(function: F) -> F:
    """Compile ``function`` with pedcert's numba settings (see the module), lazily at its first call."""
    if not JIT_ENABLED:
        return function
    import numba

    return numba.njit(cache=True, error_model="numpy", nogil=True)(function)
