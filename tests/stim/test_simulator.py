"""The simulated box: replies as the device, validation, timeline, violations."""

from __future__ import annotations

import pytest

from psychotact.stim.profile import DeviceProfile
from psychotact.stim.safety import Caps
from psychotact.stim.simulator import SimulatedStimulator


@pytest.fixture
def box(profile: DeviceProfile) -> SimulatedStimulator:
    box = SimulatedStimulator(
        profile, Caps(global_cap_ma=6.0, pad_caps_ma={3: 2.0}), heartbeat_s=5.0
    )
    assert box.handle("iam TACTILITY\r\n", 0.0) == ["Re:[] new connection"]
    return box


def test_identification_and_queries(box: SimulatedStimulator) -> None:
    assert box.handle("elec 1 *pads_qty 64", 0.1) == ["Re:[] ok"]
    (battery,) = box.handle("battery ?", 0.2)
    assert battery.startswith("Re:[] battery *capacity=87% *voltage=")
    assert box.handle("hardware ?", 0.3) == ["Re:[] hardware TACTILITY-64 (simulated)"]
    assert box.handle("firmware ?", 0.3) == ["Re:[] firmware psychotact-sim 1.0"]
    assert box.handle("[12] freq 30", 0.4) == ["Re:[12] ok"]
    box.disconnect(1.0)
    assert box.handle("iam TACTILITY", 2.0) == ["Re:[] re-connection"]


def test_refuses_before_identification(profile: DeviceProfile) -> None:
    box = SimulatedStimulator(profile)
    assert box.handle("stim on", 0.0) == ["Re:[] error not identified (send iam first)"]
    assert box.handle("iam SOMETHING", 0.0)[0].startswith("Re:[] error unknown device name")


@pytest.mark.parametrize(
    "line",
    [
        "freq 0",
        "freq 401",
        "freq fast",
        "velec 17 *selected 0",
        "velec 10 *name a *elec 1 *pads 3=C *amp 3=10.5 *width 3=100 *selected 1",
        "velec 10 *name a *elec 1 *pads 3=C *amp 3=2.55 *width 3=100 *selected 1",
        "velec 10 *name a *elec 1 *pads 3=C *amp 3=2.5 *width 3=45 *selected 1",
        "velec 10 *name a *elec 1 *pads 65=C *amp 65=2.5 *width 65=100 *selected 1",
        "velec 10 *name a *elec 1 *pads 3=X *amp 3=2.5 *width 3=100 *selected 1",
        "velec 10 *name a *elec 1 *amp 3=2.5 *width 3=100 *selected 1",
        "velec 10 *selected 2",
        "stim nobody",
        "jump",
    ],
)
def test_error_replies_for_bad_commands(box: SimulatedStimulator, line: str) -> None:
    (reply,) = box.handle(line, 1.0)
    assert reply.startswith("Re:[] error ")
    assert box.stimulating() == {}


def test_timeline_follows_velecs_and_stim_on(box: SimulatedStimulator) -> None:
    box.handle(
        "velec 10 *special_anodes 1 *name p10 *elec 1 *pads 3=C,5=C *amp 3=1.5,5=2.5"
        " *width 3=100,5=100 *selected 1 *sync 0",
        1.0,
    )
    assert box.stimulating() == {}
    box.handle("stim on", 1.1)
    assert box.stimulating() == {3: 1.5, 5: 2.5}
    box.handle("velec 10 *selected 0", 2.0)
    box.handle("stim off", 3.0)
    assert [(e.t, e.pads) for e in box.timeline] == [(0.0, {}), (1.1, {3: 1.5, 5: 2.5}), (2.0, {})]
    assert box.violations == []


def test_reselect_alone_does_not_restart(box: SimulatedStimulator) -> None:
    box.handle("stim on", 0.5)
    box.handle("velec 10 *name p10 *elec 1 *pads 3=C *amp 3=1.5 *width 3=100 *selected 1", 1.0)
    box.handle("velec 10 *selected 0", 1.5)
    assert box.handle("velec 10 *selected 1", 2.0) == ["Re:[] ok"]
    assert box.stimulating() == {}


@pytest.mark.parametrize(("keep", "expected"), [(True, {3: 1.5, 5: 2.0}), (False, {5: 2.0})])
def test_unlisted_pads_kept_or_dropped(profile: DeviceProfile, keep: bool, expected: dict) -> None:
    box = SimulatedStimulator(profile, keep_unlisted=keep)
    box.handle("iam TACTILITY", 0)
    box.handle("stim on", 0)
    box.handle("velec 10 *name a *elec 1 *pads 3=C *amp 3=1.5 *width 3=100 *selected 1", 1)
    box.handle("velec 10 *name a *elec 1 *pads 5=C *amp 5=2.0 *width 5=100 *selected 1", 2)
    assert box.stimulating() == expected


def test_violations_count_caps_and_device_limit(box: SimulatedStimulator) -> None:
    box.handle(
        "velec 10 *name a *elec 1 *pads 3=C,4=C *amp 3=2.5,4=6.5 *width 3=100,4=100 *selected 1",
        1.0,
    )
    assert [(v.pad, v.amp_ma, v.what) for v in box.violations] == [
        (3, 2.5, "pad 3 cap"),
        (4, 6.5, "global cap"),
    ]
    (reply,) = box.handle(
        "velec 11 *name b *elec 1 *pads 7=C *amp 7=11.0 *width 7=100 *selected 1", 2.0
    )
    assert reply.startswith("Re:[] error amplitude above 10.0 mA")
    assert box.violations[-1].what == "global cap" and box.violations[-1].amp_ma == 11.0


def test_full_syntax_and_anode_mask(profile: DeviceProfile) -> None:
    box = SimulatedStimulator(profile)
    box.handle("iam TACTILITY", 0)
    cathodes = ",".join(f"{p}={int(p == 2)}" for p in range(1, 65))
    amps = ",".join(f"{p}={'2.5' if p == 2 else '0.0'}" for p in range(1, 65))
    widths = ",".join(f"{p}=100" for p in range(1, 65))
    line = (
        f"velec 12 *name v *elec 1 *cathodes {cathodes} *anode {2**63}"
        f" *amp {amps} *width {widths} *selected 1 *sync 0"
    )
    assert box.handle(line, 1) == ["Re:[] ok"]
    box.handle("stim on", 2)
    assert box.stimulating() == {2: 2.5}
    assert box.velecs[12].anodes == {64}
    assert box.handle("stim v", 3) == ["Re:[] ok"]


def test_unsolicited_lines_only_while_connected(profile: DeviceProfile) -> None:
    box = SimulatedStimulator(
        profile, heartbeat_s=1.0, battery_pct=21.0, battery_drain_pct_per_h=3600
    )
    assert box.poll(10.0) == []
    box.handle("iam TACTILITY", 0.0)
    seen = [line for t in range(0, 40) for line in box.poll(t * 0.5)]
    assert "heartbeat" in seen
    assert any(line.startswith("battery low *capacity=") for line in seen)
