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

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING
from typing import Protocol as TypingProtocol

from psychotact.errors import DeviceError, InputError
from psychotact.model.driver import PadDriver
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.protocol import StimClass
from psychotact.session.plan import (
    Delivery,
    PadChange,
    Signal,
    StimulusPlan,
    merge_close,
    pads_plan,
    restrict,
)
from psychotact.session.sources import PlannedSource, PlanSource, StimulusSource, never
from psychotact.stim.clock import Clock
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

    def signal(self) -> Signal | None:
        """The hand's signal of the last plan (taken once: the next plan makes a new one)."""
        out, self._signal = self._signal, None
        return out


def hand_plan(act: TrialActivity, class_id: str, coder: Coder | None = None) -> StimulusPlan:
    """A simulated-hand trial's plan: its detections coded (or latched through the mapping)."""
    if coder is not None:
        from psychotact.session.coding import sensor_events

        events = sensor_events(act.events, act.rate_hz, act.strengths, act.onsets)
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

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]: ...


POLL_REAL_S = 0.004  # how often (real seconds) the device's acknowledged pad set is sampled
IDLE_WAIT_REAL_S = 1.0  # after a presentation, how long (real seconds) its replies may take


class Deliverer:
    """Plays plans through a driver and records what the device was acknowledged to run.

    Under a fast-changing plan the driver coalesces (a newer pad set replaces one
    not yet sent), so the record comes from the driver's view of the device, sampled
    while the plan plays, not from the plan.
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
        self.mark: float | None = None  # driver-clock time the last delivery began
        # Called with each plan and what it delivered (the e-skin's samples go to LSL)
        self.listeners: list[Callable[[StimulusPlan, Delivery], None]] = []

    @property
    def drivable(self) -> frozenset[int]:
        return frozenset(self.amplitudes)

    def _mark(self) -> float:
        return self.driver.clock.now()

    def acknowledged_since(self, mark: float | None) -> tuple[frozenset[int], bool] | None:
        """(every pad the box acknowledged running from ``mark`` on, was its state known
        throughout), from the driver's record; None before any delivery."""
        if mark is None:
            return None
        entries = self.driver.acknowledged(mark)
        pads = frozenset().union(*(frozenset(e.pads) for e in entries)) if entries else frozenset()
        return pads, all(e.known for e in entries)

    def acknowledged(self) -> frozenset[int]:
        """What the box acknowledged since the last delivery began (empty if unknown)."""
        got = self.acknowledged_since(self.mark)
        return got[0] if got else frozenset()

    def _real_per_clock(self) -> float:
        return self.clock.real(1.0) or 1.0

    def _poll_step(self) -> float:
        return POLL_REAL_S / self._real_per_clock()

    def deliver(
        self,
        plan: StimulusPlan,
        expected: frozenset[int],
        cancelled: Callable[[], bool] = never,
    ) -> Delivery:
        """Play ``plan`` (pads without an amplitude left out); stop early if ``cancelled()``."""
        playable = restrict(plan, self.drivable)
        seen: list[PadChange] = []
        mark = self.mark = self._mark()
        onset = self.clock.now()
        step = self._poll_step()

        def sample() -> None:
            # what the box runs, with each pad's amplitude and width: what the skin gets
            active = self.driver.state.active
            levels = tuple((p, d.amp_ma, d.width_us) for p, d in sorted(active.items()))
            if not seen or seen[-1].levels != levels:
                seen.append(
                    PadChange(max(0.0, self.clock.now() - onset), frozenset(active), levels)
                )

        def wait_until(t: float) -> bool:
            while (left := onset + t - self.clock.now()) > 0:
                if cancelled():
                    return False
                self.clock.sleep(min(left, step))
                sample()
            return not cancelled()

        stopped: str | None = None
        # On an accelerated clock a state may be planned to last a few real milliseconds,
        # less than the box takes to confirm it: it would be coalesced away and the trial
        # judged undelivered. A rehearsal waits for each state's acknowledgement instead
        # (the presentation stretches on the session clock); real time never waits.
        accelerated = self._real_per_clock() < 1.0
        ack_wait = IDLE_WAIT_REAL_S / self._real_per_clock()
        try:
            for change in playable.changes:
                if not wait_until(change.t):
                    stopped = "cancelled"
                    break
                self.driver.set_active(drives_of(change, self.amplitudes), self.width_us)
                if accelerated:  # every planned state reaches the box, however fast the clock
                    self.driver.wait_idle(timeout_s=ack_wait)
                sample()
        except (DeviceError, InputError) as e:  # a stop, a lost link, a refused state
            stopped = str(e) or type(e).__name__
        if stopped:
            self._safe_off()
        # Every state acknowledged (or refused) before judging: at least a second of real
        # time, however fast the session clock runs (a late reply still counts, within it).
        self.driver.wait_idle(timeout_s=max(2.0, IDLE_WAIT_REAL_S / self._real_per_clock()))
        sample()
        offset = self.clock.now()
        changes = tuple(c for c in seen if c.pads or seen.index(c) > 0)
        acked = self.acknowledged_since(mark)
        delivery = Delivery(
            onset,
            offset,
            changes,
            expected,
            stopped,
            planned=playable.pads,
            acknowledged=acked[0] if acked else None,
            acknowledged_known=acked[1] if acked else True,
        )
        for listener in self.listeners:
            listener(plan, delivery)
        return delivery

    def _safe_off(self) -> None:
        try:
            self.driver.all_off()
        except Exception:  # the driver is already stopped or gone: nothing more to send
            return
