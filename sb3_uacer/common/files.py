"""Files a run's resume, the report or a sweep reads: whole or absent after a kill or a machine crash,
readable by whoever may read the folder.

On a cluster's shared filesystem (NFS, Lustre, BeeGFS) a rename can reach the disk before the renamed
file's data does, so a crash of the node just after publishing could leave a pointer to nothing: each
file is fsync'd before it is renamed into place, and the folder after. ``tempfile`` makes its files
and folders for the owner only (0600, 0700), which the rename would keep; they get the modes a plain
``open`` or ``mkdir`` would have given them.
"""

from __future__ import annotations

import errno
import os
import tempfile
import warnings
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

try:
    import fcntl
except ModuleNotFoundError:  # Windows
    fcntl = None  # type: ignore[assignment]


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def share_like_open(path: str | os.PathLike[str]) -> None:
    """Give a file (0666) or folder (0777) made by ``tempfile`` the mode the umask gives new ones."""
    os.chmod(path, (0o777 if os.path.isdir(path) else 0o666) & ~_UMASK)


def sync(path: str | os.PathLike[str]) -> None:
    """fsync a file, or a folder (so that the names created or renamed in it are on disk)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def sync_tree(folder: str | os.PathLike[str]) -> None:
    """fsync every file and folder under ``folder``, and ``folder``."""
    for parent, _, names in os.walk(folder, topdown=False):
        for name in names:
            sync(os.path.join(parent, name))
        sync(parent)


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write ``data`` to ``path`` whole or not at all: a temporary file beside it, then a rename.

    A temporary file that a kill left from an earlier write of ``path`` is removed.
    """
    path = Path(path)
    for stale in path.parent.glob(f".{path.name}.*.tmp"):
        stale.unlink(missing_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "wb") as file:
            file.write(data.encode() if isinstance(data, str) else data)
            file.flush()
            os.fsync(file.fileno())
        share_like_open(temporary)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    sync(path.parent)


def publish(temporary: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Rename a written file or folder into place once its data is on disk."""
    if os.path.isdir(temporary):
        sync_tree(temporary)
    else:
        sync(temporary)
    os.replace(temporary, path)
    sync(os.path.dirname(os.path.abspath(path)))


_HELD: dict[str, int] = {}
"""The lock files this process holds, with how many nested ``exclusive_lock`` calls hold each."""


@contextmanager
def exclusive_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an advisory lock on the file ``path`` (created if absent) that other processes cannot take.

    Another holder makes it raise ``BlockingIOError`` at once, naming the file. Nested calls of one
    process on the same path pass (a sweep's run locks its folder, then trains it). The lock goes with
    the process, so a killed holder leaves nothing to clean up. A filesystem without locks (a Lustre
    mount without ``flock``) warns and goes on unlocked.
    """
    key = os.path.abspath(path)
    if key in _HELD or fcntl is None:  # no fcntl: not a POSIX system, nothing to lock with
        _HELD[key] = _HELD.get(key, 0) + 1
        try:
            yield
        finally:
            _HELD[key] -= 1
            if not _HELD[key]:
                del _HELD[key]
        return
    descriptor = os.open(key, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BlockingIOError(errno.EWOULDBLOCK, "another process holds the lock", key) from None
        except OSError as error:
            warnings.warn(
                f"{key}: this filesystem does not lock files ({error}); going on unlocked", stacklevel=3
            )
        _HELD[key] = 1
        try:
            yield
        finally:
            del _HELD[key]
    finally:
        os.close(descriptor)


def zip_members(path: str | os.PathLike[str]) -> list[tuple[str, int, int]] | None:
    """The members of a zip file (name, CRC-32, size) from its central directory; None if unreadable.

    What identifies a saved model's content without reading it: a copy keeps them, a new save changes them.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            return sorted((info.filename, info.CRC, info.file_size) for info in archive.infolist())
    except (OSError, zipfile.BadZipFile):
        return None
