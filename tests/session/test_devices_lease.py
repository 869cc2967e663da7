"""A session's stimulator: the app's connection borrowed through the lease in real time
(with the subject's caps and anodes, given back on closing), else its own."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from psychotact.cli import main
from psychotact.config import Settings, load_settings
from psychotact.session.devices import open_devices
from psychotact.session.headless import SessionClock
from psychotact.session.setup import Prepared, Request, prepare
from psychotact.stim.safety import Caps
from psychotact.stim.shared import SharedStimulator

FOUND = Caps(5.0, {9: 1.5})
FOUND_ANODES = (63, 64)


@pytest.fixture
def settings(data_dir) -> Settings:
    assert main(["subject", "new", "D1"]) == 0
    return load_settings().model_copy(update={"watchdog_s": 30.0})


@pytest.fixture
def prepared(settings: Settings) -> Iterator[Prepared]:
    p = prepare(Request(subject="D1", task="FD", source="pads", amplitude_ma=1.0), settings)
    yield p
    p.close()


@pytest.fixture
def shared(settings: Settings) -> Iterator[SharedStimulator]:
    app_stim = SharedStimulator(settings)
    driver = app_stim.connect()
    assert driver is not None
    driver.set_caps(FOUND)
    driver.set_anodes(FOUND_ANODES)  # the stimulator console's, say
    yield app_stim
    app_stim.close()


def test_a_real_time_session_borrows_with_the_subjects_anodes_and_gives_all_back(
    prepared: Prepared, settings: Settings, shared: SharedStimulator
) -> None:
    """Defect: a borrowed driver kept the anodes it had (none: the app opens it without a
    subject), so the session drove the subject's pads without their anodes."""
    driver = shared.driver
    assert driver is not None
    devices = open_devices(prepared, settings, SessionClock(), 1.0, shared=shared)
    try:
        assert devices.stim is driver and not devices.owned
        assert driver.anodes == prepared.mapping.forearm.anodes != ()
        assert driver.caps.pad_caps_ma == prepared.amplitudes.pad_caps
        driver.set_active({1: 1.0})
        assert driver.wait_idle(10)
    finally:
        devices.close()
    box = driver.simulator
    assert box is not None and box.stimulating() == {}
    assert driver.caps == FOUND and driver.anodes == FOUND_ANODES
    assert driver.state.link == "connected"  # the app's: not closed by the session


def test_an_accelerated_session_opens_its_own_and_closes_it(
    prepared: Prepared, settings: Settings, shared: SharedStimulator
) -> None:
    devices = open_devices(prepared, settings, SessionClock(speed=5.0), 5.0, shared=shared)
    own = devices.stim
    assert own is not shared.driver and devices.owned
    assert own.anodes == prepared.mapping.forearm.anodes
    devices.close()
    assert own.state.link == "closed"
    assert shared.driver is not None and shared.driver.state.link == "connected"
    assert shared.driver.caps == FOUND and shared.driver.anodes == FOUND_ANODES
