"""Atomic, durable file writes: temp file in the same folder, fsync, rename."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

NEW_FILE_MODE = 0o644


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` survive a power cut."""
    with contextlib.suppress(OSError):  # some file systems refuse O_RDONLY on dirs
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _keep_backup(path: Path) -> None:
    """The current ``path`` also as ``<name>.bak``, with ``path`` left in place: renaming it
    away first left no file at all if anything (a stop signal, a power cut) came between
    that rename and the new file's."""
    bak = path.with_name(path.name + ".bak")
    fd, tmp = tempfile.mkstemp(prefix=f".{bak.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        os.unlink(tmp)
        try:
            os.link(path, tmp)  # the same bytes under a second name
        except OSError:  # a file system without hard links
            shutil.copyfile(path, tmp)
        os.replace(tmp, bak)
    except OSError as e:  # name the backup meant, not its temporary file
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise OSError(e.errno, e.strerror, str(bak)) from e
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_atomic(path: Path, data: str | bytes, *, backup: bool = False) -> None:
    """Replace ``path`` with ``data`` so that a reader sees old or new, never half.

    With ``backup``, the previous content is kept as ``<name>.bak``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:  # name the file meant, not the temporary one
        raise OSError(e.errno, e.strerror, str(path)) from None
    try:
        # mkstemp makes the file private (0600); keep the old file's mode, or the usual 0644.
        os.fchmod(fd, path.stat().st_mode & 0o777 if path.exists() else NEW_FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        if backup and path.exists():
            _keep_backup(path)
        os.replace(tmp, path)
    except OSError as e:  # a full disk, a file-size limit: name the file meant
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if e.filename is not None and e.filename != tmp:
            raise  # the backup: it names its own file
        raise OSError(e.errno, e.strerror, str(path)) from e
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    fsync_dir(path.parent)
