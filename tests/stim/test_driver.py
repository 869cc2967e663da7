"""The driver over the in-process simulated link: handshake, state, stops, failures."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest

from psychotact.errors import DeviceError, InputError
from psychotact.stim.clock import ScaledClock, VirtualClock
from psychotact.stim.commands import PadDrive
from psychotact.stim.driver import NotConnected, StimulationStopped, Stimulator
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.safety import CapExceeded, Caps
from psychotact.stim.simlink import SimLink
from psychotact.stim.simulator import SimulatedStimulator
from tests.waiting import wait_for

from .conftest import SPEED, tweak

Open = Callable[..., Stimulator]


def sent_lines(stim: Stimulator) -> list[str]:
    return [line.split(" > ", 1)[1] for line in stim.traffic.tail if " > " in line]


def test_handshake_identifies_and_leaves_the_device_silent(open_sim: Open) -> None:
    stim = open_sim()
    ident = stim.state.identity
    assert ident.connection == "new connection"
    assert ident.hardware == "TACTILITY-64 (simulated)" and ident.firmware == "psychotact-sim 1.0"
    assert ident.battery_pct == 87
    lines = sent_lines(stim)
    assert lines[:7] == [
        "iam TACTILITY",
        "stim off",
        "elec 1 *pads_qty 64",
        "battery ?",
        "hardware ?",
        "firmware ?",
        "freq 30",
    ]
    assert lines[7:23] == [f"velec {i} *selected 0" for i in range(1, 17)]
    assert len(lines) == 23  # a brand-new simulated box holds no definitions to clear
    assert stim.simulator.stimulating() == {} and stim.state.link == "connected"
    # Reconnecting to a box that has been used: our slots are overwritten at 0 mA.
    assert stim.reconnect().connection == "re-connection"
    lines = sent_lines(stim)
    clears = [line for line in lines[23:] if "*amp" in line]
    assert [int(line.split()[1]) for line in clears] == list(range(10, 17))
    assert all("*selected 0" in line and "64=0.0" in line for line in clears)


class _Impostor:
    """A link to something that answers, but not like a Tactility."""

    description = "impostor"
    device = None
    fresh = False

    def __init__(self, answer: bytes) -> None:
        self.answer, self.out = answer, b""

    def write(self, data: bytes) -> None:
        self.out += self.answer

    def read(self, timeout_s: float) -> bytes:
        out, self.out = self.out, b""
        if not out:
            time.sleep(min(timeout_s, 0.01))
        return out

    def close(self) -> None:
        pass


@pytest.mark.parametrize("answer", [b"Re:[] ok\r\n", b"OK\r\n", b""])
def test_refuses_a_device_that_is_not_a_tactility(profile: DeviceProfile, answer: bytes) -> None:
    prof = tweak(profile, "link", reply_timeout_ms=200)
    stim = Stimulator(lambda: _Impostor(answer), prof, Caps(6.0))
    with pytest.raises(DeviceError, match=r"not a Tactility|no reply"):
        stim.connect()
    assert stim.state.link == "disconnected"
    with pytest.raises(NotConnected):
        stim.set_active({1: 1.0})


def test_set_active_turns_exactly_those_pads_on(open_sim: Open) -> None:
    stim = open_sim()
    stim.set_active({17: 2.5, 18: 2.54, 19: 0.0}, width_us=200)
    assert stim.wait_idle(10)
    assert stim.simulator.stimulating() == {17: 2.5, 18: 2.5}
    assert {p: (d.amp_ma, d.width_us) for p, d in stim.state.active.items()} == {
        17: (2.5, 200),
        18: (2.5, 200),
    }
    stim.all_off()
    assert stim.wait_idle(10) and stim.simulator.stimulating() == {}


def test_values_are_refused_in_the_callers_thread(open_sim: Open) -> None:
    stim = open_sim(caps=Caps(6.0, {5: 2.0}), anodes=(33,))
    assert stim.wait_idle(10)
    before = stim.state.commands_sent
    for bad, err in [
        ({5: 2.1}, CapExceeded),
        ({1: 6.1}, CapExceeded),
        ({1: -1}, CapExceeded),
        ({65: 1.0}, InputError),
        ({33: 1.0}, InputError),
    ]:
        with pytest.raises(err):
            stim.set_active(bad)
    with pytest.raises(InputError):
        stim.set_active({1: 1.0}, width_us=20)
    with pytest.raises(InputError):
        stim.set_frequency(500)
    assert stim.wait_idle(10)  # what a refused call had queued would be sent by now
    assert stim.state.commands_sent == before


def test_coalescing_sends_the_newest_state_not_a_backlog(open_sim: Open, fast_profile) -> None:
    slow = tweak(fast_profile, "link", baud=9600)
    stim = open_sim(profile=slow)
    states = [{p: 1.0 + (i % 5) / 10} for i, p in enumerate(range(1, 33))]
    for s in states:
        stim.set_active(s)
    assert stim.wait_idle(60)
    assert stim.simulator.stimulating() == {32: 1.0 + (31 % 5) / 10}
    definitions = [line for line in sent_lines(stim) if "*pads" in line and "*selected 1" in line]
    assert len(definitions) < len(states) / 2


def test_emergency_stop_jumps_the_queue(open_sim: Open, fast_profile) -> None:
    slow = tweak(fast_profile, "link", baud=2400)  # a 20-pad definition takes ~1.4 s of clock
    slow = tweak(slow, "handshake", clear_definitions=False)
    stim = open_sim(profile=slow)
    stim.set_active({p: 1.0 for p in range(1, 21)})
    link = stim._channel.link
    # The definition's bytes are on the wire (a line is logged once it is fully written).
    assert wait_for(lambda: link._tx_free_at > stim.clock.now())
    stim.set_active({p: 2.0 for p in range(21, 31)})  # queued behind the definition in flight
    stim.emergency_stop("test")
    assert wait_for(lambda: not stim.state.stop_pending, 20)
    lines = sent_lines(stim)
    first = next(i for i, line in enumerate(lines) if "1=1.0" in line)
    assert lines[first + 1] == "stim off"
    assert not any("21=2.0" in line for line in lines)
    assert stim.simulator.stimulating() == {}
    assert stim.state.stopped and stim.state.stop_reason == "test"
    with pytest.raises(StimulationStopped):
        stim.set_active({1: 1.0})
    stim.rearm()
    stim.set_active({2: 1.0})
    assert stim.wait_idle(20) and stim.simulator.stimulating() == {2: 1.0}


@pytest.mark.parametrize("second", ["watchdog: no UI heartbeat", "link lost"])
def test_a_stop_that_latches_while_the_rearm_waits_stands(open_sim: Open, second: str) -> None:
    stim = open_sim()
    stim.set_active({3: 1.0})
    assert stim.wait_idle(20)
    stim.emergency_stop("F12")
    waited = stim._wait_stop_done

    def another_stop_meanwhile() -> None:  # the rearm's wait, and a stop during it
        waited()
        if second == "link lost":
            stim._channel.link.drop()
            assert wait_for(lambda: stim.state.link == "disconnected", 20)
            stim.reconnect()
        else:
            stim.emergency_stop(second)
        waited()

    stim._wait_stop_done = another_stop_meanwhile  # type: ignore[method-assign]
    with pytest.raises(StimulationStopped, match="stopped again while the rearm waited"):
        stim.rearm()
    assert stim.state.stopped
    with pytest.raises(StimulationStopped):
        stim.set_active({3: 1.0})
    stim._wait_stop_done = waited  # type: ignore[method-assign]
    stim.rearm()  # asked for again, after the second stop: allowed
    stim.set_active({4: 1.0})
    assert stim.wait_idle(20) and stim.simulator.stimulating() == {4: 1.0}


def test_error_reply_stops_and_is_surfaced(fast_profile: DeviceProfile) -> None:
    narrow = fast_profile.model_copy(
        update={"limits": fast_profile.limits.model_copy(update={"width_max_us": 500})}
    )
    clock = ScaledClock(SPEED)
    box = SimulatedStimulator(narrow, heartbeat_s=None)  # the box is stricter than our profile
    with Stimulator(
        lambda: SimLink(box, fast_profile, clock), fast_profile, Caps(6.0), clock=clock
    ) as stim:
        stim.connect()
        stim.set_active({1: 1.0}, width_us=100)
        assert stim.wait_idle(10)
        stim.set_active({1: 1.0, 2: 1.0}, width_us=1000)
        assert wait_for(lambda: stim.state.stopped)
        assert "error width 1000" in stim.state.last_error
        assert wait_for(lambda: box.stimulating() == {})


def test_reply_timeouts_stop_then_count_as_a_lost_link(fast_profile: DeviceProfile) -> None:
    prof = tweak(fast_profile, "link", reply_timeout_ms=300)
    clock = ScaledClock(SPEED)
    box = SimulatedStimulator(prof, heartbeat_s=None)
    link = SimLink(box, prof, clock)
    stim = Stimulator(lambda: link, prof, Caps(6.0), clock=clock)
    stim.connect()
    stim.set_active({1: 1.0})
    assert stim.wait_idle(10)
    link.mute()
    stim.set_active({2: 1.0})
    assert wait_for(lambda: stim.state.link == "disconnected", 10)
    assert "no reply" in (stim.state.last_error or "")
    with pytest.raises(NotConnected):
        stim.set_active({1: 1.0})
    stim.close()


def test_lost_link_stops_and_needs_reconnect_and_rearm(open_sim: Open) -> None:
    stim = open_sim()
    stim.set_active({3: 2.0})
    assert stim.wait_idle(10)
    box = stim.simulator
    stim._channel.link.drop()
    assert wait_for(lambda: stim.state.link == "disconnected")
    assert box.stimulating() == {}
    with pytest.raises(NotConnected):
        stim.set_active({3: 2.0})
    assert stim.reconnect().connection == "re-connection"
    assert box.stimulating() == {}
    with pytest.raises(StimulationStopped, match="link lost"):
        stim.set_active({3: 2.0})
    stim.rearm()
    stim.set_active({3: 2.0})
    assert stim.wait_idle(10) and box.stimulating() == {3: 2.0}


def test_watchdog_stops_when_heartbeats_stop(open_sim: Open) -> None:
    # simulated time: a loaded machine's stall between two heartbeats (0.2 s of real time
    # was 2 s of a 10x clock) cannot trip the watchdog before the heartbeats stop
    clock = VirtualClock()
    stim = open_sim(watchdog_s=2.0, clock=clock)
    stim.set_active({4: 1.0})
    assert stim.wait_idle(10) and stim.simulator.stimulating() == {4: 1.0}
    for _ in range(30):  # 3 s of clock, fed every 0.1 s
        stim.heartbeat()
        clock.sleep(0.1)
    assert not stim.state.stopped and stim.simulator.stimulating() == {4: 1.0}
    clock.sleep(2.5)  # no heartbeat for longer than the watchdog
    assert stim.state.stopped
    assert stim.state.stop_reason.startswith("watchdog")
    assert stim.wait_idle(10) and stim.simulator.stimulating() == {}


def test_pulse_lasts_at_least_its_length_then_stops(open_sim: Open) -> None:
    stim = open_sim()
    stim.pulse(9, 3.0, 100, ms=300)
    assert stim.wait_idle(20)
    on = [e for e in stim.simulator.timeline if e.pads]
    assert [e.pads for e in on] == [{9: 3.0}]
    t_on = on[0].t
    t_off = next(e.t for e in stim.simulator.timeline if e.t > t_on and not e.pads)
    assert t_off - t_on >= 0.3


def test_lower_caps_turn_pads_off(open_sim: Open) -> None:
    stim = open_sim()
    stim.set_active({1: 3.0, 2: 1.0})
    assert stim.wait_idle(10)
    stim.set_caps(Caps(6.0, {1: 2.0}))
    assert stim.wait_idle(10)
    assert stim.simulator.stimulating() == {2: 1.0}
    assert "turned off" in stim.state.last_error


def test_close_stops_and_refuses(open_sim: Open) -> None:
    stim = open_sim()
    stim.set_active({1: 1.0})
    assert stim.wait_idle(10)
    stim.close()
    assert stim.simulator.stimulating() == {} and stim.state.link == "closed"
    with pytest.raises(NotConnected):
        stim.set_active({1: 1.0})


def test_unsolicited_lines_are_surfaced_and_replies_stay_in_step(open_sim: Open) -> None:
    stim = open_sim("sim://?heartbeat_s=0.05")
    got: list[str] = []
    stim.on_message = got.append
    for i in range(10):
        stim.set_active({1 + i: 1.0})
        assert stim.wait_idle(10)
    assert "heartbeat" in stim.state.messages and "heartbeat" in got
    assert stim.state.last_error is None and not stim.state.stopped


def test_message_ids_and_full_syntax(open_sim: Open, fast_profile: DeviceProfile) -> None:
    prof = tweak(fast_profile, "encoding", message_ids=True, pad_syntax="full")
    stim = open_sim(profile=prof)
    stim.set_active({7: 1.5})
    assert stim.wait_idle(20) and stim.simulator.stimulating() == {7: 1.5}
    assert all(line.startswith("[") for line in sent_lines(stim))


def test_traffic_log_file(open_sim: Open, tmp_path: Path) -> None:
    path = tmp_path / "logs" / "traffic.log"
    stim = open_sim(traffic_log=path)
    stim.set_active({1: 1.0})
    assert stim.wait_idle(10)
    stim.close()
    text = path.read_text()
    assert " > iam TACTILITY" in text and " < Re:[] new connection" in text
    assert " ! STOP: closing" in text
    first = text.splitlines()[0].split()
    assert first[0].endswith("Z") and float(first[1]) >= 0


def test_a_bare_hardware_line_is_a_message_unless_hardware_was_asked(open_sim: Open) -> None:
    stim = open_sim()
    stim._channel._on_line("hardware fault on channel 3")  # unsolicited, no Re: prefix
    assert stim.state.messages[-1] == "hardware fault on channel 3"
    stim.set_active({1: 1.0})
    assert stim.wait_idle(10) and not stim.state.stopped and stim.state.last_error is None


def test_a_state_the_encoder_refuses_stops_instead_of_killing_the_writer(open_sim: Open) -> None:
    stim = open_sim()
    with stim._lock as now:  # as if a cap had changed under a wanted state
        stim.core.want({1: PadDrive(9.0, 100)}, now)
    assert wait_for(lambda: stim.state.stopped)
    assert "refused to encode" in stim.state.stop_reason
    assert stim.simulator.stimulating() == {} and stim.simulator.violations == []
    stim.rearm()
    stim.set_active({2: 1.0})
    assert stim.wait_idle(10) and stim.simulator.stimulating() == {2: 1.0}
