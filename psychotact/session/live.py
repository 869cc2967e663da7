"""The ``live`` source: the real e-skin loop, with the trial's onset and end from contacts.

The closed loop (contacts -> mapping -> pads -> driver) is attached only while
a trial is under way, so touches between trials never reach the subject. The
trial begins at the first contact after the experimenter presents it and ends
once no sensor has been in contact for ``QUIET_S``. With the simulated e-skin
(``sim://``) the class's contact script is played on the simulated hand, so the
whole path can be rehearsed without a hand.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from psychotact.errors import InputError
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.protocol import StimClass
from psychotact.session.plan import Delivery, PadChange, StimulusPlan
from psychotact.session.sources import Cancelled, Player, never
from psychotact.session.stimulus import SessionDriver
from psychotact.stim.clock import Clock

if TYPE_CHECKING:
    from psychotact.eskin.live import LivePipeline
    from psychotact.model.detector import DetectorSettings

QUIET_S = 0.3
NO_CONTACT_TIMEOUT_S = 30.0
BASELINE_WAIT_S = 10.0
POLL_S = 0.005


class LiveSource:
    name = "live"

    def __init__(
        self,
        pipeline: LivePipeline,
        mapping: PadMapping,
        driver: SessionDriver,
        amplitudes: Mapping[int, float],
        width_us: int = 100,
    ) -> None:
        from psychotact.eskin.loop import ClosedLoop
        from psychotact.eskin.sources import SimulatedSource

        self.pipeline = pipeline
        self.mapping = mapping
        self.driver = driver
        self.loop = ClosedLoop(mapping, driver, amplitudes, width_us=width_us)
        self.simulated = isinstance(pipeline.source, SimulatedSource)
        pipeline.start()

    @classmethod
    def open(
        cls,
        url: str,
        profile: str,
        mapping: PadMapping,
        driver: SessionDriver,
        amplitudes: Mapping[int, float],
        width_us: int = 100,
        detector: DetectorSettings | None = None,
    ) -> LiveSource:
        from psychotact.eskin.live import LivePipeline

        pipeline = LivePipeline.open(url, profile, settings=detector)
        return cls(pipeline, mapping, driver, amplitudes, width_us)

    def present(
        self,
        player: Player,
        stim_class: StimClass,
        expected: frozenset[int],
        cancelled: Cancelled = never,
        on_plan: Callable[[StimulusPlan], None] | None = None,
    ) -> Delivery:
        """A live trial (nothing is planned: the contacts drive the pads)."""
        return self.watch(stim_class, expected, player.clock, cancelled)

    def status(self) -> str | None:
        return self.pipeline.status().line()

    def ready(self) -> bool:
        return self.pipeline.status().phase == "detect"

    def contacts(self) -> list[bool] | None:
        return [bool(c) for c in self.pipeline.contacts()]

    def watch(
        self,
        stim_class: StimClass,
        expected: frozenset[int],
        clock: Clock,
        cancelled: Callable[[], bool] = lambda: False,
    ) -> Delivery:
        """One trial: wait for contact, follow it to its end, report what the device ran."""
        start = clock.now()
        while not self.ready():  # the hands-off baseline after start-up (about 1 s)
            if clock.now() - start > BASELINE_WAIT_S or cancelled():
                raise InputError("the e-skin baseline did not finish: keep hands off the hand")
            clock.sleep(0.05)
        start = clock.now()
        seen: list[PadChange] = []
        wanted: set[int] = set()  # what the loop asked the stimulator for
        onset: float | None = None
        last_contact = start
        stopped: str | None = None
        self.pipeline.loop = self.loop
        try:
            if self.simulated:
                self.pipeline.play(stim_class.contact, label=stim_class.id)
            while True:
                now = clock.now()
                touching = any(self.pipeline.contacts())
                if touching:
                    last_contact = now
                    if onset is None:
                        onset = now
                if onset is not None:
                    state = self.driver.state
                    wanted |= set(state.desired)
                    pads = frozenset(state.active)
                    if not seen or seen[-1].pads != pads:
                        seen.append(PadChange(now - onset, pads))
                    if not touching and now - last_contact >= QUIET_S:
                        break
                elif now - start > NO_CONTACT_TIMEOUT_S:
                    stopped = f"no contact within {NO_CONTACT_TIMEOUT_S:g} s"
                    break
                if cancelled():
                    stopped = "cancelled"
                    break
                clock.sleep(POLL_S)
        finally:
            self.pipeline.loop = None
            self.loop.stop()
        self.driver.wait_idle(timeout_s=2.0)
        if onset is None:
            onset = clock.now()
        offset = min(clock.now(), last_contact) if stopped is None else clock.now()
        return Delivery(
            onset,
            max(onset, offset),
            tuple(c for c in seen if c.pads or c.t > 0),
            expected,
            stopped,
            planned=frozenset(wanted),
        )

    def signal(self) -> None:
        return None  # recorded as it streams (stream())

    def stream(self) -> LivePipeline:
        return self.pipeline

    def close(self) -> None:
        self.pipeline.stop()
