"""Atomic output, shared by every subsystem: a file or a folder is complete or absent, never half-written.

Files: the content goes to a temporary file in the destination's folder, which is flushed, synced and then
renamed over the destination (``os.replace`` is atomic on POSIX and Windows for paths on one file system). The
file gets the permissions an ordinary ``open(path, "w")`` would give it (0666 less the process umask), not the
owner-only 0600 of the temporary file.

Folders (:func:`atomic_folder`): everything is written into a hidden staging folder beside the destination,
which then replaces the destination as a whole (old files of an earlier run never stay beside new ones). A
folder carries a manifest (:func:`write_manifest`: every file's size and SHA-256, written last), so a reader
can tell a complete folder from one that a full disk, a killed process or a bad copy left incomplete
(:func:`check_manifest`). Only an empty folder or one with a pedcert manifest is ever replaced, so an ``-o``
aimed at a folder of the user's own files is refused instead of emptied.

Output paths are checked before a computation starts (:func:`check_output_folder`, :func:`check_output_file`);
a failure to write (no permission, a full disk) becomes one :class:`~pedcert.errors.OutputError` naming the
path, the cause and the fix.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from pedcert.errors import OutputError

__all__ = [
    "MANIFEST",
    "atomic_folder",
    "atomic_path",
    "atomic_write",
    "check_manifest",
    "check_output_file",
    "check_output_folder",
    "output_error",
    "staging_folder",
    "write_bytes",
    "write_manifest",
    "write_text",
]

#: File name of a folder's manifest.
MANIFEST = "manifest.json"
#: Schema tag of the manifest.
MANIFEST_SCHEMA = "pedcert.manifest/1"


def _process_umask() -> int:
    """Return the process umask (reading it means setting it; done once, at import)."""
    umask = os.umask(0)
    os.umask(umask)
    return umask


_UMASK = _process_umask()
#: Modes ``open(path, "w")`` and ``os.mkdir(path)`` give a new file and folder: 0666, 0777 less the umask.
_FILE_MODE = 0o666 & ~_UMASK
_FOLDER_MODE = 0o777 & ~_UMASK


def output_error(path: str | os.PathLike[str], error: OSError) -> OutputError:
    """Turn an OS error while writing ``path`` into an :class:`OutputError` naming the cause and the fix."""
    cause = error.strerror or str(error)
    if error.errno == errno.ENOSPC:
        fix = "free some space or write elsewhere with -o"
    elif error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        fix = "choose a folder you may write (-o) or change its permissions"
    elif error.errno in (errno.ENOTDIR, errno.EEXIST, errno.EISDIR):
        fix = "a file or folder is in the way: choose another path or delete it"
    else:
        fix = "check the path and the disk"
    where = f" ({error.filename})" if error.filename and str(error.filename) != str(path) else ""
    return OutputError(f"cannot write {path}: {cause}{where}; nothing was left half-written: {fix}")


def _writable_parent(path: Path) -> Path:
    """Return the nearest existing ancestor of ``path``; an error if it is a file (a path through a file)."""
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: {parent} is a file, not a folder: choose another path")
    return parent


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """Check, before any computation, that a file can be written at ``path``; return it as a Path.

    Raises
    ------
    OutputError
        ``path`` is a folder, runs through a file, or its folder is not writable by this process.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError(
            f"cannot write the file {target}: it is a folder: give a file name, e.g. {target}/out"
        )
    parent = _writable_parent(target)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {target}: no permission to write in {parent}: choose another path")
    return target


def _replaceable(folder: Path) -> bool:
    """Tell whether pedcert may replace a folder: empty, or holding a pedcert manifest (pedcert wrote it)."""
    return not any(folder.iterdir()) or (folder / MANIFEST).is_file()


def check_output_folder(path: str | os.PathLike[str]) -> Path:
    """Check, before any computation, that :func:`atomic_folder` can write ``path``; return it as a Path.

    Raises
    ------
    OutputError
        ``path`` is a file, runs through a file, is a folder of files pedcert did not write (no manifest),
        or its parent is not writable by this process.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputError(f"cannot write the folder {target}: a file of that name exists: choose another -o")
    if target.is_dir() and not _replaceable(target):
        raise OutputError(
            f"{target} is a folder of other files (no {MANIFEST} of pedcert): pedcert replaces an output "
            "folder as a whole, so give a new or empty folder, or one pedcert wrote"
        )
    parent = _writable_parent(target)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {target}: no permission to write in {parent}: choose another -o")
    return target


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(folder: str | os.PathLike[str]) -> Path:
    """Write ``folder/manifest.json``: size and SHA-256 of every file below it (the manifest last)."""
    root = Path(folder)
    files = {}
    for path in sorted(root.rglob("*")):
        if path.is_file() and path.name != MANIFEST:
            files[path.relative_to(root).as_posix()] = {"bytes": path.stat().st_size, "sha256": _sha256(path)}
    text = json.dumps({"schema": MANIFEST_SCHEMA, "files": files}, indent=1, sort_keys=True) + "\n"
    return write_text(root / MANIFEST, text)


def check_manifest(folder: str | os.PathLike[str], *, hashes: bool = True) -> str | None:
    """Return None when every file the manifest lists is there unchanged, else what is wrong (one line).

    ``hashes=False`` compares sizes only (cheap, for checks on every case of a rerun); files the manifest
    does not list are not checked (a sweep adds its ``case.json``).
    """
    root = Path(folder)
    path = root / MANIFEST
    if not path.is_file():
        return f"{MANIFEST} is missing (the folder is incomplete, or was written by an older pedcert)"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        listed = manifest["files"] if manifest.get("schema") == MANIFEST_SCHEMA else None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError, KeyError, TypeError):
        listed = None
    if not isinstance(listed, dict):
        return f"{MANIFEST} is not a pedcert manifest (damaged)"
    for name, entry in listed.items():
        file = root / name
        if not file.is_file():
            return f"{name} is missing"
        if not isinstance(entry, dict) or file.stat().st_size != entry.get("bytes"):
            return f"{name} does not match the manifest (size changed: damaged or truncated)"
        if hashes and _sha256(file) != entry.get("sha256"):
            return f"{name} does not match the manifest (content changed since it was written)"
    return None


def staging_folder(parent: str | os.PathLike[str], name: str) -> Path:
    """Create a new hidden folder ``.<name>.<random>.tmp`` in ``parent`` with the mode of an ordinary folder.

    ``tempfile.mkdtemp`` gives 0700 whatever the umask; a folder that is renamed into place as an output
    must get what ``os.mkdir`` would give (0777 less the umask), so that others may read it.
    """
    stage = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=parent))
    os.chmod(stage, _FOLDER_MODE)
    return stage


@contextmanager
def atomic_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield an empty staging folder; on success it replaces ``path`` as a whole, on error it is removed.

    Write the folder's files into the staging folder and its manifest last (:func:`write_manifest`). The
    destination is checked first (:func:`check_output_folder`); a write that fails for lack of space or
    permission becomes one :class:`OutputError` and leaves the destination as it was.
    """
    target = check_output_folder(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        stage = staging_folder(target.parent, target.name)
    except OSError as error:
        raise output_error(target, error) from None
    try:
        yield stage
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            os.replace(target, old / target.name)
        os.replace(stage, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as error:
        shutil.rmtree(stage, ignore_errors=True)
        raise output_error(target, error) from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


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
