"""Errors of :mod:`pedcert.corridors`: bad curves, files and parameter sets, and failed fits.

Every message names where the problem is (file and line when there is one), the offending value, and the fix.
"""

from __future__ import annotations

from pathlib import Path

from pedcert.errors import InputError, SolverError

__all__ = ["CorridorInputError", "FitError", "where"]


def where(file: str | Path | None = None, line: int | None = None) -> str:
    """Return ``"file:line: "`` (or the parts that are known) to prefix an error message."""
    if file is None:
        return ""
    return f"{file}:{line}: " if line is not None else f"{file}: "


class CorridorInputError(InputError):
    """A curve, a corridor file, a load case or a parameter set is invalid.

    Parameters
    ----------
    message
        What is wrong.
    value
        The offending value.
    fix
        How to fix it.
    file, line
        Where the value comes from, when it comes from a file.
    """

    def __init__(
        self,
        message: str,
        *,
        value: object,
        fix: str,
        file: str | Path | None = None,
        line: int | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.line = line
        self.value = value
        self.fix = fix
        super().__init__(f"{where(file, line)}{message} (value: {value!r}); fix: {fix}")


class FitError(SolverError):
    """A calibration did not produce a usable parameter set; keeps the solver statistics for inspection."""

    def __init__(self, message: str, *, stats: dict[str, object] | None = None) -> None:
        self.stats = dict(stats or {})
        super().__init__(message)
