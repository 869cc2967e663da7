"""One writer per subject folder: an OS file lock, held while a session, a calibration or the
mapping editor runs.

``sub-<ID>/.psychotact.lock`` is locked with ``flock`` (POSIX) or ``msvcrt.locking``
(Windows). The operating system drops the lock when the holder exits, however it
exits (kill -9 included), so a lock left by a dead process is simply taken over. The
holder writes its pid and command into the file, only so that a refused second
writer can say who holds it. A lock is per open file: a second acquire in the same
process is refused too.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from psychotact.errors import InputError
from psychotact.files.jsontext import loads as read_json

LOCK_FILE = ".psychotact.lock"
_INFO_AT = 1  # byte 0 is the one locked on Windows (a locked range cannot be read there)


class SubjectBusy(InputError):
    """Another process is writing this subject's data (exit 2)."""


def lock_path(subject_dir: Path) -> Path:
    return Path(subject_dir) / LOCK_FILE


def this_command() -> str:
    argv = [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else ["python"]
    return " ".join(argv)[:300]


def _try_lock(fd: int) -> bool:
    if sys.platform == "win32":  # pragma: no cover - exercised on Windows only
        import msvcrt

        os.lseek(fd, 0, os.SEEK_SET)
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _unlock(fd: int) -> None:
    if sys.platform == "win32":  # pragma: no cover
        import msvcrt

        os.lseek(fd, 0, os.SEEK_SET)
        with contextlib.suppress(OSError):
            msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
        return
    import fcntl

    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_UN)


def read_holder(path: Path) -> dict[str, object]:
    """What the holder wrote about itself ({} if nothing readable)."""
    try:
        raw = Path(path).read_bytes()[_INFO_AT:]
        data = read_json(raw.decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _describe(holder: dict[str, object]) -> str:
    pid = holder.get("pid", "?")
    command = holder.get("command") or "unknown command"
    since = holder.get("since")
    return f"pid {pid} ({command})" + (f" since {since}" if since else "")


@dataclass
class SubjectLock:
    path: Path
    fd: int | None

    @property
    def held(self) -> bool:
        return self.fd is not None

    def release(self) -> None:
        fd, self.fd = self.fd, None
        if fd is None:
            return
        _unlock(fd)
        with contextlib.suppress(OSError):
            os.close(fd)

    def __enter__(self) -> SubjectLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire_subject_lock(subject_dir: Path, command: str | None = None) -> SubjectLock:
    """Lock ``subject_dir`` for this process, or refuse naming the holder (SubjectBusy)."""
    folder = Path(subject_dir)
    path = lock_path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise InputError(
            f"cannot open the subject lock: {e.strerror or e}", where=str(path)
        ) from None
    if not _try_lock(fd):
        os.close(fd)
        holder = read_holder(path)
        raise SubjectBusy(
            f"sub-{folder.name.removeprefix('sub-')} is in use by {_describe(holder)}: "
            "one writer per subject at a time (a session, a calibration or the mapping "
            "editor); wait for it to end",
            where=str(path),
        )
    info = {
        "pid": os.getpid(),
        "command": command or this_command(),
        "since": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    try:
        os.ftruncate(fd, _INFO_AT)
        os.pwrite(fd, b"\n" + json.dumps(info).encode("utf-8") + b"\n", 0)
    except (OSError, AttributeError):
        pass  # the lock holds without the note (a full disk, or no pwrite on this OS)
    return SubjectLock(path, fd)


@contextlib.contextmanager
def subject_lock(subject_dir: Path, command: str | None = None) -> Iterator[SubjectLock]:
    """``with subject_lock(folder):`` the folder is this process's to write until the block ends."""
    lock = acquire_subject_lock(subject_dir, command)
    try:
        yield lock
    finally:
        lock.release()
