"""Item 13: headless calibrate and session show progress between their summaries."""

from __future__ import annotations

import io

from psychotact.liveline import LiveLine


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_into_a_file_a_line_every_few_seconds() -> None:
    out, clock = io.StringIO(), _Clock()
    said: list[str] = []
    line = LiveLine(out, clock=clock, say=said.append)
    for k in range(25):  # 25 updates over 12 s
        clock.t = k * 0.5
        line.update(f"trial {k}")
    assert out.getvalue().splitlines() == ["trial 10", "trial 20"]  # at 5 s and 10 s
    line.say("validation: done")
    assert said == ["validation: done"]


def test_on_a_terminal_the_line_is_rewritten_in_place_and_cleared() -> None:
    out, clock = _Tty(), _Clock()
    said: list[str] = []
    line = LiveLine(out, clock=clock, say=said.append)
    clock.t = 1.0
    line.update("trial 1")
    clock.t = 1.05
    line.update("trial 2")  # too soon: not drawn
    clock.t = 1.2
    line.update("trial 3")
    assert out.getvalue() == "\r\x1b[Ktrial 1\r\x1b[Ktrial 3"
    line.say("supervised: 6 presentations")
    assert out.getvalue().endswith("\r\x1b[K") and said == ["supervised: 6 presentations"]
