"""At 100x30, the smallest supported terminal, every screen shows its content whole:
the results table's last column, footer keys that do not run into each other, the
dashboard's key line wrapped between items, and "STOPPED" in the header after F12."""

from __future__ import annotations

import itertools
from pathlib import Path

from textual.app import App
from textual.widgets import DataTable
from textual.widgets._footer import FooterKey  # not exported by textual.widgets

from psychotact.analysis.synthetic import generate_study
from psychotact.config import Settings
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import PhaseId
from psychotact.model.subject import Subject
from psychotact.tui.app import PsychotactApp
from psychotact.tui.destinations import DESTINATIONS
from psychotact.tui.screens.live import LiveScreen
from psychotact.tui.screens.results import ResultsScreen
from tests.tui.app_steps import shown_keys
from tests.waiting import until, workers_ended

SMALL = (100, 30)


def screen_lines(app: App) -> list[str]:
    """The text on the terminal, line by line, as the user sees it."""
    return [strip.text for strip in app.screen._compositor.render_strips()]


def keys_apart(app: App) -> bool:
    """The footer's shown keys are whole, inside the terminal, with a blank column between."""
    keys = sorted(
        (k for k in app.screen.query(FooterKey) if k.display and k.region),
        key=lambda k: k.region.x,
    )
    width = app.size.width
    if not keys or any(k.region.x < 0 or k.region.right > width for k in keys):
        return False
    return all(b.region.x > a.region.right for a, b in itertools.pairwise(keys))


async def _settle(app: PsychotactApp, pilot) -> None:
    assert await workers_ended(pilot)


async def test_the_results_table_and_footer_are_whole_at_100x30(data_dir: Path) -> None:
    generate_study(data_dir, 3, tasks=["FD", "PD"], seed=7)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=SMALL) as pilot:
        await pilot.press("a")
        assert isinstance(app.screen, ResultsScreen)
        await _settle(app, pilot)
        summary = app.screen.query_one("#summary", DataTable)
        assert summary.row_count == 2
        assert summary.virtual_size.width <= summary.scrollable_content_region.width
        lines = screen_lines(app)
        header = next(line for line in lines if "task" in line and "trials" in line)
        assert header.rstrip().endswith("bits"), header  # the last column's header is shown
        fd = next(line for line in lines if " FD " in line and "±" in line)
        bits = f"{app.screen.analysis.summary.iloc[0]['info_corrected_bits']:.2f}"
        assert fd.rstrip().endswith(bits), fd
        text = "\n".join(lines)
        assert "answered class)" in text and "subjects)" in text  # titles wrap, whole
        footer = lines[-1]
        assert "? Help" in footer and footer.rstrip().endswith("f12 STOP stim"), footer
        # x, which the README's first ten minutes name, was left out of a footer with room
        assert "x Leave out" in footer and "f1 more keys" not in footer, footer
        assert await until(pilot, lambda: keys_apart(app))

        # The wide terminal keeps the long headers.
        await pilot.resize_terminal(160, 50)
        await _settle(app, pilot)
        assert await until(pilot, lambda: "info bits" in "\n".join(screen_lines(app)))


async def test_no_two_footer_keys_touch_on_any_screen(data_dir: Path) -> None:
    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    app.selected_subject = "P1"
    async with app.run_test(size=SMALL) as pilot:
        for dest in [None, *DESTINATIONS]:
            if dest is not None:
                app.open_destination(dest)
            assert await until(pilot, lambda: keys_apart(app)), dest
            if dest is not None:
                app.pop_screen()


async def test_keys_that_do_not_fit_are_left_out_whole(data_dir: Path) -> None:
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(60, 30)) as pilot:
        await pilot.press("a")
        assert isinstance(app.screen, ResultsScreen)
        await _settle(app, pilot)
        assert await until(pilot, lambda: keys_apart(app))
        shown = [k for k in app.screen.query(FooterKey) if k.display]
        assert 1 < len(shown) < len(app.screen.query(FooterKey))  # some, not all, left out
        assert screen_lines(app)[-1].rstrip().endswith("f12 STOP stim")
        await pilot.resize_terminal(160, 50)  # room again: every key is back
        assert await until(
            pilot,
            lambda: all(k.display != k.has_class("-more") for k in app.screen.query(FooterKey)),
        )  # and no "f1 more keys"


async def test_the_dashboard_key_line_wraps_between_items_at_100x30(data_dir: Path) -> None:
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=SMALL) as pilot:
        await pilot.pause()
        lines = screen_lines(app)
        for dest in DESTINATIONS:
            item = f"{dest.key} {dest.title}"
            assert any(item in line for line in lines), (item, lines[:5])


async def test_the_header_says_stopped_whole_at_100x30(data_dir: Path) -> None:
    app = PsychotactApp(Settings(data_dir=data_dir, stimulator="sim://"))
    async with app.run_test(size=SMALL) as pilot:
        assert await until(pilot, lambda: app.stimulator is not None)
        await pilot.press("f12")
        assert await until(pilot, lambda: "STOPPED" in app.sub_title)
        assert await until(pilot, lambda: "STOPPED" in screen_lines(app)[0])
        assert "…" not in screen_lines(app)[0], screen_lines(app)[0]
        assert "emergency stop (F12)" in app.stimulator_label  # the reason, for the body


def _footer(app: App) -> str:
    return screen_lines(app)[-1]


async def test_at_100x30_the_mapping_editor_shows_every_key(data_dir: Path) -> None:
    """Issue 31, item 3: its footer ran into the stop key ("k Cathode rf12 STOP stim"), so
    D, Redo and Escape never showed. The editing keys are on a line of their own."""
    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    app.selected_subject = "P1"
    async with app.run_test(size=SMALL) as pilot:
        await pilot.press("m")
        assert await until(pilot, lambda: keys_apart(app))
        footer = _footer(app)
        for item in ("s Save", "u Undo", "r Redo", "esc Back", "f12 STOP stim"):
            assert item in footer, footer
        assert "more keys" not in footer
        text = "\n".join(screen_lines(app))
        for item in ("+ Add pad", "x Clear", "w Swap", "a Anode", "n Unconnected", "k Cathode"):
            assert item in text, text
        assert "D Default mapping" in text


async def test_at_80x24_a_footer_that_leaves_keys_out_says_so(data_dir: Path) -> None:
    """Issue 31, item 3: at 80x24 keys went missing from the footer with nothing to say so;
    now the row ends with "f1 more keys", and F1 lists them all."""
    from textual.widgets import HelpPanel

    from tests.calibration.small_subject import make_subject

    make_subject(data_dir)
    app = PsychotactApp(Settings(data_dir=data_dir, stimulator="sim://?heartbeat_s=0"))
    async with app.run_test(size=(80, 24)) as pilot:
        # calibration: the most keys of any screen (the console's now fit in 80 columns)
        await pilot.press("c")
        assert await until(pilot, lambda: "f1 more keys" in _footer(app)), _footer(app)
        assert await until(pilot, lambda: keys_apart(app))
        # the screen's own last keys go first; the way back and the help stay
        assert "f Save" not in _footer(app)
        for item in ("esc Back", "? Help"):
            assert item in _footer(app), _footer(app)
        await pilot.press("f1")
        assert await until(pilot, lambda: bool(app.screen.query(HelpPanel)))
        await pilot.press("f1")
        assert await until(pilot, lambda: not app.screen.query(HelpPanel))
        await pilot.resize_terminal(160, 45)  # room for every key: no hint
        assert await until(pilot, lambda: "f Save" in _footer(app)), _footer(app)
        assert "more keys" not in _footer(app)


async def test_at_80x24_the_dashboard_names_the_task_columns_it_cuts_off(
    data_dir: Path, repo_root: Path
) -> None:
    """Issue 31, item 3: at 80x24 the dashboard hid PD, SpD and HD with no hint."""
    from psychotact.model.protocol import TaskId
    from tests.tui.test_dashboard import _session, _with_calibration

    store = SubjectStore(data_dir)
    store.create(Subject(id="P1"))
    _with_calibration(store, "P1", repo_root)
    for task in TaskId:  # "01 unfinished 100%" in every cell
        _session(store, "P1", 1, task, [1, 1], "running")
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(80, 24)) as pilot:

        def status() -> str:
            return str(app.screen.query_one("#status").render())

        assert await until(pilot, lambda: "→ PD, SpD, HD: move there to see" in status()), status()
        await pilot.press("right", "right", "right", "right", "right")  # to HD
        assert await until(pilot, lambda: "← Subject, Next step" in status()), status()
        await pilot.resize_terminal(240, 45)  # room for every column
        assert await until(pilot, lambda: "move there" not in status()), status()


async def test_the_session_screen_in_familiarization_fits_100x30(data_dir: Path) -> None:
    """Issue 31 item 3: the familiarization view took the subject view's 18 lines, so the
    session screen scrolled at 100x30 and the forearm's last rows ran off the bottom."""
    from psychotact.model.protocol import PhaseId
    from tests.tui.session_app import new_subject, session_app

    app = session_app(new_subject("P1"), 50, task="FD", phases=(PhaseId.FAMILIARIZATION,), reps=1)
    async with app.run_test(size=SMALL) as pilot:
        screen = app.screen
        assert await until(pilot, lambda: getattr(screen, "deliverer", None) is not None)
        await pilot.press("enter")
        view = screen.query_one("#familiarization-view")
        assert await until(pilot, lambda: view.display and view.region.height > 0)
        assert screen.virtual_size.height <= screen.size.height  # nothing to scroll to
        assert "61  62  63  64" in "\n".join(screen_lines(app))  # the forearm's last row
        # after F12 the status line says STOPPED and the rearm key: it wrapped, and scrolled
        await pilot.press("f12")
        assert await until(pilot, lambda: "STOPPED, a rearms" in "\n".join(screen_lines(app)))
        assert screen.virtual_size.height <= screen.size.height


def _live_app(data_dir: Path, settings: Settings) -> PsychotactApp:
    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(settings)
    app.selected_subject = "P1"
    return app


async def _live_screen(pilot, app: PsychotactApp) -> LiveScreen:
    """The live view opened from the dashboard, its stimulator claimed."""
    await pilot.press("l")
    assert await until(pilot, lambda: isinstance(app.screen, LiveScreen))
    screen = app.screen
    assert isinstance(screen, LiveScreen)
    assert await until(pilot, lambda: screen.stim is not None)
    return screen


async def test_the_live_view_s_footer_shows_every_key_at_100x30(data_dir: Path) -> None:
    """Issue 31 item 3: the live view's footer left Coding, Record and Back out at 100x30
    ("f1 more keys"): its labels are short enough now for every key to show."""
    app = _live_app(data_dir, Settings(data_dir=data_dir))
    async with app.run_test(size=SMALL) as pilot:
        await _live_screen(pilot, app)
        every = {"f", "b", "n", "e", "c", "r", "escape", "f12"}
        assert await until(pilot, lambda: every <= shown_keys(app) and keys_apart(app))
        assert "f1" not in shown_keys(app), shown_keys(app)  # no key left out


async def test_the_live_view_s_e_skin_line_breaks_between_its_parts_at_100x30(
    data_dir: Path,
) -> None:
    """Issue 31's tmux walk (and the 100x30 pictures): the e-skin's status line broke
    inside a part, "...  |  loop" above "latency p50 0.40 ms  p99 1.20 ms"."""
    import dataclasses

    app = _live_app(data_dir, Settings(data_dir=data_dir, stimulator="sim://?heartbeat_s=0"))
    async with app.run_test(size=SMALL) as pilot:
        screen = await _live_screen(pilot, app)
        shown = dataclasses.replace(
            screen.live.status(),
            phase="detect",
            frames=12000,
            dropped=0,
            corrupt=0,
            latency_p50_ms=0.4,
            latency_p99_ms=1.2,
            error=None,
        )
        screen.live.status = lambda: shown  # the line's parts, not the moment's numbers

        def whole() -> bool:
            lines = screen_lines(app)
            return any(line.strip().startswith("loop latency p50 0.40 ms") for line in lines)

        assert await until(pilot, whole), "\n".join(screen_lines(app))
        assert not any(line.rstrip().endswith("|  loop") for line in screen_lines(app))


def _footer_keys(app: App) -> list[str]:
    """The labels of the footer's shown keys, and of a key line (the mapping editor's)."""
    from psychotact.tui.widgets.key_line import KeyLine

    keys = [f"{k.key_display} {k.description}" for k in app.screen.query(FooterKey) if k.display]
    return keys + [str(w.render()) for w in app.screen.query(KeyLine)]


async def test_footer_keys_take_the_columns_every_terminal_gives_them(data_dir: Path) -> None:
    """Issue 31: the footers that showed ⏎ or ⌫ (session, console, mapping editor) lost
    the last two characters of "f12 STOP stim" in tmux, which draws those symbols two
    columns wide where Rich counts one. Every footer key is written in ASCII now."""
    from tests.tui.session_app import new_subject, session_app

    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir, stimulator="sim://?heartbeat_s=0"))
    app.selected_subject = "P1"
    async with app.run_test(size=SMALL) as pilot:
        for dest in [None, *DESTINATIONS]:
            if dest is not None:
                app.open_destination(dest)
            assert await until(pilot, lambda: keys_apart(app)), dest
            keys = _footer_keys(app)
            assert all(k.isascii() for k in keys), (dest, keys)
            if dest is not None:
                app.pop_screen()

    app = session_app(new_subject("P2"), 50, phases=(PhaseId.SUPERVISED,), reps=1)
    async with app.run_test(size=SMALL) as pilot:
        screen = app.screen
        assert await until(pilot, lambda: getattr(screen, "deliverer", None) is not None)
        await pilot.press("enter")  # the introduction: Enter and Backspace are on the footer
        assert await until(pilot, lambda: {"enter", "backspace"} <= _shown_keys(app))
        assert all(k.isascii() for k in _footer_keys(app)), _footer_keys(app)
        assert _footer(app).rstrip().endswith("f12 STOP stim"), _footer(app)


def _shown_keys(app: App) -> set[str]:
    return {k.key for k in app.screen.query(FooterKey) if k.display}


async def test_the_header_says_what_the_stimulator_does_whole_at_80_columns(
    data_dir: Path,
) -> None:
    """Issue 31 item 3: the header cut "STIMULATING 1…" (at 100 columns with 8 pads) and
    "NOT CONNECTED (port in use: … is ope…" at 80: what the box does now comes first."""
    app = PsychotactApp(Settings(data_dir=data_dir, stimulator="sim://?heartbeat_s=0"))
    async with app.run_test(size=(80, 24)) as pilot:
        assert await until(pilot, lambda: app.stimulator is not None)
        stim = app.stimulator
        assert stim is not None
        stim.set_active(dict.fromkeys(range(1, 17), 0.5))
        assert await until(pilot, lambda: "STIMULATING 16 pads" in screen_lines(app)[0]), (
            screen_lines(app)[0],
            stim.state.stop_reason,
        )
        stim.set_active({})
        await pilot.press("f12")
        assert await until(pilot, lambda: "stimulator STOPPED" in screen_lines(app)[0])
    app = PsychotactApp(Settings(data_dir=data_dir, stimulator="/dev/no-such-stimulator"))
    async with app.run_test(size=(80, 24)) as pilot:
        assert await until(pilot, lambda: "NOT CONNECTED" in app.sub_title)
        assert await until(pilot, lambda: "stimulator NOT CONNECTED" in screen_lines(app)[0]), (
            screen_lines(app)[0]
        )


async def test_the_live_view_at_100x30_keeps_its_lines_and_its_keys_after_f12(
    data_dir: Path,
) -> None:
    """Issue 31: the live view's info line (subject, coding, stimulator, note) wrapped at
    100 columns, onto more lines as pads went on, and after F12 the rearm key pushed
    `c Coding`, Record and Back behind "f1 more keys"."""
    app = _live_app(data_dir, Settings(data_dir=data_dir, stimulator="sim://?heartbeat_s=0"))
    async with app.run_test(size=SMALL) as pilot:
        screen = await _live_screen(pilot, app)

        def lines_in_place() -> bool:
            lines = screen_lines(app)
            return (
                lines[1].startswith(" sub-P1  |  coding ")
                and lines[2].startswith(" stimulator sim://")
                and lines[4].startswith(" Hand: ")
            )

        assert await until(pilot, lines_in_place), screen_lines(app)[:5]
        stim = screen.stim
        assert stim is not None
        stim.set_active(dict.fromkeys(range(1, 31), 0.5))  # a long stimulator line
        assert await until(pilot, lambda: "30 pads acknowledged" in screen_lines(app)[2])
        assert lines_in_place(), screen_lines(app)[:5]
        await pilot.press("f12")
        assert await until(pilot, lambda: "a" in _shown_keys(app))
        assert await until(pilot, lambda: "STOPPED" in screen_lines(app)[3])  # the note
        assert lines_in_place(), screen_lines(app)[:5]
        assert "f1" not in _shown_keys(app), _footer(app)  # no key left out
        assert {"a", "f", "c", "r", "escape"} <= _shown_keys(app), _footer(app)
        assert keys_apart(app)


async def test_at_80x24_the_mapping_editor_fits_without_scrolling(data_dir: Path) -> None:
    """Issue 31 item 3: at 80x24 the editor needed ~28 lines (a 15-line map panel, a
    3-line legend, the issue list) and scrolled: the issues and the editing keys ran off
    the bottom. Both maps, the legend, the keys and every issue of the default mapping
    show at once, with nothing to scroll to."""
    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    app.selected_subject = "P1"
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("m")
        assert await until(pilot, lambda: keys_apart(app))
        screen = app.screen
        for view, last_row in (("hand", "63   64"), ("forearm", "59  60,63 61,64   62")):
            if view == "forearm":
                await pilot.press("tab")
                assert await until(pilot, lambda: screen.focused is screen.query_one("#forearm"))
            assert await until(pilot, lambda: screen.virtual_size.height <= screen.size.height)
            text = "\n".join(screen_lines(app))
            assert last_row in text, text  # the map's last row
            for item in ("+ Add pad", "x Clear", "w Swap", "a Anode", "n Unconnected"):
                assert item in text, text
            for item in ("k Cathode", "D Default mapping", "underlined", "unconnected"):
                assert item in text, text
            assert "0 error(s), 2 warning(s)" in text, text
            assert "pad 62 is shared by sensors 60, 63" in text, text
            assert "pad 63 is shared by sensors 61, 64" in text, text
            for item in ("s Save", "u Undo", "esc Back", "f12 STOP stim"):
                assert item in _footer(app), _footer(app)


async def test_after_f12_the_session_footer_keeps_back_and_help_at_100x30(data_dir: Path) -> None:
    """Issue 31, found in tmux: after F12 the session's footer shows "a REARM" first and
    cut keys from the end of its row, so "esc Back / abort" and "? Help" went behind
    "f1 more keys". The screen's own keys go first; the way back and the help stay."""
    from tests.tui.session_app import new_subject, session_app

    app = session_app(new_subject("P1"), 50, task="FD", phases=(PhaseId.SUPERVISED,), reps=1)
    async with app.run_test(size=SMALL) as pilot:
        screen = app.screen
        assert await until(pilot, lambda: getattr(screen, "deliverer", None) is not None)
        await pilot.press("enter")
        await pilot.press("f12")
        assert await until(pilot, lambda: "a REARM" in _footer(app) and keys_apart(app))
        footer = _footer(app)
        for item in ("a REARM", "esc Back / abort", "? Help", "f1 more keys", "f12 STOP stim"):
            assert item in footer, footer


async def test_at_80x24_the_session_starts_at_its_top_line_after_the_set_up_form(
    data_dir: Path,
) -> None:
    """Issue 31 (found walking the tour at 80x24): the set-up form, taller than the screen,
    scrolled it down to its buttons, and the session kept that offset: its task, phase and
    trial lines stayed above the top."""
    from psychotact.config import load_settings
    from psychotact.tui.screens.session import SessionScreen
    from tests.tui.session_app import new_subject

    new_subject("P1")
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("t")
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        screen.query_one("#setup-amplitude").value = "1.2"
        screen.query_one("#setup-start").focus()  # the buttons are below the 24th line
        assert await until(pilot, lambda: screen.scroll_y > 0)
        await pilot.press("enter")
        assert await until(pilot, lambda: screen.runner is not None and not screen.query("#setup"))
        await pilot.pause()
        assert screen.scroll_y == 0
