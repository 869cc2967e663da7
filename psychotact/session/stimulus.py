"""Stimulus sources, and playing a presentation through the stimulator driver.

Sources make a :class:`StimulusPlan` per presentation:

* ``pads``: the protocol file's pad pattern for the class (or its contact's
  sensors through the mapping), onsets spread over ``spread_s``;
* ``sim-hand``: the simulated hand plays the class's contact script and the
  chapter-5 detector turns its synthetic piezo signals into contacts, which the
  mapping turns into pads: the same detection and mapping path as the live loop;
* ``replay:FILE``: contact episodes from a recorded e-skin session, in order.

:class:`Deliverer` plays a plan on a clock through the driver's pad-state API
and reports what the device was acknowledged to run (states the driver
coalesced away never reached the device and are not counted as delivered).
The ``live`` source (:mod:`psychotact.session.live`) follows the real loop instead;
every source presents through :meth:`~psychotact.session.sources.StimulusSource.present`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, cast
from typing import Protocol as TypingProtocol

from psychotact.errors import DeviceError, InputError
from psychotact.model.driver import PadDriver
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.protocol import StimClass
from psychotact.session.clock import suspend_time
from psychotact.session.plan import (
    ON_TIME_TOLERANCE_S,
    Delivery,
    PadChange,
    Signal,
    StimulusPlan,
    merge_close,
    on_span,
    pads_plan,
    restrict,
)
from psychotact.session.settle import Asked, Played, acknowledged
from psychotact.session.sources import Cancelled, PlannedSource, PlanSource, StimulusSource, never
from psychotact.stim.clock import Clock, VirtualClock
from psychotact.stim.commands import PadDrive

if TYPE_CHECKING:
    from psychotact.eskin.trial import TrialActivity
    from psychotact.model.detector import DetectorSettings
    from psychotact.session.coding import Coder
    from psychotact.stim.acks import Acknowledged
    from psychotact.stim.state import StimState

__all__ = [
    "Clock",
    "Deliverer",
    "Delivery",
    "PadsSource",
    "PlanSource",
    "SessionDriver",
    "SimHandSource",
    "StimulusSource",
    "Window",
    "make_source",
]

SOURCE_NAMES = ("sim-hand", "pads", "live", "replay:FILE")


class PadsSource(PlannedSource):
    name = "pads"

    def __init__(self, mapping: PadMapping, coder: Coder | None = None) -> None:
        self.mapping = mapping
        self.coder = coder

    def plan(self, stim_class: StimClass) -> StimulusPlan:
        plan = pads_plan(stim_class, self.mapping)
        if self.coder is None or self.coder.latched:
            return plan
        if not plan.sensors:
            raise InputError(
                f"class {stim_class.id!r} lists pads, not a contact: the pads source plays it "
                f"as written (coding latched), not {self.coder.coding.scheme}"
            )
        from psychotact.session.coding import events_from_sets

        changes = self.coder.code(events_from_sets(plan.sensors), plan.duration)
        return StimulusPlan(plan.class_id, merge_close(changes), plan.sensors)


class SimHandSource(PlannedSource):
    """The simulated hand, through the chapter-5 detector and the subject's mapping."""

    name = "sim-hand"

    def __init__(
        self,
        mapping: PadMapping,
        seed: int = 0,
        detector: DetectorSettings | None = None,
        coder: Coder | None = None,
    ) -> None:
        from psychotact.eskin.trial import HandTrialRunner

        self.mapping = mapping
        self.coder = coder
        self.hand = HandTrialRunner(mapping, seed=seed, settings=detector)
        self.hand.calibrate()  # "hands off" once, as at the start of a sitting
        self._signal: Signal | None = None

    def plan(self, stim_class: StimClass) -> StimulusPlan:
        act = self.hand.run_trial(stim_class.contact, label=stim_class.id)
        if act.volts is not None:
            self._signal = Signal(act.volts, act.events, act.rate_hz)
        return hand_plan(act, stim_class.id, self.coder)

    def strengths(
        self, stim_class: StimClass, clock: Clock, cancelled: Cancelled = never
    ) -> list[float] | None:
        act = self.hand.run_trial(stim_class.contact, label=stim_class.id)
        assert act.strengths is not None
        return [float(k) for e, k in zip(act.events, act.strengths, strict=True) if e["contact"]]

    def signal(self) -> Signal | None:
        """The hand's signal of the last plan (taken once: the next plan makes a new one)."""
        out, self._signal = self._signal, None
        return out


def hand_plan(act: TrialActivity, class_id: str, coder: Coder | None = None) -> StimulusPlan:
    """A simulated-hand trial's plan: its detections coded (or latched through the mapping)."""
    if coder is not None:
        from psychotact.session.coding import sensor_events

        events = sensor_events(act.events, act.rate_hz, act.strengths)
        changes = list(coder.code(events, act.duration_s))
    else:
        changes = [PadChange(t, pads) for t, pads in act.pad_timeline if t > 0 or pads]
    changes.append(PadChange(act.duration_s, frozenset()))
    touched: set[int] = set()
    sensors: list[tuple[float, frozenset[int]]] = []
    for e in act.events:
        sid = int(e["sensor"])
        touched.add(sid) if e["contact"] else touched.discard(sid)
        sensors.append((float(e["sample"]) / act.rate_hz, frozenset(touched)))
    sensors.append((act.duration_s, frozenset()))
    return StimulusPlan(class_id, merge_close(changes), tuple(sensors), eskin=act.volts)


def make_source(
    name: str,
    mapping: PadMapping,
    seed: int = 0,
    detector: DetectorSettings | None = None,
    coder: Coder | None = None,
) -> PlannedSource:
    if name == "pads":
        return PadsSource(mapping, coder)
    if name == "sim-hand":
        return SimHandSource(mapping, seed=seed, detector=detector, coder=coder)
    if name.startswith("replay:"):
        from psychotact.session.replay import ReplaySource

        return ReplaySource(name.removeprefix("replay:"), mapping, coder)
    if name == "live":
        raise InputError("the live source needs the stimulator: open it with open_source")
    raise InputError(f"unknown stimulus source {name!r} (sources are {', '.join(SOURCE_NAMES)})")


def drives_of(change: PadChange, amplitudes: Mapping[int, float]) -> dict[int, float | PadDrive]:
    """What one planned state asks the driver for: the coding's levels, or working amplitudes."""
    if change.levels:
        return {p: PadDrive(amp, width) for p, amp, width in change.levels}
    return {p: amplitudes[p] for p in change.pads}


# --- delivery --------------------------------------------------------------------------------
class SessionDriver(PadDriver, TypingProtocol):
    """The driver as a session uses it: the pad-state API (a coding's levels too) and
    what it reads besides."""

    def set_active(
        self, pads: Mapping[int, float | PadDrive], width_us: int | None = None
    ) -> int: ...

    @property
    def clock(self) -> Clock: ...

    @property
    def state(self) -> StimState: ...

    def wait_idle(self, timeout_s: float = 5.0) -> bool: ...

    @property
    def acknowledged_within_s(self) -> float:
        """Real seconds within which everything asked is acknowledged or the link is lost."""
        ...

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]: ...


IDLE_WAIT_REAL_S = 1.0  # after a presentation, how long (real seconds) its replies may take


def wait_acknowledged(driver: SessionDriver, clock: Clock) -> bool:
    """Wait until the box has acknowledged everything asked of it (True), or its link is
    lost, or ``driver.acknowledged_within_s`` (the link's own bound: a command unanswered
    within the reply timeout stops it, and an unanswered stop loses it) has passed: a
    presentation is judged from the box's replies, however slow the box, never from a
    fixed wait (2 s of real time gave a box slower than that an incomplete row). In slices
    of at least ``IDLE_WAIT_REAL_S`` (a second on the session clock, however fast it
    runs), so a stepped driver never runs its simulated time far past the box's last
    reply. Not :func:`psychotact.session.settle.settle`, which judges the trial after."""
    per_clock = clock.real(1.0) or 1.0
    step = max(2.0, IDLE_WAIT_REAL_S / per_clock)  # clock seconds
    bound = driver.acknowledged_within_s / per_clock
    waited = 0.0
    while True:
        start = clock.now()
        if driver.wait_idle(timeout_s=min(step, max(bound - waited, 0.0))):
            return True
        waited += clock.now() - start
        if driver.state.link != "connected" or waited >= bound:
            return False


def _to_session(clock: Clock, other: Clock) -> Callable[[float], float]:
    """Readings of ``other`` (the driver's clock) as ``clock``'s (the session's)."""
    if other is clock:
        return lambda t: t
    mapper = getattr(clock, "mapper", None)
    if mapper is not None:
        return cast("Callable[[float], float]", mapper(other))
    offset = clock.now() - other.now()
    return lambda t: t + offset


class Window:
    """One presentation on the driver, as the player sees it: when it began (session
    clock, driver clock, and a clock that counts suspended time), and every state asked
    of the driver through it (the player, the live loop or a coder drive through it)."""

    def __init__(self, driver: SessionDriver, clock: Clock, expected: frozenset[int]) -> None:
        self.driver, self.clock, self.expected = driver, clock, expected
        self.to_session = _to_session(clock, driver.clock)
        self._lock = threading.Lock()
        self.asked: list[PadChange] = []  # t: session clock
        self.states: list[Asked] = []  # every state asked (t: session clock)
        self._first_on: int | None = None  # the first stimulating state's number
        self.restart()

    def restart(self) -> None:
        """The window starts now (a plan about to play: its zero), if nothing was asked."""
        if self.asked:
            return
        self.mark = self.driver.clock.now()
        self.start = self.clock.now()
        self._suspend0 = suspend_time()

    def set_active(self, pads: Mapping[int, float | PadDrive], width_us: int | None = None) -> int:
        t = self.clock.now()
        seq = self.driver.set_active(pads, width_us)
        self._asked(t, seq, frozenset(p for p, d in pads.items() if _amp(d) > 0))
        return seq

    def all_off(self) -> int:
        t = self.clock.now()
        seq = self.driver.all_off()
        self._asked(t, seq, frozenset())
        return seq

    def _asked(self, t: float, seq: int, pads: frozenset[int]) -> None:
        with self._lock:
            self.states.append(Asked(seq, t, pads))
            if pads and self._first_on is None:
                self._first_on = seq
            if not self.asked or self.asked[-1].pads != pads:
                self.asked.append(PadChange(t, pads))

    @property
    def asked_pads(self) -> frozenset[int]:
        with self._lock:
            return frozenset().union(*(c.pads for c in self.asked))

    def played(
        self,
        planned: frozenset[int] | None,
        planned_on_s: float | None,
        stopped: str | None = None,
    ) -> Played:
        """What the player knows of the window now (its end: now). ``planned`` None: what
        was asked through it (the live loop's), for as long as it was asked: the states
        the driver did not supersede (settled against the log in ``acknowledged``)."""
        clock = self.clock
        end = clock.now()
        per_clock = clock.real(1.0) or 1.0
        suspended = 0.0
        if not isinstance(clock, VirtualClock):  # simulated time: the box is frozen with us
            suspended = max(0.0, suspend_time() - self._suspend0 - clock.real(end - self.start))
        first = self._first_on
        with self._lock:
            asked_onset = next((c.t for c in self.asked if c.pads), None)
            states = tuple(self.states)
        asked = None
        if planned is None:
            asked, planned, planned_on_s = states, self.asked_pads, None
        return Played(
            self.start,
            end,
            self.expected,
            planned,
            planned_on_s,
            stopped,
            sent=first is not None and self.driver.state.seq_written >= first,
            asked_onset=asked_onset,
            suspended_s=suspended / per_clock,
            tolerance_s=ON_TIME_TOLERANCE_S / per_clock,
            asked=asked,
        )

    def delivery(
        self,
        planned: frozenset[int] | None = None,
        planned_on_s: float | None = None,
        stopped: str | None = None,
    ) -> Delivery:
        """The window as the box acknowledged it up to now (``planned`` None: what was
        asked through it, for as long as it was asked: the live loop's)."""
        played = self.played(planned, planned_on_s, stopped)
        return acknowledged(played, self.driver.acknowledged(self.mark), self.to_session)


def _amp(drive: float | PadDrive) -> float:
    return drive.amp_ma if isinstance(drive, PadDrive) else float(drive)


class Deliverer:
    """Plays plans through a driver; every presentation (any source) is a :class:`Window`
    on it, and its :class:`Delivery` comes from the driver's acknowledgement log.

    Under a fast-changing plan the driver coalesces (a newer pad set replaces one not
    yet sent): the record is what the box acknowledged, never the plan.
    """

    def __init__(
        self,
        driver: SessionDriver,
        amplitudes: Mapping[int, float],
        clock: Clock,
        width_us: int | None = None,
    ) -> None:
        self.driver = driver
        self.amplitudes = dict(amplitudes)
        self.clock = clock
        self.width_us = width_us
        self.window: Window | None = None  # the presentation under way (or the last one)
        self._open = False
        self._planned: tuple[frozenset[int], float | None] | None = None
        # Called with each plan and what it delivered (the e-skin's samples go to LSL)
        self.listeners: list[Callable[[StimulusPlan, Delivery], None]] = []

    @property
    def drivable(self) -> frozenset[int]:
        return frozenset(self.amplitudes)

    def begin(self, expected: frozenset[int] = frozenset()) -> Window:
        """A presentation starts: a new window (shells open it before the runner's
        Deliver, so an interrupt from then on settles this presentation, never the last)."""
        self.window, self._open, self._planned = (
            Window(self.driver, self.clock, expected),
            True,
            None,
        )
        return self.window

    def current(self, expected: frozenset[int]) -> Window:
        """The window opened for this presentation, or a new one."""
        if self.window is None or not self._open:
            return self.begin(expected)
        self.window.expected = expected
        return self.window

    def finish(
        self,
        planned: frozenset[int] | None = None,
        planned_on_s: float | None = None,
        stopped: str | None = None,
    ) -> Delivery:
        """The presentation is over: its delivery, as the box acknowledged it."""
        window = self.window or self.begin()
        self._open = False
        return window.delivery(planned, planned_on_s, stopped)

    def so_far(self, stopped: str) -> Delivery:
        """The presentation under way (or the last), as the box acknowledged it up to now,
        cut short for ``stopped`` (an interrupt, an emergency stop). Never waits."""
        window = self.window or self.begin()
        planned, on_s = self._planned if self._planned is not None else (None, None)
        return window.delivery(planned, on_s, stopped)

    def _real_per_clock(self) -> float:
        return self.clock.real(1.0) or 1.0

    def deliver(
        self,
        plan: StimulusPlan,
        expected: frozenset[int],
        cancelled: Callable[[], bool] = never,
    ) -> Delivery:
        """Play ``plan`` (pads without an amplitude left out); stop early if ``cancelled()``.

        On an accelerated clock a state may be planned to last a few real milliseconds,
        less than the box takes to confirm it: it would be coalesced away and the trial
        judged undelivered. A rehearsal waits for each state's acknowledgement instead
        (the presentation stretches on the session clock, and its planned on-time with
        it, by at most the wait's bound per state); real time never waits."""
        playable = restrict(plan, self.drivable)
        window = self.current(expected)
        planned_on = on_span(playable.changes)
        self._planned = (playable.pads, planned_on)
        if not playable.pads:  # nothing to drive: nothing to wait for
            delivery = self.finish(playable.pads, planned_on)
            for listener in self.listeners:
                listener(plan, delivery)
            return delivery
        clock = self.clock
        window.restart()  # the plan's zero: now that it is made (a sim-hand plan takes time)
        origin = window.start
        stretch = 0.0
        accelerated = self._real_per_clock() < 1.0
        ack_wait = IDLE_WAIT_REAL_S / self._real_per_clock()

        def wait_until(t: float) -> bool:
            step = 0.004 / self._real_per_clock()  # how often cancelled() is asked
            while (left := t - clock.now()) > 0:
                if cancelled():
                    return False
                clock.sleep(min(left, step))
            return not cancelled()

        stopped: str | None = None
        changes = playable.changes
        try:
            for i, change in enumerate(changes):
                if not wait_until(origin + change.t):
                    stopped = "cancelled"
                    break
                window.set_active(drives_of(change, self.amplitudes), self.width_us)
                if accelerated and i + 1 < len(changes):
                    asked = clock.now()
                    self.driver.wait_idle(timeout_s=ack_wait)
                    late = clock.now() - (origin + changes[i + 1].t)
                    shift = min(late, clock.now() - asked, ack_wait)
                    if shift > 0:  # the acknowledgement's own wait: the plan moves with it
                        origin += shift
                        stretch += shift
                        self._planned = (playable.pads, planned_on + stretch)
        except (DeviceError, InputError) as e:  # a stop, a lost link, a refused state
            stopped = str(e) or type(e).__name__
        if stopped:
            self._safe_off(window)
        # Every state acknowledged (or refused, or the link lost) before judging: a late
        # reply still counts, as long as the link's own bound allows it.
        wait_acknowledged(self.driver, self.clock)
        state = self.driver.state
        if stopped is None and state.stopped:  # a stop latched during it (all off is allowed)
            stopped = f"stimulation stopped: {state.stop_reason or 'stopped'}"
        delivery = self.finish(playable.pads, planned_on + stretch, stopped)
        for listener in self.listeners:
            listener(plan, delivery)
        return delivery

    def _safe_off(self, window: Window) -> None:
        try:
            window.all_off()
        except Exception:  # the driver is already stopped or gone: nothing more to send
            return
