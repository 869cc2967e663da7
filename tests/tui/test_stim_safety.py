"""The app's stimulator: header, F12 on every screen, stops on exit, crash, signal, watchdog."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from textual.pilot import Pilot
from textual.widgets import Header, Input

from psychotact.config import Settings
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.tui.app import PsychotactApp
from psychotact.tui.destinations import DESTINATIONS
from tests.waiting import until

# The watchdog's test sets its own; the others stop by F12, exit, crash or signal, and a
# loaded machine stalls the UI loop past the 1 s default, which stopped them first.
NOT_THE_WATCHDOG_S = 30.0


def _settings(tmp_path: Path, **kw: object) -> Settings:
    kw.setdefault("watchdog_s", NOT_THE_WATCHDOG_S)
    return Settings(data_dir=tmp_path / "data", stimulator="sim://?heartbeat_s=0", **kw)


async def _box(pilot: Pilot, app: PsychotactApp) -> SimulatedStimulator:
    """The simulated box, once the app's connection (a worker) has come up."""
    assert await until(pilot, lambda: app.stimulator is not None), app.stimulator_label
    assert app.stimulator is not None and app.stimulator.simulator is not None
    return app.stimulator.simulator


async def _stimulate(pilot: Pilot, app: PsychotactApp, pads: dict[int, float]) -> None:
    stim = app.stimulator
    if stim.state.stopped:
        stim.rearm()
    stim.set_active(pads)
    assert await until(pilot, lambda: stim.simulator.stimulating() == pads)


async def test_header_shows_the_link_state(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    async with app.run_test(size=(160, 50)) as pilot:
        assert app.stimulator is not None
        assert app.sub_title == (
            "stimulator idle · sim://?heartbeat_s=0 (simulated), connected, battery 87%"
        )
        await _stimulate(pilot, app, {5: 1.0})
        assert await until(pilot, lambda: "STIMULATING 1 pad" in app.sub_title)
        await pilot.press("f12")
        # The header says STOPPED, whole at 100 columns; the reason is in the body's line.
        assert await until(pilot, lambda: app.sub_title.startswith("stimulator STOPPED · "))
        assert "STOPPED (emergency stop (F12))" in app.stimulator_label
    assert (tmp_path / "data" / "logs").is_dir()  # the traffic log of the session


async def test_emergency_key_stops_on_every_screen(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    async with app.run_test(size=(160, 50)) as pilot:
        box = await _box(pilot, app)
        screens = [None, *DESTINATIONS]
        for dest in screens:
            if dest is not None:
                app.open_destination(dest)
                await pilot.pause()
            await _stimulate(pilot, app, {9: 1.5, 10: 1.5})
            await pilot.press("f12")
            assert await until(pilot, lambda: box.stimulating() == {}), dest
            assert app.stimulator.state.stopped
            if dest is not None:
                app.pop_screen()
                await pilot.pause()
        assert box.violations == []


async def test_emergency_key_works_while_an_input_has_focus(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        amp = app.screen.query_one("#amp", Input)
        amp.focus()
        await pilot.press("2")
        assert app.focused is amp
        await _stimulate(pilot, app, {3: 2.0})
        await pilot.press("f12")
        box = await _box(pilot, app)
        assert await until(pilot, lambda: box.stimulating() == {})
        assert app.focused is amp and "f12" not in amp.value


async def test_exit_stops_and_closes(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    async with app.run_test(size=(160, 50)) as pilot:
        stim = app.stimulator
        box = stim.simulator
        await _stimulate(pilot, app, {1: 1.0})
        await app.action_quit()
    assert box.stimulating() == {} and stim.state.link == "closed"


async def test_unhandled_exception_stops(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    with pytest.raises(ZeroDivisionError):
        async with app.run_test(size=(160, 50)) as pilot:
            box = await _box(pilot, app)
            await _stimulate(pilot, app, {2: 1.0})
            app.call_later(lambda: 1 / 0)
            assert await until(pilot, lambda: app._exception is not None)
    assert box.stimulating() == {}
    assert box.timeline[-1].pads == {}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT])
async def test_signal_stops_and_exits(tmp_path: Path, sig: int) -> None:
    app = PsychotactApp(_settings(tmp_path))
    async with app.run_test(size=(160, 50)) as pilot:
        # pytest runs tests on the main thread, where the app hears stop signals (its guard).
        assert app.guard.hears_signals, "no stop-on-signal handler"
        box = await _box(pilot, app)
        await _stimulate(pilot, app, {4: 1.0})
        os.kill(os.getpid(), sig)
        assert await until(pilot, lambda: box.stimulating() == {})
        # the guard asks the app once the stop's replies are in (at most guard.DRAIN_S)
        assert await until(pilot, lambda: app.return_code is not None)
    assert app.return_code == (130 if sig == signal.SIGINT else 128 + sig)
    assert box.stimulating() == {}


async def test_watchdog_stops_when_the_ui_stops_answering(tmp_path: Path) -> None:
    # 3 s: fifteen heartbeats' worth, so a busy test machine does not trip it by itself.
    watchdog_s = 3.0
    app = PsychotactApp(_settings(tmp_path, watchdog_s=watchdog_s))
    async with app.run_test(size=(160, 50)) as pilot:
        box = await _box(pilot, app)
        driver = app.stimulator
        beats: list[float] = []
        beat = driver.heartbeat

        def counted_beat() -> None:
            beats.append(driver.clock.now())
            beat()

        driver.heartbeat = counted_beat  # type: ignore[method-assign]
        await _stimulate(pilot, app, {6: 1.0})
        assert await until(pilot, lambda: box.stimulating() == {6: 1.0})
        beats.clear()
        # heartbeats over longer than the watchdog keep it going (a span of them, whatever
        # the wall time it took to see it)
        assert await until(
            pilot, lambda: len(beats) > 1 and beats[-1] - beats[0] > watchdog_s * 1.25
        )
        assert box.stimulating() == {6: 1.0} and not app.stimulator.state.stopped
        app.heartbeat_timer.pause()  # the UI "freezes"
        assert await until(pilot, lambda: box.stimulating() == {}, timeout=15)
        assert app.stimulator.state.stop_reason.startswith("watchdog")


async def test_header_colour_follows_the_stimulator(tmp_path: Path) -> None:
    app = PsychotactApp(
        Settings(data_dir=tmp_path / "d", stimulator="sim://", watchdog_s=NOT_THE_WATCHDOG_S)
    )
    async with app.run_test(size=(120, 30)) as pilot:

        def header(name: str) -> bool:  # the class is on the screen's header alone
            return app.screen.query_one(Header).has_class(name)

        assert await until(pilot, lambda: header("-stim-simulated"))
        stim = app.stimulator
        assert stim is not None
        stim.set_active({17: 1.0}, width_us=100)
        assert await until(pilot, lambda: header("-stim-stimulating"))
        await pilot.press("f12")
        assert await until(pilot, lambda: header("-stim-down"))
        assert not header("-stim-stimulating")
        await pilot.press("s")  # another screen's header has it at once
        assert header("-stim-down")
