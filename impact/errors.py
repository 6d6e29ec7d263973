"""Errors of :mod:`pedcert.impact`: bad inputs (vehicle files, speeds, options) and failed simulations."""

from __future__ import annotations

from pedcert.errors import InputError, SolverError

__all__ = ["ComparisonInputError", "ImpactInputError", "SimulationUnstableError"]


class ImpactInputError(InputError):
    """An impact input (vehicle file, category, speed, time step, option) is invalid."""


class ComparisonInputError(ImpactInputError):
    """A comparison input (imported FE result, source folder, signals) is invalid; the message says the fix.

    Raised for an imported CSV or ISO-MME file that cannot be read, a folder that is none of the sources
    ``pedcert compare`` reads, or signals that do not match.

    :class:`pedcert.impact.hct.TimeHistoryError` (invalid time histories given to the HCT definition)
    derives from it, so ``except ComparisonInputError`` also catches what the HCT definition raises on
    imported data.
    """


class SimulationUnstableError(SolverError):
    """A simulation went unstable (non-finite state or energy blow-up); the message says when and where.

    Attributes
    ----------
    time : float
        Simulated time [s] at which the instability was detected.
    where : str
        What went wrong and where (state entry, body, energy figures).
    """

    def __init__(self, message: str, time: float, where: str) -> None:
        super().__init__(message)
        self.time = time
        self.where = where
