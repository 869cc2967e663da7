"""The driver core as a state machine, with no link, no thread and no wait: the test is
its writer and its box. Inputs are the callers' requests, the clock's time and the box's
acknowledgements; outputs are the commands of :meth:`DriverCore.next_action` and the time of
:meth:`DriverCore.next_deadline`. Whatever the order of inputs:

- no command carries an amplitude above the device limit or the lowest cap of any live
  claim (the test's own model of the claims, not the core's);
- nothing that can stimulate goes out while stimulation is latched off;
- a stop asked for is the next thing the writer does (``stim off`` first);
- the watchdog's deadline holds: once the heartbeat is older than ``watchdog_s`` and the
  box may run anything, the next action is the stop, and an idle writer is told to wake
  by then; a pulse's end is a deadline the same way, and past it nothing is wanted.
"""

from __future__ import annotations

import contextlib
import math
import re

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

from psychotact.errors import InputError
from psychotact.stim.clock import VirtualClock
from psychotact.stim.commands import Encoder, PadDrive
from psychotact.stim.core import DriverCore, may_stimulate
from psychotact.stim.planner import DeviceView, Step, next_step
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import EPS_MA, Caps
from psychotact.stim.state import Identity, StimState, StimulationStopped
from psychotact.stim.writer import CoreLock

PROFILE = load_profile("tactility64")
WATCHDOG_S = 0.5
AMP = re.compile(r"\*amp (\S+)")
pads = st.integers(1, 64)
# Mostly amplitudes a driver takes (so the box runs something), some it must refuse.
amps = st.one_of(st.sampled_from([0.5, 1.0, 1.5, 2.0, 2.5]), st.floats(0, 3), st.floats(0, 11))
bad_amps = st.one_of(st.just(math.nan), st.floats(-1, 0), st.floats(10.01, 100))
# Mostly caps that leave something to drive, some that forbid everything.
caps = st.builds(
    Caps,
    st.one_of(st.floats(2, 10), st.floats(0, 10)),
    st.dictionaries(pads, st.floats(0, 10), max_size=6),
)
anodes = st.lists(pads, max_size=3, unique=True).map(tuple)


def line_amps(line: str) -> dict[int, float]:
    """The amplitudes a velec definition sets, read from the line itself."""
    found = AMP.search(line)
    if found is None:
        return {}
    out = {}
    for item in found.group(1).rstrip(",").split(","):
        pad, _, amp = item.partition("=")
        out[int(pad)] = float(amp)
    return out


class CoreMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.clock = VirtualClock()
        self.own = Caps(6.0)
        self.core = DriverCore(PROFILE, self.own, self.clock.now(), watchdog_s=WATCHDOG_S)
        self.gen = self.core.begin_connection(self.clock.now())
        fresh = DeviceView.unknown(PROFILE.encoding.velec_ids)
        silent = DeviceView({v: s for v, s in fresh.slots.items()}, stim_on=False)
        self.core.identified(Identity("new connection"), silent, self.clock.now())
        self.beat = self.clock.now()
        self.claims: dict[int, tuple[Caps, tuple[int, ...]]] = {0: (self.own, ())}
        self.stop_asked = False  # a stop asked for that the writer has not run yet
        # A pulse asked for: (its state's number, its length in s, its end once written).
        self.pulsing: tuple[int, float, float | None] | None = None

    # -- what the model allows -----------------------------------------------------------
    def allowed(self, pad: int) -> float:
        limit = PROFILE.limits.amp_max_ma
        for claim_caps, claim_anodes in self.claims.values():
            if pad in claim_anodes:
                return 0.0
            limit = min(limit, claim_caps.cap_for(pad))
        return limit

    def state(self) -> StimState:
        return self.core.snapshot("", None, (0, 0))

    def may_be_on(self) -> bool:
        return bool(self.core.view().active()) or bool(self.state().desired)

    def pulse_end(self) -> float | None:
        """The end of the pulse still wanted (None: none, or not on the wire yet)."""
        if self.pulsing is None or self.state().seq != self.pulsing[0]:
            self.pulsing = None  # superseded (a newer state, a stop, a claim's turning off)
            return None
        return self.pulsing[2]

    # -- the callers ------------------------------------------------------------------------
    @rule(wanted=st.dictionaries(pads, amps | bad_amps, max_size=2))
    def set_active_refused(self, wanted: dict[int, float]) -> None:
        self.set_active(wanted)

    @rule(wanted=st.dictionaries(pads, amps, min_size=1, max_size=4))
    def set_active(self, wanted: dict[int, float]) -> None:
        with contextlib.suppress(InputError, StimulationStopped):
            self.core.set_active(wanted, None, self.clock.now())

    @rule(pad=pads, amp=amps, ms=st.one_of(st.floats(1, 300), st.floats(1, 2_000)))
    def pulse(self, pad: int, amp: float, ms: float) -> None:
        try:
            seq = self.core.pulse(pad, amp, None, ms, self.clock.now())
        except (InputError, StimulationStopped):
            return
        self.pulsing = (seq, ms / 1000.0, None)

    @rule(new=caps, its_anodes=anodes)
    def claim(self, new: Caps, its_anodes: tuple[int, ...]) -> None:
        key, _running = self.core.claim(new, its_anodes, self.clock.now())
        self.claims[key] = (new, its_anodes)

    @rule(data=st.data(), new=caps)
    def change_claim(self, data: st.DataObject, new: Caps) -> None:
        key = data.draw(st.sampled_from(sorted(self.claims)))
        self.core.change_claim(key, new, None, self.clock.now())
        self.claims[key] = (new, self.claims[key][1])

    @precondition(lambda self: len(self.claims) > 1)
    @rule(data=st.data())
    def drop_claim(self, data: st.DataObject) -> None:
        key = data.draw(st.sampled_from(sorted(k for k in self.claims if k != 0)))
        self.core.drop_claim(key, self.clock.now())
        del self.claims[key]

    @rule()
    def stop(self) -> None:
        assert self.core.begin_stop("emergency stop", self.clock.now())
        assert self.state().stop_pending and self.state().stopped
        self.stop_asked = True

    @rule(wanted=st.dictionaries(pads, amps, min_size=1, max_size=4))
    def stop_while_driving(self, wanted: dict[int, float]) -> None:
        """The case the latch is for: the box runs something, F12, the writer goes on."""
        self.set_active(wanted)
        self.writer_settles()
        self.stop()
        self.writer_settles()

    @rule()
    def heartbeat(self) -> None:
        self.core.feed_watchdog(self.clock.now())
        self.beat = self.clock.now()

    @rule()
    def rearm(self) -> None:
        """As the driver's rearm: the stop sequence under way is waited for first."""
        for _ in range(3):
            if not self.state().stop_pending:
                break
            self.act()
        if self.state().stop_pending:  # a stop waiting for its quiet time: not yet
            return
        self.core.rearm(None, self.clock.now())
        self.beat = self.clock.now()

    @rule()
    def surprise_reply(self) -> None:
        """A reply that answers nothing: the driver stops on the reason it gives."""
        reason = self.core.message("Re:[] ok", True, self.clock.now())
        if reason is not None:
            self.stop()

    @rule(dt=st.one_of(st.floats(0, 0.2), st.floats(0, 1.0)))
    def time_passes(self, dt: float) -> None:
        self.clock.advance_to(self.clock.now() + dt)

    @initialize(bug=st.booleans())
    def planner_bug(self, bug: bool) -> None:
        """``bug``: the planner plans towards the last non-empty state ever wanted, whatever
        is wanted now (stale, maybe above today's caps, wanted while stopped): the core's
        latch and its encoder's caps must hold against it."""
        if not bug:
            return
        stale: dict[int, PadDrive] = {}

        def buggy(
            enc: Encoder,
            view: DeviceView,
            wanted: dict[int, PadDrive],
            anodes: tuple[int, ...],
            hz: int | None,
            since: dict[int, int],
        ) -> Step | None:
            if wanted:
                stale.clear()
                stale.update(wanted)
            return next_step(enc, view, dict(stale), anodes, hz, since=since)

        self.core.planner = buggy

    # -- the writer and the box ---------------------------------------------------------------
    @rule()
    def writer_settles(self) -> None:
        """The writer acts until it is idle (or stops)."""
        for _ in range(30):
            if self.act() != "step":
                return

    @rule()
    def writer_acts(self) -> None:
        self.act()

    def act(self) -> str:
        core, now = self.core, self.clock.now()
        overdue = now - self.beat > WATCHDOG_S and self.may_be_on()
        try:
            action = core.next_action(now)
        except Exception as e:  # a planner bug: the writer's crash path stops (writer.py)
            assert self.core.planner is not next_step, e
            self.stop()
            return "crashed"
        if self.stop_asked or overdue:
            # Stop first: nothing planned goes out before the stop sequence.
            assert action.kind == "stop", (action, overdue)
        end = self.pulse_end()
        # Past a pulse's end, the step turned it off (the pads are wanted off).
        assert end is None or now < end
        if action.kind == "stop":
            self.run_stop(now)
        elif action.kind == "step":
            assert action.step is not None
            seq = core.about_to_send(action, self.gen)
            assert seq is not None  # nothing changed between the plan and the send
            line = action.step.command.line
            if may_stimulate(line):
                assert not self.state().stopped, line
            for pad, amp in line_amps(line).items():
                assert amp <= self.allowed(pad) + EPS_MA, (line, pad, self.allowed(pad))
            core.mark_written(seq, now)
            if self.pulsing is not None and self.pulsing[2] is None and seq >= self.pulsing[0]:
                self.pulsing = (self.pulsing[0], self.pulsing[1], now + self.pulsing[1])
            core.commit(action, now)
        else:
            # Idle: an idle writer is told to wake by the watchdog's expiry and the pulse's end.
            deadline = core.next_deadline()
            due = [t for t in (self.pulse_end(),) if t is not None]
            if self.may_be_on():
                due.append(self.beat + WATCHDOG_S + 1e-3)
            if due:
                assert deadline is not None and deadline <= min(due) + 1e-9, (deadline, due)
        return action.kind

    def run_stop(self, now: float) -> None:
        """The box acknowledges ``stim off`` and every deselect."""
        core = self.core
        job = core.take_stop()
        core.off_acknowledged(now)
        for vid in PROFILE.encoding.velec_ids:
            core.deselected(vid, now)
        core.finish_stop(job, now)
        self.stop_asked = False

    # -- always ------------------------------------------------------------------------------
    @invariant()
    def the_box_runs_nothing_above_the_caps_once_it_moved_on(self) -> None:
        """What the box is known to run was allowed when it was sent; a claim that lowers
        a cap turns the wanted pads off (never clipped), so the wanted state obeys now."""
        desired = self.state().desired
        for pad, drive in desired.items():
            assert drive.amp_ma <= self.allowed(pad) + EPS_MA, (pad, drive)


CoreMachine.TestCase.settings = settings(
    max_examples=100,
    stateful_step_count=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
test_the_driver_core = CoreMachine.TestCase


def test_an_input_between_the_writers_idle_and_its_wait_is_not_slept_through() -> None:
    """The writer finds nothing to do, and before it waits a caller wants a state (the
    caller's notify wakes no one yet): the wait returns at once, not after ``real_s``
    (before, the idle writer slept up to 50 ms with a new state to send)."""
    clock = VirtualClock()
    core = DriverCore(PROFILE, Caps(6.0), clock.now())
    lock = CoreLock(core, clock)
    with lock as now:
        core.begin_connection(now)
        silent = DeviceView(dict(DeviceView.unknown(PROFILE.encoding.velec_ids).slots), False)
        core.identified(Identity("new connection"), silent, now)
    while True:  # tidy what is there
        with lock as now:
            action = core.next_action(now)
            if action.kind != "step":
                break
            core.commit(action, now)
    assert action.kind == "idle"
    assert not lock.wait_input(0.0)  # nothing new: it would wait
    with lock as now:
        core.set_active({1: 1.0}, None, now)
    assert lock.wait_input(2.0)  # at once: an input the writer has not seen
    with lock as now:
        assert core.next_action(now).kind == "step"
    assert not lock.wait_input(0.0)  # seen now


def test_a_stim_off_handed_over_after_the_writer_took_its_stop_never_confirms_a_later_one() -> None:
    """Real time: the caller latches the stop, the writer wakes and takes it before the
    caller's ``stim off`` is handed over (so it sends its own), then the caller's arrives.
    Before, that stim off stayed for the NEXT stop, whose sequence then took its old reply
    for the box's acknowledgement of a stop asked later (seen in
    test_simulated_time's real-time run: the close's stop took the first stop's)."""
    core = DriverCore(PROFILE, Caps(6.0), 0.0)
    core.begin_connection(0.0)
    silent = DeviceView(dict(DeviceView.unknown(PROFILE.encoding.velec_ids).slots), False)
    core.identified(Identity("new connection"), silent, 0.0)
    assert core.begin_stop("first", 1.0)
    first = core.take_stop()  # the writer, first
    assert first.off_sent is None  # it sends a stim off of its own
    core.stop_off_sent("the caller's stim off for the first stop")  # late
    core.off_acknowledged(1.1)
    core.finish_stop(first, 1.1)
    assert core.begin_stop("second", 2.0)
    assert core.take_stop().off_sent is None  # not the first stop's: its own stim off
    assert core.begin_stop("third", 3.0)
    core.stop_off_sent("the caller's stim off for the third stop")  # in time
    assert core.take_stop().off_sent == "the caller's stim off for the third stop"
