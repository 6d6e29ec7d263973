"""Output paths of :mod:`pedcert.corridors`: checked before any computation, write failures as one error.

:func:`check_output_path` tells, before a build or a fit runs, whether a file can be written at a path (not a
folder, not through a file, in a folder the process may write to); :func:`check_distinct` that no
output overwrites an input or another output. :func:`writing` turns an :class:`OSError` raised while
writing (no permission, a read-only file system, a full disk) into an :class:`~pedcert.errors.OutputError`
naming the path, the cause and the fix. The writers write atomically (:mod:`pedcert.atomic`), so nothing
half-written is left.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from pedcert.errors import OutputError

__all__ = ["check_distinct", "check_output_path", "output_error", "writing"]

#: The fix of a write failure, by errno.
_FIXES: dict[int, str] = {
    errno.ENOSPC: "free disk space or write to another disk",
    errno.EDQUOT: "free space within your disk quota or write to another disk",
    errno.EACCES: "write to a folder you may write to, or change its permissions",
    errno.EPERM: "write to a folder you may write to, or change its permissions",
    errno.EROFS: "the file system is read-only: write to another folder",
    errno.EISDIR: "a folder is in the way: give a file name",
    errno.ENOTDIR: "a file is in the way: choose a path whose folders are folders",
    errno.ENAMETOOLONG: "use a shorter path",
}


def output_error(path: str | os.PathLike[str], what: str, cause: str, fix: str) -> OutputError:
    """Return the :class:`OutputError` "``path``: cannot write the ``what``: ``cause``; fix: ``fix``"."""
    where = os.fspath(path)
    return OutputError(f"{where}: cannot write the {what}: {cause}; nothing was written; fix: {fix}")


def check_output_path(path: str | os.PathLike[str], what: str, example: str = "out") -> Path:
    """Check that a file can be written at ``path`` (call it before computing the file's content).

    Parameters
    ----------
    path
        The output file. Missing parent folders are fine (the writers create them).
    what
        What the file holds, for the message (e.g. ``"corridors CSV (-o)"``).
    example
        A file name the fix suggests when ``path`` is a folder (e.g. ``"corridors.csv"``).

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    OutputError
        When ``path`` is empty, a folder, not a regular file or a read-only file, goes through a file, or
        lies in a folder the process may not write to (:func:`os.access`; permissions do not stop root,
        and a write may still fail later, which :func:`writing` reports).
    """
    text = os.fspath(path)
    if not text.strip():
        raise output_error(text, what, "the path is empty", "give a file name")
    try:
        return _check_output_path(Path(text), what, example)
    except (OSError, ValueError) as error:  # a name too long, a NUL character, a loop of links
        if isinstance(error, OutputError):
            raise
        cause = getattr(error, "strerror", None) or str(error)
        raise output_error(text, what, cause, "check the path (a shorter one, plain characters)") from error


def _check_output_path(target: Path, what: str, example: str) -> Path:
    if target.is_dir():
        raise output_error(target, what, "it is a folder", f"give a file name, e.g. {target / example}")
    if target.exists() and not target.is_file():
        raise output_error(
            target, what, "it is not a regular file (a device, pipe or socket)", "give a file name"
        )
    if target.exists() and not os.access(target, os.W_OK):
        raise output_error(
            target, what, "the file is read-only", "make it writable (chmod u+w) or choose another name"
        )
    folder = target.absolute().parent
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise output_error(
            target,
            what,
            f"the path goes through {folder}, which is a file, not a folder",
            "choose another folder, or move that file away",
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise output_error(
            target,
            what,
            f"no permission to write in the folder {folder}",
            "write to a folder you may write to, or change its permissions",
        )
    return target


def check_distinct(outputs: Mapping[str, str | os.PathLike[str]], inputs: Iterable[str] = ()) -> None:
    """Check that no two ``outputs`` (``{option: path}``) are one file and that none is one of the ``inputs``.

    Raises
    ------
    OutputError
        Naming the two options (or the output and the input) and the path.
    """
    seen: dict[str, str] = {_key(p): "an input file" for p in inputs}
    for option, path in outputs.items():
        key = _key(path)
        if key in seen:
            raise output_error(
                path,
                f"output of {option}",
                f"it is also {seen[key]}, which it would overwrite",
                "give each output its own file name",
            )
        seen[key] = f"the output of {option}"


def _key(path: str | os.PathLike[str]) -> str:
    """Return the file a path names, for comparing paths (links resolved, never raising)."""
    return os.path.normcase(os.path.realpath(os.fspath(path)))


@contextmanager
def writing(path: str | os.PathLike[str], what: str) -> Iterator[None]:
    """Turn an :class:`OSError` of the ``with`` block into an :class:`OutputError` naming the path and fix.

    An :class:`OutputError` passes unchanged. Use it around an atomic write, which leaves nothing behind.
    """
    try:
        yield
    except OutputError:
        raise
    except OSError as error:
        cause = error.strerror or str(error) or type(error).__name__
        fix = _FIXES.get(error.errno or 0, "check the path and the disk")
        raise output_error(path, what, cause, fix) from error
