"""Atomic file output, shared by every subsystem: a file is either complete or absent, never half-written.

The content goes to a temporary file in the destination's folder, which is flushed, synced and then renamed
over the destination (``os.replace`` is atomic on POSIX and Windows for paths on one file system). The file
gets the permissions an ordinary ``open(path, "w")`` would give it (0666 less the process umask), not the
owner-only 0600 of the temporary file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

__all__ = ["atomic_path", "atomic_write", "write_bytes", "write_text"]


def _ordinary_file_mode() -> int:
    """Return 0o666 less the process umask: the mode ``open(path, "w")`` gives a new file."""
    umask = os.umask(0)  # reading the umask means setting it; done once, at import
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _ordinary_file_mode()


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``, on error delete it.

    For writers that want a file name rather than a stream (``matplotlib.savefig``, third-party libraries).
    The parent folder is created if missing.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_write(
    path: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8"
) -> Iterator[IO]:
    """Open a stream whose content replaces ``path`` atomically when the ``with`` block ends without error."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write supports mode 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        kwargs = {} if "b" in mode else {"encoding": encoding, "newline": ""}
        with open(tmp, mode, **kwargs) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically and return the path."""
    with atomic_write(path, "w") as stream:
        stream.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_write(path, "wb") as stream:
        stream.write(data)
    return Path(path)
