"""Watch the in-process simulated stimulator: was it still stimulating when the link closed?

Closing a ``sim://`` link stops the simulated box (as a Bluetooth drop does), which a
serial box would not do; so "stimulation ended off" is judged at the moment the link
closed: the host must have switched the box off before it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from psychotact.stim.simulator import SimulatedStimulator


@dataclass
class BoxWatch:
    at_close: list[dict[int, float]] = field(default_factory=list)  # pads on at each close
    devices: list[SimulatedStimulator] = field(default_factory=list)

    @property
    def ended_off(self) -> bool:
        return bool(self.at_close) and not any(self.at_close)

    def acknowledged_on(self) -> bool:
        """Did any box ever run a pad?"""
        return any(e.pads for d in self.devices for e in d.timeline)


def watch_box(monkeypatch: pytest.MonkeyPatch) -> BoxWatch:
    watch = BoxWatch()
    original = SimulatedStimulator.disconnect

    def disconnect(self: SimulatedStimulator, now: float) -> None:
        watch.at_close.append(dict(self.stimulating()))
        if self not in watch.devices:
            watch.devices.append(self)
        original(self, now)

    monkeypatch.setattr(SimulatedStimulator, "disconnect", disconnect)
    return watch
