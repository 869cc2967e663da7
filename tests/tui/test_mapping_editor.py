from pathlib import Path

import pytest

from psychotact.config import Settings
from psychotact.files.mappings import load_mapping
from psychotact.files.subjects import SubjectStore
from psychotact.model.subject import Subject
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.mapping_editor import MappingEditorScreen
from psychotact.tui.widgets.mapping_views import ForearmView, HandView
from tests.tui.snapshot_app import SnapshotApp


@pytest.fixture
def app(tmp_path: Path) -> PsychotactApp:
    data = tmp_path / "data"
    SubjectStore(data).create(Subject(id="P1"))
    return PsychotactApp(Settings(data_dir=data))


async def test_assign_anode_error_undo_save_reload(app: PsychotactApp) -> None:
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        hand = editor.query_one(HandView)
        forearm = editor.query_one(ForearmView)
        assert hand.has_focus and hand.cursor == 1

        await pilot.press("enter")  # pick sensor 1: the forearm takes focus at its pad
        assert editor.picked_sensor == 1
        assert forearm.has_focus and forearm.cursor == 33
        await pilot.press("right", "enter")  # assign sensor 1 -> pad 34
        assert editor.mapping.pads_of(1) == (34,)
        assert editor.history.dirty

        await pilot.press("down", "down", "down", "right")
        assert forearm.cursor == 47  # an anode pad
        await pilot.press("enter")
        assert editor.mapping.pads_of(1) == (47,)
        issues = str(editor.query_one("#issues").render())
        assert "1 error(s)" in issues and "anode" in issues

        await pilot.press("u")
        assert editor.mapping.pads_of(1) == (34,)
        assert editor.mapping.errors() == []

        await pilot.press("s")
        await pilot.pause()
        path = app.store.mapping_path("P1")
        assert load_mapping(path).pads_of(1) == (34,)
        assert (path.parent / "mapping.toml.bak").exists()
        assert not editor.history.dirty


async def test_save_is_refused_while_there_are_errors(app: PsychotactApp) -> None:
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        path = app.store.mapping_path("P1")
        before = path.read_text()
        await pilot.press("enter", "down", "down", "down", "right", "right", "enter")
        assert editor.mapping.errors()
        await pilot.press("s")
        await pilot.pause()
        assert path.read_text() == before
        assert editor.history.dirty


async def test_pad_roles_clear_and_swap(app: PsychotactApp) -> None:
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        await pilot.press("x")  # clear sensor 1
        assert 1 in editor.mapping.unmapped
        await pilot.press("right", "w", "right", "w")  # swap sensors 2 and 3
        assert editor.mapping.pads_of(2) == (35,) and editor.mapping.pads_of(3) == (34,)
        await pilot.press("tab")
        forearm = editor.query_one(ForearmView)
        assert forearm.has_focus
        cursor = forearm.cursor
        await pilot.press("n")
        assert editor.mapping.forearm.pad(cursor).role.value == "unused"
        await pilot.press("k")
        assert editor.mapping.forearm.pad(cursor).role.value == "cathode"
        await pilot.press("D")
        assert editor.mapping.unmapped == ()


async def test_escape_with_unsaved_changes_asks_first(app: PsychotactApp) -> None:
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m", "x", "escape")
        assert isinstance(app.screen, MappingEditorScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, MappingEditorScreen)


async def test_clicking_a_sensor_then_a_pad_assigns(app: PsychotactApp) -> None:
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        hand = editor.query_one(HandView)
        forearm = editor.query_one(ForearmView)
        sensor_cell = hand._by_key[15]
        pad_cell = forearm._by_key[20]
        # +1: the widget's horizontal padding
        await pilot.click(HandView, offset=(sensor_cell.x + 1 + 1, sensor_cell.y))
        assert editor.picked_sensor == 15
        await pilot.click(ForearmView, offset=(pad_cell.x + 1 + 1, pad_cell.y))
        assert editor.mapping.pads_of(15) == (20,)


def test_editor_snapshot(snap_compare, tmp_path: Path) -> None:
    data = tmp_path / "data"
    SubjectStore(data).create(Subject(id="P1"))
    app = SnapshotApp(Settings(data_dir=data))

    async def open_editor(pilot) -> None:
        await pilot.press("m", "right", "enter")
        await pilot.pause()

    assert snap_compare(app, terminal_size=(170, 50), run_before=open_editor)


async def test_narrow_terminal_shows_one_map_and_tab_switches(app: PsychotactApp) -> None:
    """Defect 7: at 100 columns the V2 and D2 blocks were cut in half."""
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.press("m")
        editor = app.screen
        hand, forearm = editor.query_one(HandView), editor.query_one(ForearmView)
        assert editor.has_class("-narrow")
        assert hand.has_focus and hand.region.width > 0 and forearm.region.width == 0
        await pilot.press("tab")
        await pilot.pause()
        assert forearm.has_focus and forearm.region.right <= 100 and hand.region.width == 0
        await pilot.press("tab")
        await pilot.pause()
        assert hand.has_focus
        await pilot.press("enter")  # picking a sensor brings the forearm
        await pilot.pause()
        assert forearm.has_focus and editor.picked_sensor == 1


async def test_saved_swap_and_idle_cathode_are_said_on_screen(app: PsychotactApp) -> None:
    """Item 12: a 'saved' line, a swap confirmation, no stale pick, a cathode with no sensor."""
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen

        def text(sel: str) -> str:
            return str(editor.query_one(sel).render())

        await pilot.press("enter")  # pick sensor 1
        assert "picked sensor 1" in text("#selection")
        await pilot.press("tab")  # back to the hand
        await pilot.press("w", "right", "w")  # swap sensors 1 and 2
        await pilot.pause()
        assert "swapped: sensor 1 now drives pad 34, sensor 2 pad 33" in text("#selection")
        assert "picked sensor" not in text("#selection")
        await pilot.press("x")  # clear sensor 2: its pad 33 has no sensor now
        await pilot.pause()
        assert "cathode pad(s) 33 have no sensor" in text("#issues")
        await pilot.press("s")
        await pilot.pause()
        assert "saved to" in text("#issues") and "mapping.toml" in text("#issues")


async def test_map_edit_escape_returns_to_the_shell(data_dir: Path) -> None:
    from psychotact.cli import main
    from psychotact.config import load_settings

    assert main(["subject", "new", "P2"]) == 0
    store = SubjectStore(data_dir)
    screen = MappingEditorScreen(path=store.mapping_path("P2"), subject="P2")
    screen.standalone = True
    app = PsychotactApp(load_settings(), start=lambda a: screen)
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("escape")
        await pilot.pause()
        assert app.return_code is not None or not app.is_running
