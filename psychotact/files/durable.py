"""Append-only logs written straight to the file descriptor, fsynced per record.

No user-space buffer: a failed write (a full disk, a file-size limit) raises at
once as :class:`LogWriteError`, naming the file, and nothing is left to flush
later, so closing never fails a second time. What was written before stays; a
record cut short by the failure is a torn last line, which the readers drop.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Callable
from pathlib import Path

from psychotact.errors import PsychotactError


class LogFailed(PsychotactError):
    """A log could not be written (said in the message): the run stopped, exit 1."""

    exit_code = 1


class LogWriteError(LogFailed):
    """A log could not be written: the run stops (stimulation first) and exits non-zero."""

    exit_code = 1

    def __init__(self, path: Path | str, error: OSError) -> None:
        self.path = Path(path)
        self.error = error
        code = errno.errorcode.get(error.errno or 0)
        why = error.strerror or str(error) or type(error).__name__
        super().__init__(
            f"cannot write {path}: {why}"
            + (f" ({code})" if code else "")
            + "; stimulation stopped, everything written before is kept"
        )


def write_guarded(path: Path | str, action: Callable[[], object]) -> None:
    """Run ``action()`` (a write of ``path``); an OSError becomes a LogWriteError."""
    try:
        action()
    except OSError as e:
        raise LogWriteError(path, e) from None


class AppendFile:
    """A file opened ``O_APPEND``: every :meth:`write` is on disk when it returns."""

    def __init__(self, path: Path, *, exclusive: bool = False) -> None:
        self.path = Path(path)
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_BINARY", 0)
        if exclusive:
            flags |= os.O_EXCL
        try:
            self._fd: int | None = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise
        except OSError as e:
            raise LogWriteError(self.path, e) from None

    @property
    def fd(self) -> int:
        if self._fd is None:
            raise LogWriteError(self.path, OSError(errno.EBADF, "the log is closed"))
        return self._fd

    def write(self, data: bytes) -> None:
        fd = self.fd
        view = memoryview(data)
        try:
            while view:
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        except OSError as e:
            raise LogWriteError(self.path, e) from None

    def size(self) -> int:
        return os.fstat(self.fd).st_size

    def truncate(self, size: int) -> None:
        try:
            os.ftruncate(self.fd, size)
            os.fsync(self.fd)
        except OSError as e:
            raise LogWriteError(self.path, e) from None

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)
