"""The stimulator console screen: pick a pad, pulse it, refusals, all off, connect."""

from __future__ import annotations

from pathlib import Path

from textual.widgets import Input

from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.stim_console import StimConsoleScreen, parse_number
from psychotact.tui.widgets.forearm_grid import PadPicker
from tests.waiting import handled, until


def _app(tmp_path: Path) -> PsychotactApp:
    # The watchdog is not what these tests are about (tests/tui/test_stim_safety.py is):
    # on a loaded machine a 1 s stall of the UI loop would stop the box between two keys.
    return PsychotactApp(
        Settings(data_dir=tmp_path / "data", stimulator="sim://?heartbeat_s=0", watchdog_s=30.0)
    )


def _status(screen: StimConsoleScreen) -> str:
    return screen.message


async def test_pick_a_pad_and_pulse_it(tmp_path: Path) -> None:
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        screen = app.screen
        assert isinstance(screen, StimConsoleScreen)
        picker = screen.query_one(PadPicker)
        assert app.focused is picker
        await pilot.press("right", "right", "down", "enter")  # pad 7 on V1
        assert screen.pad == 7
        screen.query_one("#amp", Input).value = "2,5"  # a comma is read as the decimal point
        screen.query_one("#ms", Input).value = "200"
        assert await until(pilot, lambda: app.stimulator is not None)
        await pilot.press("f5")
        box = app.stimulator.simulator
        # the box's timeline, not its state now: a loaded machine may poll after the 200 ms
        assert await until(pilot, lambda: any(e.pads == {7: 2.5} for e in box.timeline))
        assert await until(pilot, lambda: "2.5mA" in picker.cell_text(7) or not box.stimulating())
        assert await until(pilot, lambda: box.stimulating() == {})
        on = [e for e in box.timeline if e.pads]
        assert [e.pads for e in on] == [{7: 2.5}]
        assert "pulse: pad 7 at 2.5 mA, 100 µs, 30 Hz for 200 ms" in _status(screen)


async def test_refused_values_send_nothing(tmp_path: Path) -> None:
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        screen = app.screen
        assert await until(pilot, lambda: app.stimulator is not None)
        stim = app.stimulator
        sent = stim.state.commands_sent
        for field, value, reason in [
            ("#amp", "7", "pad 1: 7 mA is above the global cap of 6 mA"),
            ("#amp", "abc", "amplitude: 'abc' is not a number"),
            ("#width", "20", "pulse width 20 µs is outside 50-5000 µs"),
            ("#freq", "0", "frequency 0 Hz is outside 1-400 Hz"),
            ("#ms", "0", "pulse length 0.0 ms is outside 1-60000 ms"),
        ]:
            for other, good in [
                ("#amp", "1.0"),
                ("#width", "100"),
                ("#freq", "30"),
                ("#ms", "100"),
            ]:
                screen.query_one(other, Input).value = good
            screen.query_one(field, Input).value = value
            await pilot.press("f5")
            assert reason in _status(screen), (value, _status(screen))
            assert _status(screen).startswith("[red]not sent")
        assert await handled(pilot)
        assert stim.state.commands_sent == sent
        assert stim.simulator.timeline[-1].pads == {}


async def test_all_off_and_rearm(tmp_path: Path) -> None:
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        screen = app.screen
        assert await until(pilot, lambda: app.stimulator is not None)
        box = app.stimulator.simulator
        screen.query_one("#ms", Input).value = "60000"
        await pilot.press("f5")
        assert await until(pilot, lambda: box.stimulating() == {1: 1.0})
        await pilot.press("f6")
        assert await until(pilot, lambda: box.stimulating() == {})
        await pilot.press("f12")
        await pilot.press("f5")
        assert "stopped" in _status(screen).lower()
        await pilot.press("a")  # the rearm's wait is a worker's: until it has ended
        assert await until(pilot, lambda: "rearmed" in _status(screen)), _status(screen)
        await pilot.press("f5")
        assert await until(pilot, lambda: box.stimulating() == {1: 1.0}), (
            app.stimulator.state.stop_reason,
            app.stimulator.state.last_error,
            _status(screen),
        )


async def test_connect_to_another_url(tmp_path: Path) -> None:
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        screen = app.screen
        first = app.stimulator
        url = screen.query_one("#url", Input)
        url.value = "/dev/no-such-stimulator"
        await pilot.press("f7")
        assert await until(pilot, lambda: "NOT CONNECTED" in app.stimulator_label)
        assert "cannot open stimulator port /dev/no-such-stimulator" in app.stimulator_label
        assert app.stimulator is None and first.state.link == "closed"
        await pilot.press("f5")
        assert "not connected" in _status(screen)
        url.value = "sim://?seed=2&heartbeat_s=0"
        await pilot.press("f7")
        assert await until(pilot, lambda: app.stimulator is not None)
        assert app.stimulator.state.identity.connection == "new connection"


def test_parse_number() -> None:
    assert parse_number(" 2.5 ", "amp") == 2.5
    assert parse_number("2,5", "amp") == 2.5
    assert parse_number("30", "freq", integer=True) == 30
    for bad, integer in [("2.5", True), ("", False), ("nan", False), ("1e", False)]:
        try:
            parse_number(bad, "x", integer=integer)
        except ValueError as e:
            assert str(e).startswith("x:")
        else:
            raise AssertionError(bad)


async def test_the_selected_subjects_anodes_cannot_be_pulsed(tmp_path: Path) -> None:
    from psychotact.cli import main

    assert main(["subject", "new", "P7"]) == 0  # into tmp_path/data (the conftest's data dir)
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        app.selected_subject = "P7"
        await pilot.press("s")
        screen = app.screen
        anodes = app.store.mapping("P7").forearm.anodes
        assert app.stimulator.anodes == tuple(sorted(anodes)) and anodes
        assert f"anode channels {', '.join(map(str, anodes))}" in _status(screen)
        screen.pad = anodes[0]
        await pilot.press("tab")  # leave the pad picker so the picked pad is used
        await pilot.press("f5")
        assert f"pad {anodes[0]} is an anode and cannot be driven" in _status(screen)
        picker = screen.query_one(PadPicker)
        # the anodes are drawn apart from the matrices; their positions are unconnected
        assert picker.cell_text(anodes[0]) == "·"
        assert "anode electrodes: ch 47, ch 48" in str(picker.render())


async def test_without_a_subject_the_default_mappings_anode_channels_cannot_be_pulsed(
    tmp_path: Path,
) -> None:
    """Issue 24, item 16: with no subject the console drove anode channel 47 (the default
    mapping's) like any pad; the default mapping's set-up is the one in force then."""
    from psychotact.model.default_mapping import default_mapping

    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        assert await until(pilot, lambda: app.stimulator is not None)
        await pilot.press("s")
        screen = app.screen
        assert isinstance(screen, StimConsoleScreen)
        forearm = default_mapping().forearm
        assert "no subject (the default mapping): anode channels 47, 48" in _status(screen)
        box = app.stimulator.simulator
        await pilot.press("tab")  # leave the pad picker so the picked pad is used
        for pad in (*forearm.anodes, *forearm.unconnected):
            screen.pad = pad
            await pilot.press("f5")
            assert _status(screen).startswith("[red]not sent"), (pad, _status(screen))
        assert all(not e.pads for e in box.timeline)


async def test_the_selected_subjects_unconnected_positions_cannot_be_pulsed(
    tmp_path: Path,
) -> None:
    from psychotact.cli import main
    from psychotact.files.mappings import save_mapping
    from psychotact.model.forearm import Role

    assert main(["subject", "new", "P8"]) == 0
    app = _app(tmp_path)
    path = app.store.mapping_path("P8")
    save_mapping(path, app.store.mapping("P8").clear(5).set_role(37, Role.UNCONNECTED))
    async with app.run_test(size=(160, 50)) as pilot:
        app.selected_subject = "P8"
        await pilot.press("s")
        screen = app.screen
        assert isinstance(screen, StimConsoleScreen)
        box = app.stimulator.simulator
        screen.pad = 37
        await pilot.press("tab")  # leave the pad picker so the picked pad is used
        await pilot.press("f5")
        assert "not sent: pad 37 is unconnected" in _status(screen)
        assert screen.query_one(PadPicker).cell_text(37) == "·"
        assert all(37 not in e.pads for e in box.timeline)


async def test_what_the_box_says_keeps_its_brackets(tmp_path: Path) -> None:
    """Defect 5: text with brackets was eaten as markup."""
    app = _app(tmp_path)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("s")
        screen = app.screen
        app.stimulator._device_message("Re:[battery 87] [keys]", False)
        assert await until(
            pilot, lambda: "Re:[battery 87] [keys]" in str(screen.query_one("#identity").render())
        )


async def test_at_100x30_the_traffic_shows_its_newest_lines(tmp_path: Path) -> None:
    """Issue 31, item 3: the panel showed the oldest 8 of the 16 lines it was given, so
    after a pulse it looked current while it was stale."""
    from tests.tui.test_small_terminal import screen_lines

    app = _app(tmp_path)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.press("s")
        screen = app.screen
        assert isinstance(screen, StimConsoleScreen)
        assert await until(pilot, lambda: app.stimulator is not None)
        await pilot.press("enter", "f5")  # pulse pad 1
        box = app.stimulator.simulator
        assert await until(pilot, lambda: any(e.pads for e in box.timeline))

        def newest_shown() -> bool:
            newest = list(app.stimulator.traffic.tail)[-1].partition(" ")[2]
            return any(newest[:28] in line for line in screen_lines(app))

        assert len(app.stimulator.traffic.tail) > 10
        assert await until(pilot, newest_shown), "\n".join(screen_lines(app))


async def test_at_100x30_each_fact_of_the_box_is_whole_on_its_line(tmp_path: Path) -> None:
    """Issue 31's walk: at 100 columns the panel wrapped "frequency: 30 Hz   global cap: 6"
    above a lone "mA"; hardware and firmware shared a line the same way."""
    from tests.tui.test_small_terminal import screen_lines

    app = _app(tmp_path)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.press("s")
        screen = app.screen
        assert isinstance(screen, StimConsoleScreen)
        assert await until(pilot, lambda: "firmware:" in str(screen.query_one("#identity").content))
        await pilot.pause()
        lines = screen_lines(app)
        cap = f"global cap: {app.settings.global_cap_ma:g} mA"
        for fact in ("frequency: 30 Hz", cap, "hardware: TACTILITY-64", "firmware: psychotact-sim"):
            assert any(fact in line for line in lines), "\n".join(lines)
