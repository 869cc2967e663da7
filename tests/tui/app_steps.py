"""Steps the app tests take on the simulated devices: the box behind the app's stimulator,
an unfinished calibration, console pulses (each waited for on the box's own timeline), a
session's trial presented until the subject may answer."""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterable
from typing import Any

import pytest
from textual.app import App
from textual.screen import Screen
from textual.widgets import Input, Static
from textual.widgets._footer import FooterKey  # not exported by textual.widgets

from psychotact.calibration.presenter import prepare
from psychotact.calibration.record import StimulationSettings
from psychotact.session.rows import TrialRow
from psychotact.session.runner import Stage
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.calibration import CalibrationScreen
from psychotact.tui.screens.home import HomeScreen
from psychotact.tui.screens.session import SessionScreen
from psychotact.tui.screens.stim_console import StimConsoleScreen
from tests.waiting import handled, press_now, until


def shown_keys(app: App) -> set[str]:
    """The keys the footer shows now: laid out on screen, not only bound."""
    return {k.key for k in app.screen.query(FooterKey) if k.display and k.region}


def sim_box(app: PsychotactApp) -> SimulatedStimulator:
    driver = app.stimulators.driver
    assert driver is not None and driver.simulator is not None
    return driver.simulator


async def calibrate_a_little(pilot, app: PsychotactApp, subject: str) -> None:
    """Two presentations answered, then Escape: the calibration stays unfinished."""
    plan = prepare(
        app.store,
        subject,
        app.settings,
        10.0,
        preset_name="fast",
        stimulation=StimulationSettings(stimulus_s=0.2, interval_s=0.0),
    )
    screen = CalibrationScreen(app, plan=plan)
    app.push_screen(screen)
    assert await until(pilot, lambda: screen.presenter is not None)
    box, before = sim_box(app), len(sim_box(app).timeline)
    for _ in range(2):
        await press_now(pilot, "space")
        assert await until(pilot, lambda: screen.delivered is not None and not screen.pulsing)
        await press_now(pilot, "n")
    assert any(e.pads for e in box.timeline[before:])
    await press_now(pilot, "escape")  # it asks: the calibration is in progress
    await press_now(pilot, "escape")
    assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))


async def console_pulses(pilot, app: PsychotactApp, pads: list[int]) -> None:
    await press_now(pilot, "s")
    assert await until(pilot, lambda: isinstance(app.screen, StimConsoleScreen))
    console = app.screen
    assert isinstance(console, StimConsoleScreen)
    assert await until(pilot, lambda: bool(console.query("#ms")))
    console.query_one("#ms", Input).value = "50"
    await press_now(pilot, "tab")  # leave the pad picker so the picked pad is used
    box = sim_box(app)
    for pad in pads:
        console.pad = pad
        ran = box_ran(box, pad, len(box.timeline))
        await press_now(pilot, "f5")
        assert await until(pilot, ran), console_text(console)
        assert await until(pilot, lambda: not box.stimulating())
    await press_now(pilot, "escape")
    assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))


def box_ran(box: SimulatedStimulator, pad: int, since: int) -> Callable[[], bool]:
    return lambda: any(pad in e.pads for e in box.timeline[since:])


def console_text(console: StimConsoleScreen) -> str:
    return "\n".join(str(w.render()) for w in console.query(Static) if w.display)


def whole_repaints(screen: Screen[Any], monkeypatch: pytest.MonkeyPatch) -> list[dict[str, bool]]:
    """Every repaint asked of the whole ``screen`` from now on (``refresh()`` without a
    region), by its flags: a test asks a change to redraw only its own widgets."""
    whole: list[dict[str, bool]] = []
    refresh = screen.refresh

    def counted(*regions, **flags):  # type: ignore[no-untyped-def]
        if not regions:
            whole.append(flags)
        return refresh(*regions, **flags)

    monkeypatch.setattr(screen, "refresh", counted)
    return whole


HELD_UP = "the session was held up"


def held_up(row: TrialRow) -> bool:
    """A row a loaded machine held up (the box ran the trial longer than planned, or the
    live loop read the touch late): ``valid=0``, the trial presented again at the phase's
    end. ``present_until_answerable`` lets these through and no other invalid row."""
    return not row.valid and HELD_UP in (row.invalid_reason or "")


def hold_up(monkeypatch: pytest.MonkeyPatch, *presentations: int, reason: str = "") -> None:
    """The session's ``presentations`` (1-based, each one the box ran as planned, counted
    over the test) judged as a loaded machine's held-up ones are (``reason``: another
    fault instead): what a quiet machine shows of a busy one's."""
    from psychotact.session import settle

    judge = settle.delivery_fault
    planned = 0

    def judged(d: Any) -> settle.Fault | None:
        nonlocal planned
        fault = judge(d)
        if fault is None:
            planned += 1
            if planned in presentations:
                return settle.Fault(reason or f"the box stimulated too long (a test's): {HELD_UP}")
        return fault

    monkeypatch.setattr(settle, "delivery_fault", judged)


async def present_until_answerable(
    pilot,
    screen: SessionScreen,
    attempts: int = 3,
    press: Callable[[Any, str], Awaitable[None]] = press_now,
) -> None:
    """Space, then the subject's turn. A trial a loaded machine held up (the box ran it
    longer than planned: its row invalid, "the session was held up", the trial presented
    again at the phase's end) is followed by another Space, up to ``attempts`` in all;
    any other invalid row fails the test. ``press``: how Space is typed (``Pilot.press``
    waits for the app to go idle afterwards; ``press_now`` does not)."""
    for _ in range(attempts):
        if await presented(pilot, screen, press):
            return
    raise AssertionError(f"{attempts} presentations in a row were held up")


async def presented(
    pilot, screen: SessionScreen, press: Callable[[Any, str], Awaitable[None]] = press_now
) -> bool:
    """One Space, until the trial it presents has ended: True when it is the subject's
    turn, False when a loaded machine held the trial up (its row says so, the next trial
    is ready); any other invalid row fails the test.

    The Space is counted from once the keys before it were handled (an answer typed just
    before has its row), and judged once it was handled itself (in familiarization it
    first writes the answered trial's row, valid, from the subject's turn)."""
    runner = screen.runner
    assert runner is not None
    assert await handled(pilot)
    rows = len(runner.rows)
    await press(pilot, "space")
    assert await handled(pilot)

    def ended() -> bool:
        return runner.stage == Stage.RESPONDING or any(not r.valid for r in runner.rows[rows:])

    assert await until(pilot, ended), (
        runner.stage,
        runner.rows[-1].invalid_reason if runner.rows else None,
    )
    invalid = [r for r in runner.rows[rows:] if not r.valid]
    if not invalid and runner.stage == Stage.RESPONDING:
        return True
    assert len(invalid) == 1 and held_up(invalid[0]), [r.invalid_reason for r in invalid]
    assert await until(pilot, lambda: runner.stage == Stage.READY), runner.stage
    return False


def not_held_up(rows: Iterable[TrialRow]) -> list[TrialRow]:
    """``rows`` but those a loaded machine held up (see ``held_up``)."""
    return [r for r in rows if not held_up(r)]
