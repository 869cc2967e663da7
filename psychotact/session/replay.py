"""The ``replay:FILE`` source: contact episodes of a recorded e-skin session, in order.

An episode runs from the first contact after a quiet spell to the moment no
sensor has been in contact for ``QUIET_S``. Each presentation plays the next
episode (after the last one, the first again) through the subject's mapping,
so a recorded sitting can be rehearsed with another mapping or stimulator.
The recording's own detected contacts are used; a recording without any is
run through the chapter-5 detector first.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from psychotact.errors import InputError
from psychotact.model.mapping import Mapping
from psychotact.model.protocol import StimClass
from psychotact.session.plan import PadChange, StimulusPlan, merge_close
from psychotact.session.sources import PlannedSource

if TYPE_CHECKING:
    from psychotact.eskin.recording import Recording
    from psychotact.session.coding import Coder

QUIET_S = 0.3
LEAD_S = 0.2  # quiet time before the episode, as with the simulated hand


def episodes(events: np.ndarray, rate_hz: float) -> list[list[tuple[float, frozenset[int]]]]:
    """Contact events (sample, sensor, contact) -> episodes of (seconds, sensors in contact)."""
    out: list[list[tuple[float, frozenset[int]]]] = []
    on: set[int] = set()
    current: list[tuple[float, frozenset[int]]] = []
    for e in np.sort(events, order="sample"):
        t = float(e["sample"]) / rate_hz
        if not on and current and t - current[-1][0] >= QUIET_S:
            out.append(current)
            current = []
        sid = int(e["sensor"])
        on.add(sid) if e["contact"] else on.discard(sid)
        current.append((t, frozenset(on)))
    if current:
        if current[-1][1]:  # still in contact when the recording ended
            current.append((current[-1][0] + QUIET_S, frozenset()))
        out.append(current)
    return [ep for ep in out if any(s for _, s in ep)]


def _detect(recording: Recording) -> np.ndarray:
    from psychotact.eskin.detector import ContactDetector

    detector = ContactDetector()
    return detector.process(recording.volts).events


class ReplaySource(PlannedSource):
    def __init__(self, path: str | Path, mapping: Mapping, coder: Coder | None = None) -> None:
        from psychotact.eskin.recording import load

        folder = Path(path)
        if not folder.exists():
            raise InputError("no such recording", where=str(folder))
        recording = load(folder)
        rate = float(recording.meta.get("rate_hz", 2000))
        events = recording.events if len(recording.events) else _detect(recording)
        self.episodes = episodes(events, rate)
        if not self.episodes:
            raise InputError("the recording has no contacts to replay", where=str(folder))
        self.name = f"replay:{folder}"
        self.mapping = mapping
        self.coder = coder
        self.played = 0

    def plan(self, stim_class: StimClass) -> StimulusPlan:
        episode = self.episodes[self.played % len(self.episodes)]
        self.played += 1
        t0 = episode[0][0] - LEAD_S
        sensors = tuple((t - t0, s) for t, s in episode)
        if self.coder is not None and not self.coder.latched:
            from psychotact.session.coding import events_from_sets

            end = sensors[-1][0] if sensors else 0.0
            coded = self.coder.code(events_from_sets(sensors), end)
            return StimulusPlan(stim_class.id, merge_close(coded), sensors)
        changes = [PadChange(t, self.mapping.pads_for(s)) for t, s in sensors]
        return StimulusPlan(stim_class.id, merge_close(changes), sensors)
