"""The traffic log: every command and reply, timestamped, for auditing against the real box.

One line per event: ``<UTC ISO time> <seconds on the driver clock> <dir> <text>`` with
dir ``>`` host to device, ``<`` device to host, ``!`` a driver event (stop, error,
link state). A recent tail stays in memory for the UI.

Files are written on a thread of their own, never on the caller's: a full disk, a
file-size limit or a hung network drive can neither delay nor prevent a command to the
box (the emergency stop above all). :meth:`TrafficLog.record` never raises. A file
whose write fails is closed and given up: :attr:`TrafficLog.error` says why, and
:attr:`TrafficLog.on_error` is called once for it (on the log's thread), so the
driver can stop stimulation; the tail in memory goes on.
"""

from __future__ import annotations

import contextlib
import threading
from collections import deque
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

from psychotact.errors import InputError

SENT, RECEIVED, EVENT = ">", "<", "!"
FLUSH_WAIT_S = 5.0  # real seconds close/untee wait for the file thread before giving up

Opener = Callable[[Path], TextIO]


def open_append(path: Path) -> TextIO:
    return path.open("a", encoding="utf-8", newline="\n")


def _why(e: BaseException) -> str:
    return (e.strerror if isinstance(e, OSError) and e.strerror else str(e)) or type(e).__name__


class TrafficLog:
    def __init__(
        self, path: Path | None = None, *, keep: int = 500, opener: Opener | None = None
    ) -> None:
        self.path = Path(path) if path else None
        self.tail: deque[str] = deque(maxlen=keep)
        self.error: str | None = None  # the first file failure, if any
        self.on_error: Callable[[str], None] | None = None
        self._opener = opener or open_append
        self._cond = threading.Condition()
        self._ops: deque[tuple] = deque()
        self._queued = 0  # ops handed to the file thread ...
        self._done = 0  # ... and how many it has finished
        self._files: dict[Path, TextIO] = {}
        self._thread: threading.Thread | None = None
        self._closed = False
        if self.path:
            self._files[self.path] = self._open(self.path)
            self._start()

    def _open(self, path: Path) -> TextIO:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            return self._opener(path)
        except OSError as e:
            raise InputError(f"cannot write the traffic log: {_why(e)}", where=str(path)) from None

    def _start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="stim-traffic", daemon=True)
            self._thread.start()

    # -- the caller's side: never blocks on a file, never raises ----------------------
    def record(self, direction: str, text: str, t: float) -> None:
        stamp = datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")
        line = f"{stamp} {t:.6f} {direction} {text.rstrip()}"
        with self._cond:
            self.tail.append(line)
            if not self._closed and (self._files or self._ops):
                self._push(("line", line))

    def _push(self, op: tuple) -> int:
        """Queue one op for the file thread (condition held); its number."""
        if self._thread is None and op[0] != "tee":  # no file was ever opened: nothing to do
            return self._queued
        self._ops.append(op)
        self._queued += 1
        self._cond.notify_all()
        return self._queued

    def flush(self, timeout_s: float = FLUSH_WAIT_S) -> bool:
        """Wait (real seconds) until everything recorded so far is written or given up."""
        with self._cond:
            target = self._queued
            return self._cond.wait_for(lambda: self._done >= target, timeout_s)

    @property
    def broken(self) -> bool:
        return self.error is not None

    def tee(self, path: Path) -> None:
        """Also append to ``path`` (e.g. a session's own log) until :meth:`untee`."""
        path = Path(path)
        f = self._open(path)
        with self._cond:
            if self._closed:
                f.close()
                return
            self._start()
            self._push(("tee", path, f))

    def untee(self, path: Path) -> None:
        with self._cond:
            if self._closed or Path(path) == self.path:
                return
            self._push(("untee", Path(path)))
        self.flush()

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._push(("close",))
        self.flush()

    # -- the file thread ---------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: bool(self._ops))
                ops = list(self._ops)
                self._ops.clear()
            failures: list[str] = []
            lines: list[str] = []
            stop = False
            for op in ops:
                if op[0] == "line":
                    lines.append(op[1])
                    continue
                self._write(lines, failures)
                lines = []
                if op[0] == "tee":
                    if op[1] in self._files:
                        with contextlib.suppress(Exception):
                            op[2].close()
                    else:
                        self._files[op[1]] = op[2]
                elif op[0] == "untee":
                    f = self._files.pop(op[1], None)
                    if f is not None:
                        with contextlib.suppress(Exception):
                            f.close()
                else:  # close
                    for f in self._files.values():
                        with contextlib.suppress(Exception):
                            f.close()
                    self._files.clear()
                    stop = True
            self._write(lines, failures)
            with self._cond:
                self._done += len(ops)
                self._cond.notify_all()
            for message in failures:
                self._report(message)
            if stop:
                return

    def _write(self, lines: list[str], failures: list[str]) -> None:
        if not lines:
            return
        text = "\n".join(lines) + "\n"
        for path, f in list(self._files.items()):
            try:
                f.write(text)
                f.flush()
            except Exception as e:  # a full disk, a size limit, a vanished drive
                self._files.pop(path, None)
                with contextlib.suppress(Exception):
                    f.close()
                failures.append(f"cannot write the traffic log {path}: {_why(e)}")

    def _report(self, message: str) -> None:
        with self._cond:
            first = self.error is None
            if first:
                self.error = message
            stamp = datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")
            self.tail.append(f"{stamp} - {EVENT} {message}")
        callback = self.on_error
        if callback is not None:
            with contextlib.suppress(Exception):
                callback(message)
