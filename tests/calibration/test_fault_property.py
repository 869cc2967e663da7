"""One fault, anywhere in a headless calibration: the box is off when the host lets go of it.

The calibration's record is its journal (answered presentations), so the session's second
property (every acknowledged stimulus is a row) has no counterpart here beyond "nothing
answered is lost": every answer journaled before the fault is still in the journal.
"""

from __future__ import annotations

import errno
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psychotact.calibration import journal as journal_mod
from psychotact.cli import main
from psychotact.stim import traffic as traffic_mod
from psychotact.stim.driver import Stimulator
from psychotact.stim.simlink import SimLink
from psychotact.stim.simulator import SimulatedStimulator
from tests.calibration.small_subject import make_subject

KINDS = {  # fault -> how many points to draw from
    "journal": 60,
    "calibration_file": 2,
    "traffic": 400,
    "link_loss": 300,
    "late": 300,
    "garbled": 300,
    "interrupt": 60,
}


def _inject(mp: pytest.MonkeyPatch, kind: str, at: int, main_thread: Any) -> None:
    count = {"n": 0}

    def due() -> bool:
        count["n"] += 1
        return count["n"] == at

    if kind in ("journal", "calibration_file"):
        match = "in-progress.jsonl" if kind == "journal" else ".calibration."
        fsync = os.fsync

        def failing_fsync(fd: int) -> None:
            if match in os.readlink(f"/proc/self/fd/{fd}") and due():
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            fsync(fd)

        mp.setattr(os, "fsync", failing_fsync)
    elif kind == "traffic":
        opener = traffic_mod.open_append

        class Failing:
            def __init__(self, f: Any) -> None:
                self.f = f

            def write(self, text: str) -> int:
                if due():
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                return self.f.write(text)

            def __getattr__(self, name: str) -> Any:
                return getattr(self.f, name)

        mp.setattr(traffic_mod, "open_append", lambda path: Failing(opener(path)))
    elif kind in ("link_loss", "late", "garbled"):
        write, send_back = SimLink.write, SimLink._send_back
        state = {"on": False}

        def faulty_write(self: SimLink, data: bytes) -> None:
            if due():
                state["on"] = True
                if kind == "link_loss":
                    self.drop("injected link loss")
            write(self, data)

        def faulty_send_back(self: SimLink, line: str, ready: float) -> None:
            if state["on"] and kind == "late":
                ready += 1.5  # real time: the calibration runs on the real clock
            if state["on"] and kind == "garbled":
                line = "".join(chr(ord(c) + 1) if c.isalpha() else c for c in line)
            send_back(self, line, ready)

        mp.setattr(SimLink, "write", faulty_write)
        mp.setattr(SimLink, "_send_back", faulty_send_back)
    else:
        pulse, append = Stimulator.pulse, journal_mod.Journal.append

        def interrupted_pulse(self: Stimulator, *args: Any, **kw: Any) -> int:
            seq = pulse(self, *args, **kw)
            if threading.current_thread() is main_thread and due():
                raise KeyboardInterrupt  # with the pulse on its way to the box
            return seq

        def interrupted_append(self: Any, entry: Any) -> None:
            if threading.current_thread() is main_thread and due():
                raise KeyboardInterrupt
            append(self, entry)

        mp.setattr(Stimulator, "pulse", interrupted_pulse)
        mp.setattr(journal_mod.Journal, "append", interrupted_append)


@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(kind=st.sampled_from(sorted(KINDS)), point=st.floats(0.0, 1.0), seed=st.integers(0, 3))
def test_one_fault_anywhere_in_a_calibration_ends_off(kind: str, point: float, seed: int) -> None:
    at = 1 + int(point * (KINDS[kind] - 1))
    with tempfile.TemporaryDirectory() as tmp, pytest.MonkeyPatch.context() as mp:
        data = Path(tmp) / "data"
        mp.setenv("PSYCHOTACT_DATA_DIR", str(data))
        mp.setenv("PSYCHOTACT_CONFIG", str(Path(tmp) / "settings.toml"))
        make_subject(data)
        at_close: list[tuple[dict[int, float], bool]] = []
        disconnect, drop = SimulatedStimulator.disconnect, SimLink.drop

        def watched_disconnect(self: SimulatedStimulator, now: float) -> None:
            at_close.append((dict(self.stimulating()), getattr(self, "_dropped", False)))
            disconnect(self, now)

        def watched_drop(self: SimLink, why: str = "drop") -> None:
            self.device._dropped = True  # type: ignore[attr-defined]
            drop(self, why)

        mp.setattr(SimulatedStimulator, "disconnect", watched_disconnect)
        mp.setattr(SimLink, "drop", watched_drop)
        _inject(mp, kind, at, threading.current_thread())
        args = ["calibrate", "--subject", "t1", "--observer", f"sim:{seed}", "--preset", "fast"]
        args += ["--stimulus-ms", "20", "--traffic-log", str(Path(tmp) / "traffic.log")]
        try:
            code = main(args)  # anything but a clean exit code is a traceback: a failure
        except KeyboardInterrupt:  # pragma: no cover - the command turns it into 130
            code = 130
        assert code in (0, 1, 3, 130), (kind, at, code)
        for pads, dropped in at_close:
            assert dropped or not pads, (kind, at, code, at_close)
