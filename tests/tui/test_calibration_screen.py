"""The calibration screen: the discomfort key stops the pulse at once; a whole run by keys."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from pathlib import Path

from psychotact.calibration.journal import journal_path, read
from psychotact.calibration.live import prepare
from psychotact.calibration.procedure import Phase
from psychotact.calibration.store import StimulationSettings, load_current
from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.calibration import CalibrationScreen
from tests.calibration.small_subject import make_subject


async def until(pilot, condition: Callable[[], bool], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        await pilot.pause(0.02)


def app_for(data_dir: Path, stimulus_s: float) -> tuple[PsychotactApp, Path]:
    settings = Settings(data_dir=data_dir)
    store = make_subject(data_dir)
    plan = prepare(
        store,
        "t1",
        settings,
        10.0,
        preset_name="fast",
        stimulation=StimulationSettings(stimulus_s=stimulus_s, interval_s=0.0),
    )
    app = PsychotactApp(settings, start=lambda a: CalibrationScreen(a, plan=plan))
    return app, store.folder("t1")


async def test_discomfort_key_stops_the_pulse_at_once_and_lowers_the_cap(data_dir: Path) -> None:
    app, folder = app_for(data_dir, stimulus_s=30.0)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, CalibrationScreen)
        await until(pilot, lambda: screen.presenter is not None)
        device = screen.stim.simulator  # type: ignore[union-attr]
        shown = screen.proc.run.next_presentation()  # type: ignore[union-attr]
        await pilot.press("space")
        await until(pilot, lambda: device.stimulating().get(shown.pad) == shown.amplitude_ma)
        pressed = time.monotonic()
        await pilot.press("x")
        await until(pilot, lambda: not device.stimulating())
        assert time.monotonic() - pressed < 15.0  # not the 30 s the pulse was asked for
        await until(pilot, lambda: not screen.pulsing)
        _, entries = read(journal_path(folder))
        assert entries[-1]["kind"] == "respond" and entries[-1]["response"] == "discomfort"
        cap = screen.proc.run.caps_ma[shown.pad]  # type: ignore[union-attr]
        assert cap < shown.amplitude_ma
        assert screen.stim.caps.cap_for(shown.pad) == cap  # type: ignore[union-attr]
        assert device.violations == []
        assert "discomfort" in str(screen.query_one("#cal-status").render())


async def test_a_whole_calibration_by_keys_writes_the_file(data_dir: Path) -> None:
    app, folder = app_for(data_dir, stimulus_s=0.02)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, CalibrationScreen)
        await until(pilot, lambda: screen.presenter is not None)
        proc = screen.proc
        assert proc is not None
        await pilot.press("s")  # skip the first pad
        for _ in range(200):
            if proc.phase != Phase.THRESHOLDS:
                break
            shown = proc.run.next_presentation()
            await pilot.press("space")
            await until(pilot, lambda: screen.delivered is not None and not screen.pulsing)
            await pilot.press("y" if shown.amplitude_ma >= 1.2 else "n")  # type: ignore[union-attr]
        assert proc.phase == Phase.MATCHING
        for _ in range(100):
            if proc.phase != Phase.MATCHING:
                break
            await pilot.press("space")
            await until(pilot, lambda: screen.delivered is not None and not screen.pulsing)
            await pilot.press("2")  # same
        assert proc.phase == Phase.DONE
        await pilot.press("f")
        await pilot.press("f")  # saved once, not twice
        assert len(list((folder / "calibration").glob("*.toml"))) == 1
        entries_before = len(proc.entries)
        await pilot.press("r")  # redo the last pad after the save: a new journal, whole story
        _, journaled = read(journal_path(folder))
        assert len(journaled) == entries_before + 1
        await asyncio.sleep(0)
    cal = load_current(folder)
    assert cal is not None
    statuses = {p.pad: p.status for p in cal.pads}
    assert statuses[1] == "skipped" and 1 not in cal.working_ma()
    assert all(s == "measured" for p, s in statuses.items() if p != 1)
    assert all(abs(t - 1.2) <= 0.2 for t in cal.thresholds_ma().values())
    assert cal.matching.complete
    assert journal_path(folder).exists()  # the redo after the save is in progress


async def test_discomfort_key_while_matching_stops_and_lowers_that_pads_cap(
    data_dir: Path,
) -> None:
    from psychotact.calibration.limits import Response

    app, _ = app_for(data_dir, stimulus_s=30.0)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, CalibrationScreen)
        await until(pilot, lambda: screen.presenter is not None)
        proc = screen.proc
        assert proc is not None
        while proc.phase == Phase.THRESHOLDS:  # thresholds by the engine; the keys come next
            p = proc.run.next_presentation()
            proc.respond(Response.FELT if p.amplitude_ma >= 1.2 else Response.NOT_FELT)  # type: ignore[union-attr]
        device = screen.stim.simulator  # type: ignore[union-attr]
        c = proc.next_step()
        await pilot.press("space")
        await until(pilot, lambda: device.stimulating().get(c.reference_pad) == c.reference_ma)  # type: ignore[union-attr]
        pressed = time.monotonic()
        await pilot.press("x")
        await until(pilot, lambda: not device.stimulating())
        assert time.monotonic() - pressed < 15.0  # not the 30 s the pulse was asked for
        await until(pilot, lambda: not screen.pulsing)
        assert not device.stimulating()  # the second pulse of the pair never came
        assert proc.run.caps_ma[c.reference_pad] < c.reference_ma  # type: ignore[union-attr]
        assert screen.stim.caps.cap_for(c.reference_pad) < c.reference_ma  # type: ignore[union-attr]
        assert proc.entries[-1]["kind"] == "matching_discomfort"
        assert device.violations == []
