"""One fault, anywhere in a headless session: the box ends off, every acknowledged stimulus is a row.

Each example runs a short headless session against the in-process simulated box and
injects one fault at the library boundary, at a drawn point: a failing write (fsync) of
the trial log, journal or sidecar, a failing write of the traffic log, the link lost, the
box's replies late (1.5 s) or garbled from some command on, or a KeyboardInterrupt (what
a signal handler raises) at some call in the session's own thread. Whatever the outcome
(exit code), two things must hold:

- the box was not stimulating when the host let go of it (closed the link);
- every presentation during which the box acknowledged pads has its row in the TSV
  (unless the fault is the TSV itself failing, from that trial on).
"""

from __future__ import annotations

import errno
import os
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psychotact.cli import main
from psychotact.session import recorder as recorder_mod
from psychotact.session.log import read_rows
from psychotact.session.runner import Deliver, SessionRunner
from psychotact.session.stimulus import Deliverer
from psychotact.stim import traffic as traffic_mod
from psychotact.stim.driver import Stimulator
from psychotact.stim.simlink import SimLink
from psychotact.stim.simulator import SimulatedStimulator

SPEED = 20
KINDS = {  # fault -> how many points to draw from (about the number of such events)
    "tsv": 12,
    "journal": 45,
    "sidecar": 4,
    "traffic": 150,
    "link_loss": 90,
    "late": 90,
    "garbled": 90,
    "interrupt": 110,
}


@dataclass
class Record:
    at_close: list[tuple[dict[int, float], bool]] = field(default_factory=list)
    deliveries: list[tuple[str, int, float, Deliverer]] = field(default_factory=list)
    fired_at_delivery: int | None = None  # deliveries begun when the fault fired
    main_thread: Any = None

    def fire(self) -> None:
        if self.fired_at_delivery is None:
            self.fired_at_delivery = len(self.deliveries)


def _watch(mp: pytest.MonkeyPatch, rec: Record) -> None:
    disconnect, drop = SimulatedStimulator.disconnect, SimLink.drop

    def watched_disconnect(self: SimulatedStimulator, now: float) -> None:
        rec.at_close.append((dict(self.stimulating()), getattr(self, "_dropped", False)))
        disconnect(self, now)

    def watched_drop(self: SimLink, why: str = "simulated link drop") -> None:
        self.device._dropped = True  # type: ignore[attr-defined]  # the drop itself stops it
        drop(self, why)

    mp.setattr(SimulatedStimulator, "disconnect", watched_disconnect)
    mp.setattr(SimLink, "drop", watched_drop)

    runner_deliver, deliverer_deliver = SessionRunner.deliver, Deliverer.deliver
    pending: dict[str, tuple[str, int]] = {}

    def deliver(self: SessionRunner) -> list:
        effects = runner_deliver(self)
        for e in effects:
            if isinstance(e, Deliver):
                pending["next"] = (e.phase.value, e.trial)
        return effects

    def played(self: Deliverer, *args: Any, **kw: Any) -> Any:
        phase, trial = pending.pop("next", ("?", 0))
        rec.deliveries.append((phase, trial, self.driver.clock.now(), self))
        return deliverer_deliver(self, *args, **kw)

    mp.setattr(SessionRunner, "deliver", deliver)
    mp.setattr(Deliverer, "deliver", played)


def _inject(mp: pytest.MonkeyPatch, rec: Record, kind: str, at: int) -> None:
    count = {"n": 0}

    def due() -> bool:
        count["n"] += 1
        return count["n"] == at

    if kind in ("tsv", "journal", "sidecar"):
        suffix = {"tsv": "_beh.tsv", "journal": "_journal.jsonl", "sidecar": "_beh.json"}[kind]
        fsync = os.fsync

        def failing_fsync(fd: int) -> None:
            if suffix in os.readlink(f"/proc/self/fd/{fd}") and due():
                rec.fire()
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
                    rec.fire()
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
                rec.fire()
                state["on"] = True
                if kind == "link_loss":
                    self.drop("injected link loss")
            write(self, data)

        def faulty_send_back(self: SimLink, line: str, ready: float) -> None:
            if state["on"] and kind == "late":
                ready += 1.5 * SPEED  # 1.5 s of real time on the session clock
            if state["on"] and kind == "garbled":
                line = "".join(chr(ord(c) + 1) if c.isalpha() else c for c in line)
            send_back(self, line, ready)

        mp.setattr(SimLink, "write", faulty_write)
        mp.setattr(SimLink, "_send_back", faulty_send_back)
    elif kind == "interrupt":
        set_active, apply = Stimulator.set_active, recorder_mod.SessionRecorder.apply

        def interrupt_here() -> None:
            if threading.current_thread() is rec.main_thread and due():
                rec.fire()
                raise KeyboardInterrupt

        def interrupted_set_active(self: Stimulator, *args: Any, **kw: Any) -> int:
            seq = set_active(self, *args, **kw)
            interrupt_here()  # with the new state on its way to the box
            return seq

        def interrupted_apply(self: Any, effects: Any) -> None:
            interrupt_here()
            apply(self, effects)

        mp.setattr(Stimulator, "set_active", interrupted_set_active)
        mp.setattr(recorder_mod.SessionRecorder, "apply", interrupted_apply)


def _acknowledged(deliverer: Deliverer, start: float, end: float | None) -> frozenset[int]:
    entries = deliverer.driver.acknowledged(start)  # type: ignore[attr-defined]
    pads: set[int] = set()
    for e in entries:
        if e.t >= start and (end is None or e.t < end):
            pads |= set(e.pads)
    return frozenset(pads)


@settings(
    max_examples=14,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(kind=st.sampled_from(sorted(KINDS)), point=st.floats(0.0, 1.0), seed=st.integers(0, 3))
def test_one_fault_anywhere_ends_off_and_loses_no_acknowledged_stimulus(
    kind: str, point: float, seed: int
) -> None:
    at = 1 + int(point * (KINDS[kind] - 1))
    with tempfile.TemporaryDirectory() as tmp, pytest.MonkeyPatch.context() as mp:
        mp.setenv("PSYCHOTACT_DATA_DIR", str(Path(tmp) / "data"))
        mp.setenv("PSYCHOTACT_CONFIG", str(Path(tmp) / "settings.toml"))
        assert main(["subject", "new", "P1"]) == 0
        rec = Record(main_thread=threading.current_thread())
        _watch(mp, rec)
        _inject(mp, rec, kind, at)
        args = ["session", "--subject", "P1", "--task", "FD", "--observer", f"sim:{seed}"]
        args += ["--amplitude", "2", "--source", "pads", "--phases", "fam,sup"]
        args += ["--repetitions", "1", "--speed", str(SPEED), "--seed", str(seed)]
        try:
            code = main(args)  # any exception but these two is a traceback: a failure
        except KeyboardInterrupt:  # pragma: no cover - main turns it into 130
            code = 130
        assert code in (0, 1, 3, 130), (kind, at, code)
        # 1. the host let go of the box only once it was off (a dropped link stops it itself)
        assert rec.at_close or not rec.deliveries, "the link was never closed"
        for pads, dropped in rec.at_close:
            assert dropped or not pads, (kind, at, code, rec.at_close)
        # 2. every presentation the box acknowledged pads of has its row
        tsvs = list((Path(tmp) / "data" / "sub-P1").glob("ses-*/beh/*_beh.tsv"))
        rows = read_rows(tsvs[0])[0] if tsvs else []
        logged = {(r.phase.value, r.trial) for r in rows}
        for k, (phase, trial, start, deliverer) in enumerate(rec.deliveries):
            end = rec.deliveries[k + 1][2] if k + 1 < len(rec.deliveries) else None
            if (
                kind == "tsv"
                and rec.fired_at_delivery is not None
                and k >= rec.fired_at_delivery - 1
            ):
                continue  # the trial log itself cannot be written from here on
            if _acknowledged(deliverer, start, end):
                assert (phase, trial) in logged, (kind, at, code, phase, trial, sorted(logged))
