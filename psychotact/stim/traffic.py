"""The traffic log: every command and reply, timestamped, for auditing against the real box.

One line per event: ``<UTC ISO time> <seconds on the driver clock> <dir> <text>`` with
dir ``>`` host to device, ``<`` device to host, ``!`` a driver event (stop, error,
link state). Appended and flushed per line; a recent tail stays in memory for the UI.
"""

from __future__ import annotations

import threading
from collections import deque
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

SENT, RECEIVED, EVENT = ">", "<", "!"


class TrafficLog:
    def __init__(self, path: Path | None = None, *, keep: int = 500) -> None:
        self.path = Path(path) if path else None
        self.tail: deque[str] = deque(maxlen=keep)
        self._lock = threading.Lock()
        self._file: TextIO | None = None
        self._tees: dict[Path, TextIO] = {}
        if self.path:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("a", encoding="utf-8", newline="\n")

    def record(self, direction: str, text: str, t: float) -> None:
        stamp = datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")
        line = f"{stamp} {t:.6f} {direction} {text.rstrip()}"
        with self._lock:
            self.tail.append(line)
            for f in (self._file, *self._tees.values()):
                if f:
                    f.write(line + "\n")
                    f.flush()

    def tee(self, path: Path) -> None:
        """Also append to ``path`` (e.g. a session's own log) until :meth:`untee`."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with self._lock:
            if path not in self._tees:
                self._tees[path] = path.open("a", encoding="utf-8", newline="\n")

    def untee(self, path: Path) -> None:
        with self._lock:
            f = self._tees.pop(Path(path), None)
        if f:
            f.close()

    def close(self) -> None:
        with self._lock:
            for f in (self._file, *self._tees.values()):
                if f:
                    f.close()
            self._file = None
            self._tees.clear()
