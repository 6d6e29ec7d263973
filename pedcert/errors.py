"""The error hierarchy shared by every pedcert subsystem.

Every error pedcert raises on purpose derives from :class:`PedcertError` and also from the builtin it refines,
so callers can catch either: ``except ValueError`` keeps working, ``except PedcertError`` catches everything
pedcert says about its inputs or its solvers. The command line turns a :class:`PedcertError` into one line on
stderr and exit code 2.

Messages say what was wrong, the offending value, and how to fix it.
"""

from __future__ import annotations

__all__ = ["InputError", "OutputError", "PedcertError", "SolverError"]


class PedcertError(Exception):
    """Base class of every error pedcert raises deliberately."""


class InputError(PedcertError, ValueError):
    """An input (argument, file, table cell) is invalid; the message names it, its value and the fix."""


class SolverError(PedcertError, RuntimeError):
    """A numerical procedure failed (no convergence, instability); the message says when and where."""


class OutputError(PedcertError, OSError):
    """An output cannot be written (a file in the way, a foreign folder, no permission, a full disk).

    The message names the path, the cause and the fix; nothing half-written is left behind.
    """
