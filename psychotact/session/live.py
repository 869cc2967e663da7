"""The ``live`` source: the real e-skin loop, with the trial's onset and end from contacts.

The closed loop (detector events -> the session's coding -> pads -> driver) is attached
only while a trial is under way, so touches between trials never reach the subject; it
drives through the presentation's window, so what it asked is the trial's plan and what
the box acknowledged its delivery (:mod:`psychotact.session.settle`). The trial begins
at the first contact after the experimenter presents it (a touch under way then is let
end first) and ends once no sensor has been in contact for ``QUIET_S`` and the coding
drives nothing more (an event's burst, a scan step); it is cut short, its pads off, when
the stimulator stops or its link goes, the e-skin is silent for ``ESKIN_SILENT_S`` (its
reads found nothing: a reader that waited for a CPU is not a silent e-skin; it makes the
trial late, and one read past tolerance is invalid, held up, and presented again) or a
sensor is found faulty (:mod:`psychotact.eskin.health`: within 10 ms for a rail, a
second for chatter), or a contact lasts ``MAX_TRIAL_S``. With the simulated e-skin
(``sim://``) the class's contact script is played on the simulated hand, so the whole
path can be rehearsed without a hand. :meth:`LiveSource.strengths` follows one contact
the same way with the loop driving nothing (the intensity scale's calibration,
:mod:`psychotact.session.scale_fit`); a source opened without a driver does only that.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import TYPE_CHECKING

from psychotact.errors import DeviceError
from psychotact.model.driver import PadDriver
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.mapping_text import ranges
from psychotact.model.protocol import StimClass
from psychotact.session.plan import Delivery, StimulusPlan
from psychotact.session.sources import Cancelled, Player, never
from psychotact.session.stimulus import SessionDriver, wait_acknowledged
from psychotact.stim.clock import Clock

if TYPE_CHECKING:
    from psychotact.eskin.pipeline import Pipeline
    from psychotact.model.detector import DetectorSettings
    from psychotact.session.coding import Coder

QUIET_S = 0.3
NO_CONTACT_TIMEOUT_S = 30.0
BASELINE_WAIT_S = 30.0
POLL_S = 0.005
# A live trial ends with a reason when, from its first contact, it lasts longer than
# this (a stuck sensor, a touch held on), or when the e-skin sends no frame for
# ESKIN_SILENT_S (the link open, nothing on it); both stop its pads at once.
MAX_TRIAL_S = 10.0
ESKIN_SILENT_S = 1.0


class LiveSource:
    name = "live"

    def __init__(
        self,
        pipeline: Pipeline,
        mapping: PadMapping,
        driver: SessionDriver | None,
        amplitudes: Mapping[int, float],
        width_us: int = 100,
        coder: Coder | None = None,
    ) -> None:
        """``coder``: the session's coding (None: latched at ``amplitudes``); ``driver``
        None: no stimulator (it only calibrates a scale, :meth:`strengths`)."""
        from psychotact.coding.types import Context
        from psychotact.eskin.loop import ClosedLoop
        from psychotact.eskin.samples import SimulatedSamples

        self.pipeline = pipeline
        self.mapping = mapping
        self.driver = driver
        if coder is None:
            self.loop = ClosedLoop(Context.at_working(mapping, amplitudes, width_us), driver)
        else:
            self.loop = ClosedLoop(coder.context, driver, coder.coding)
        self.simulated = isinstance(pipeline.samples, SimulatedSamples)
        pipeline.start()

    @classmethod
    def open(
        cls,
        url: str,
        profile: str,
        mapping: PadMapping,
        driver: SessionDriver | None,
        amplitudes: Mapping[int, float],
        width_us: int = 100,
        detector: DetectorSettings | None = None,
        coder: Coder | None = None,
    ) -> LiveSource:
        from psychotact.eskin.pipeline import Pipeline

        pipeline = Pipeline.open(url, profile, settings=detector)
        return cls(pipeline, mapping, driver, amplitudes, width_us, coder)

    def present(
        self,
        player: Player,
        stim_class: StimClass,
        expected: frozenset[int],
        cancelled: Cancelled = never,
        on_plan: Callable[[StimulusPlan], None] | None = None,
    ) -> Delivery:
        """A live trial: the contacts drive the pads, through the presentation's window
        (what the loop asked is what was planned; what the box acknowledged, delivered)."""
        if self.driver is None:
            raise DeviceError("the live source has no stimulator: it presents nothing")
        window = player.current(expected)
        stopped = self.watch(stim_class, window, player.clock, cancelled)
        wait_acknowledged(self.driver, player.clock)
        # how late the loop followed the touch (a starved reader): past tolerance, held up
        return replace(player.finish(stopped=stopped), lag_s=self.pipeline.worst_lag_s())

    def strengths(
        self, stim_class: StimClass, clock: Clock, cancelled: Cancelled = never
    ) -> list[float]:
        """One contact followed as a trial is, the loop driving nothing: the strengths of
        its presses as the coding sees them. A contact cut short (a fault) is no
        calibration: DeviceError with the reason."""
        self.loop.events.clear()
        why = self.watch(stim_class, None, clock, cancelled)
        if why is not None:
            raise DeviceError(f"the scale's calibration contact: {why}")
        return [e.strength for e in self.loop.events if e.press]

    def recode(self, coder: Coder) -> None:
        from psychotact.eskin.loop import ClosedLoop

        self.loop = ClosedLoop(coder.context, self.driver, coder.coding)

    def status(self) -> str | None:
        return self.pipeline.status().line()

    def ready(self) -> bool:
        return self.pipeline.status().phase == "detect"

    def contacts(self) -> list[bool] | None:
        return [bool(c) for c in self.pipeline.contacts()]

    def watch(
        self,
        stim_class: StimClass,
        window: PadDriver | None,
        clock: Clock,
        cancelled: Callable[[], bool] = lambda: False,
    ) -> str | None:
        """One trial: wait for contact, follow it to its end, the loop driving through
        ``window`` (None: nothing). Why it was cut short (a stopped stimulator, a silent
        or faulty e-skin, no contact, too long), or None."""
        start = clock.now()
        while not self.ready():  # the hands-off baseline after start-up (about 1 s of frames)
            if cancelled():
                return "cancelled"
            if not self.pipeline.reading():  # its detector still compiling (numba: seconds,
                # a minute on a loaded machine): no frame is late yet, the wait starts after
                if self.pipeline.reader.error:
                    raise DeviceError(self.pipeline.reader.error)
                start = clock.now()
            silent = self.pipeline.silent_s()
            if silent > ESKIN_SILENT_S:
                raise DeviceError(
                    f"the e-skin sent no frame for {silent:.1f} s (before its baseline)"
                )
            if clock.now() - start > BASELINE_WAIT_S:  # frames come, too slowly to use
                raise DeviceError(
                    f"the e-skin baseline did not finish within {BASELINE_WAIT_S:g} s: "
                    "its frames come too slowly (the machine is too busy?)"
                )
            clock.sleep(0.05)
        faults_before = set(self.pipeline.faults())
        held = self._clear(clock, cancelled, faults_before)
        if held is not None:
            return held
        start = clock.now()
        onset: float | None = None
        last_contact = start
        self.loop.last_error = None
        self.loop.driver = window
        self.pipeline.reset_lag()
        self.pipeline.loop = self.loop
        try:
            if self.simulated:
                self.pipeline.play(stim_class.contact, label=stim_class.id)
            while True:
                now = clock.now()
                fault = self._fault(faults_before)
                if fault is not None:
                    return fault
                contacts = self.pipeline.contacts()
                if contacts.any():
                    last_contact = now
                    if onset is None:
                        onset = now
                    elif now - onset > MAX_TRIAL_S:
                        on = [int(i) + 1 for i in contacts.nonzero()[0]]
                        return (
                            f"contact on sensors {ranges(on)} for more than {MAX_TRIAL_S:g} s "
                            "(a stuck sensor, or a touch held on)"
                        )
                elif onset is not None and now - last_contact >= QUIET_S and self._idle():
                    return None
                elif onset is None and now - start > NO_CONTACT_TIMEOUT_S:
                    return f"no contact within {NO_CONTACT_TIMEOUT_S:g} s"
                if cancelled():
                    return "cancelled"
                clock.sleep(POLL_S)
        finally:
            self.pipeline.loop = None
            self.loop.stop()  # every pad off, through the window
            self.loop.driver = self.driver

    def _clear(
        self, clock: Clock, cancelled: Callable[[], bool], faults_before: set[int]
    ) -> str | None:
        """Wait until no sensor is in contact: a touch under way when the trial is presented
        is not its contact (its press came before the coding listens). Why not, or None."""
        since = clock.now()
        while (contacts := self.pipeline.contacts()).any():
            fault = self._fault(faults_before)
            if fault is not None:
                return fault
            if cancelled():
                return "cancelled"
            if clock.now() - since > MAX_TRIAL_S:
                on = [int(i) + 1 for i in contacts.nonzero()[0]]
                return (
                    f"contact on sensors {ranges(on)} for more than {MAX_TRIAL_S:g} s before "
                    "the trial (a stuck sensor, or a touch held on)"
                )
            clock.sleep(POLL_S)
        return None

    def _idle(self) -> bool:
        """The coding drives nothing and has no timer pending (an event's burst, a scan)."""
        return not self.loop.drives and not self.loop.pending

    def _fault(self, faults_before: set[int]) -> str | None:
        """What ends the trial at once: the stimulator stopped, the e-skin silent or faulty."""
        if self.driver is not None:
            state = self.driver.state
            if state.stopped:
                return f"stimulation stopped: {state.stop_reason or 'stopped'}"
            if state.link != "connected":
                return f"the stimulator link is {state.link}"
        if self.loop.last_error:
            return f"the stimulator refused a state: {self.loop.last_error}"
        silent = self.pipeline.silent_s()
        if silent > ESKIN_SILENT_S:
            return f"the e-skin sent no frame for {silent:.1f} s (its link open, nothing on it)"
        new = sorted(set(self.pipeline.faults()) - faults_before)
        if new:
            return f"e-skin sensor fault, excluded: {self.pipeline.describe_faults(new)}"
        return None

    def signal(self) -> None:
        return None  # recorded as it streams (stream())

    def stream(self) -> Pipeline:
        return self.pipeline

    def close(self) -> None:
        self.pipeline.stop()
