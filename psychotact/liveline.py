"""One line of progress for the headless commands.

On a terminal the line is rewritten in place (at most ten times a second);
into a file or a pipe a line is printed every few seconds, so a log shows the
run moving without drowning. Permanent lines go through :meth:`LiveLine.say`,
which clears the live line first.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

TTY_EVERY_S = 0.1
LOG_EVERY_S = 5.0


class LiveLine:
    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        every_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        say: Callable[[str], None] = print,
    ) -> None:
        self.stream = stream or sys.stdout
        try:
            self.tty = self.stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.every_s = (
            every_s if every_s is not None else (TTY_EVERY_S if self.tty else LOG_EVERY_S)
        )
        self._clock = clock
        self._say = say
        self._last = clock()  # the first line comes after a first interval, not at once
        self._shown = False

    def update(self, text: str) -> None:
        now = self._clock()
        if now - self._last < self.every_s:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r\x1b[K" + text)
            self.stream.flush()
            self._shown = True
        else:
            print(text, file=self.stream, flush=True)

    def clear(self) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._shown = False

    def say(self, text: str) -> None:
        """A line that stays: the live line goes first."""
        self.clear()
        self._say(text)
