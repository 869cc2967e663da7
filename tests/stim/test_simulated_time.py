"""The driver on simulated time: stepped by the clock, no threads, the same every run."""

from __future__ import annotations

import itertools
import threading

import pytest

from psychotact.errors import InputError
from psychotact.stim.clock import Clock, ScaledClock, VirtualClock
from psychotact.stim.driver import Stimulator, open_stimulator
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import Caps
from psychotact.stim.simlink import SimLink
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.traffic import SENT
from tests.stim.faults import FaultyLink

PROFILE = load_profile("tactility64")


def _run() -> tuple[list, list, float]:
    clock = VirtualClock()
    before = set(threading.enumerate())  # earlier tests' threads are not this driver's
    stim = open_stimulator("sim://?heartbeat_s=0.5", PROFILE, Caps(6.0), clock=clock)
    try:
        names = {t.name for t in set(threading.enumerate()) - before}
        assert "stim-writer" not in names and "stim-reader" not in names
        box = stim.simulator
        assert box is not None
        stim.set_active({1: 1.0, 2: 1.5})
        clock.sleep(0.2)  # the writer runs only while the clock is asked to pass time
        stim.set_active({3: 2.0})
        assert stim.wait_idle(5)
        assert box.stimulating() == {3: 2.0}
        stim.set_active({5: 1.0})  # wanted, never sent: the stop jumps ahead of it
        stim.emergency_stop("test", wait=True)
        assert box.stimulating() == {} and stim.state.stopped
        assert stim.state.seq_acknowledged >= 3
        acked = [
            (e.t, {p: d.amp_ma for p, d in e.pads.items()}, e.seq, e.known)
            for e in stim.acknowledged()
        ]
        timeline = [(e.t, dict(e.pads)) for e in box.timeline]  # the box's own record
        return acked, timeline, clock.now()
    finally:
        stim.close()


def test_a_stepped_driver_does_the_same_every_run_on_simulated_time() -> None:
    busy = threading.Event()

    def spin() -> None:  # load in this process too: it must change nothing
        while not busy.is_set():
            pass

    t = threading.Thread(target=spin, daemon=True)
    t.start()
    try:
        first, second = _run(), _run()
    finally:
        busy.set()
        t.join()
    assert first == second
    acked = first[0]
    assert {3: 2.0} in [pads for _, pads, _, _ in acked]
    assert all(a[0] <= b[0] for a, b in itertools.pairwise(acked))  # time order
    assert acked[-1][1] == {} and acked[-1][3]  # ended off, known


# -- one mechanism, two clocks: simulated time and real time must not disagree ------------
def _wire(clock: Clock) -> tuple[float, float, bytes]:
    """One line over the simulated link: how long it is on the wire, when its reply
    arrives after its last byte, and the reply."""
    box = SimulatedStimulator(PROFILE, Caps(6.0), heartbeat_s=None)
    link = SimLink(box, PROFILE, clock)
    data = b"iam TACTILITY\r\n"
    link.write(data)
    (record,) = link.writes
    assert clock.now() >= record.end - 1e-9  # the write returns once its last byte is out
    arrival = link.next_arrival()
    assert arrival is not None
    clock.advance_to(arrival)  # (either clock: sleeps, or moves, until then)
    assert clock.now() >= arrival - 1e-9
    reply = link.read(0.0)
    link.close()
    return record.end - record.start, arrival - record.end, reply


def test_the_simulated_wire_takes_the_same_time_on_either_clock() -> None:
    simulated, real = _wire(VirtualClock()), _wire(ScaledClock(20))
    on_wire, reply_after, reply = simulated
    assert reply.startswith(b"Re:[] new connection")
    assert on_wire == pytest.approx(PROFILE.link.wire_seconds(len(b"iam TACTILITY\r\n")))
    facts = SimulatedStimulator(PROFILE).facts
    assert reply_after == pytest.approx(facts.processing_s + PROFILE.link.wire_seconds(len(reply)))
    assert real[2] == reply
    assert real[:2] == pytest.approx(simulated[:2], abs=1e-9)


def _script(clock: Clock | None) -> tuple[list[str], list, list]:
    """The same calls on a driver over ``sim://``: what it sent, what the box ran, what
    the driver says the box acknowledged. Never quiet (no tidying on real time's own
    schedule): a state follows a state, then the stop."""
    stim = open_stimulator("sim://?heartbeat_s=off", PROFILE, Caps(6.0), clock=clock)
    try:
        box = stim.simulator
        assert box is not None
        for pads in ({1: 1.0, 2: 1.5}, {3: 2.0}, {1: 1.0, 4: 0.5}):
            stim.set_active(pads)
            assert stim.wait_idle(5)
            assert box.stimulating() == pads
        stim.emergency_stop("test", wait=True)
        assert box.stimulating() == {} and stim.state.stopped
        acked = [
            ({p: d.amp_ma for p, d in e.pads.items()}, e.seq, e.known) for e in stim.acknowledged()
        ]
        ran = [dict(e.pads) for e in box.timeline]
    finally:
        stim.close()
    sent = [line.split(" ", 3)[3] for line in stim.traffic.tail if line.split(" ", 3)[2] == SENT]
    return sent, ran, acked


def test_simulated_and_real_time_send_the_same_lines_and_acknowledge_the_same_states() -> None:
    """The pace is chosen once (stim/writer.py: pace_for): a writer thread and a reader
    thread on real time, the clock pumping the writer and whoever waits reading on
    simulated time. The same calls must send the same lines in the same order, run the
    same states on the box and leave the same acknowledgement record. One difference is
    real time's own: a stop's ``stim off`` goes out once or twice (the caller's, and the
    writer's own when its thread takes the stop before the caller's is handed over);
    simulated time has no thread to race, so once."""
    simulated, real = _script(VirtualClock()), _script(None)
    sent, ran, acked = simulated
    assert any("stim off" in line for line in sent) and len(sent) > 5
    assert {3: 2.0} in ran and ran[-1] == {}
    assert acked[-1] == ({}, acked[-1][1], True)
    assert real[1:] == simulated[1:]

    def others(lines: list[str]) -> list[str]:
        return [line for line in lines if line != "stim off"]

    offs, real_offs = sent.count("stim off"), real[0].count("stim off")
    assert others(real[0]) == others(sent)
    assert offs <= real_offs <= 2 * offs, (offs, real_offs)


def test_simulated_time_runs_only_the_in_process_box() -> None:
    box = SimulatedStimulator(PROFILE)
    clock = VirtualClock()
    stim = Stimulator(
        lambda: FaultyLink(SimLink(box, PROFILE, clock)), PROFILE, Caps(6.0), clock=clock
    )
    with pytest.raises(InputError, match="simulated time runs only"):
        stim.connect()
    assert box.lines_received == 0
    stim.close()
