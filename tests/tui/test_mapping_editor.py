from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from textual.pilot import Pilot

from psychotact.config import Settings
from psychotact.files.lock import SubjectBusy, acquire_subject_lock, subject_lock
from psychotact.files.mappings import load_mapping
from psychotact.files.subjects import SubjectStore
from psychotact.model.subject import Subject
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.mapping_editor import MappingEditorScreen
from psychotact.tui.widgets.mapping_views import ForearmView, HandView
from tests.tui.snapshot_app import SnapshotApp
from tests.waiting import until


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
        assert "1 error(s)" in issues and "unconnected: channel 47 goes to anode A1" in issues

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
        assert editor.mapping.forearm.pad(cursor).role.value == "unconnected"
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
        assert "sensor 1 -> pad 34; sensor 2 -> pad 33 (u undoes)" in text("#selection")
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


async def test_the_anodes_are_electrodes_of_their_own(app: PsychotactApp) -> None:
    """Drawn apart from the matrices; `a` moves a pad's channel to a new anode electrode,
    `k` gives it back to the pad."""
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        forearm = editor.query_one(ForearmView)
        drawn = str(forearm.render())
        assert "anodes" in drawn and "A1 ch47" in drawn and "A2 ch48" in drawn
        assert forearm.cell_text(47) == forearm.cell_text(48) == "·"
        await pilot.press("tab")
        forearm.cursor = 48
        await pilot.press("left")

        def selection() -> str:
            return str(editor.query_one("#selection").render())

        want = "pad 47 (D1 r3 c2, unconnected: channel 47 goes to anode A1"
        assert await until(pilot, lambda: want in selection()), selection()
        forearm.cursor = 32
        await pilot.press("a")
        assert editor.mapping.forearm.anodes == (32, 47, 48)
        assert editor.mapping.forearm.pad(32).role.value == "unconnected"
        assert "A3 ch32" in str(forearm.render())
        issues = str(editor.query_one("#issues").render())
        assert "sensors.46" in issues and "anode A3" in issues  # sensor 46 drove pad 32
        await pilot.press("k")
        assert editor.mapping.forearm.anodes == (47, 48) and editor.mapping.errors() == []


async def test_at_100_columns_the_footer_shows_save(app: PsychotactApp) -> None:
    """Leftover defect: the stop key docked at the right covered `s Save`."""
    from textual.widgets._footer import FooterKey

    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.press("m")
        await pilot.pause()
        keys = {k.key: k for k in app.screen.query(FooterKey)}
        save, stop = keys["s"].region, keys["f12"].region
        assert save.width > 0 and save.right <= stop.x, (save, stop)


async def test_the_editor_is_read_only_while_another_process_holds_the_subject(
    app: PsychotactApp,
) -> None:
    path = app.store.mapping_path("P1")
    before = path.read_text()
    with subject_lock(app.store.folder("P1"), command="psychotact session --subject P1"):
        async with app.run_test(size=(170, 50)) as pilot:
            await pilot.press("m")
            editor = app.screen
            assert isinstance(editor, MappingEditorScreen)
            target = str(editor.query_one("#target").render())
            assert target.startswith("read-only: sub-P1 is in use by pid") and "\n" not in target
            assert "psychotact session --subject P1" in target
            await pilot.press("x", "s")
            await pilot.pause()
            assert editor.mapping.unmapped == () and not editor.history.dirty
            assert path.read_text() == before
    app = PsychotactApp(app.settings)
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        assert isinstance(app.screen, MappingEditorScreen)
        with pytest.raises(SubjectBusy):  # the editor holds it now
            acquire_subject_lock(app.store.folder("P1")).release()
        await pilot.press("escape")
        assert not isinstance(app.screen, MappingEditorScreen)
        await pilot.pause()
        acquire_subject_lock(app.store.folder("P1")).release()  # released on leaving


def test_map_edit_is_refused_in_one_line_while_the_subject_is_held(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from psychotact.cli import main

    data = tmp_path / "data"
    SubjectStore(data).create(Subject(id="P2"))
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(data))
    with subject_lock(SubjectStore(data).folder("P2"), command="psychotact calibrate"):
        code = main(["map", "edit", "--subject", "P2"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "sub-P2 is in use by pid" in err


async def test_an_old_mapping_file_opens_with_its_note(app: PsychotactApp) -> None:
    path = app.store.mapping_path("P1")
    path.write_text("schema_version = 1\n[forearm]\nanodes = [47, 48]\n[sensors]\n1 = [33]\n")
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        await pilot.pause()
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        assert editor.mapping.forearm.anodes == (47, 48)
        notes = [n.message for n in app._notifications]
        assert any("schema 1 lists pad(s) 47, 48 as anodes" in n for n in notes), notes


async def test_at_128_columns_both_maps_fit_with_the_anodes_drawn_apart(
    app: PsychotactApp,
) -> None:
    """The anode column between the dorsal matrices must not push D2 off a 128-column
    terminal (the narrowest that shows both maps)."""
    async with app.run_test(size=(128, 40)) as pilot:
        await pilot.press("m")
        await pilot.pause()
        editor = app.screen
        assert not editor.has_class("-narrow")
        for view in (editor.query_one(HandView), editor.query_one(ForearmView)):
            assert view.region.width > 0 and view.parent.region.right <= 128, view.parent.region


async def test_every_change_says_what_it_did(app: PsychotactApp) -> None:
    """Issue 31, item 4: k on an anode's matrix position deleted that anode without a
    word (u brought it back; the sibling a explained itself); x, n, u and r said nothing."""
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        forearm = editor.query_one(ForearmView)

        async def said(*keys: str) -> str:
            await pilot.press(*keys)
            await pilot.pause()
            return str(editor.query_one("#selection").render()).splitlines()[-1]

        assert await said("x") == "sensor 1 -> no pad (unmapped) (u undoes)"
        assert await said("u") == "undone: sensor 1 -> pad 33 (r redoes)"
        assert await said("r") == "redone: sensor 1 -> no pad (unmapped)"
        assert await said("right", "w", "right", "w") == (
            "sensor 2 -> pad 35; sensor 3 -> pad 34 (u undoes)"
        )
        await pilot.press("tab")
        forearm.cursor = 47  # anode A1's channel
        assert await said("k") == (
            "anode electrode A1 (channel 47) removed; pad 47 unconnected -> cathode (u undoes)"
        )
        assert await said("n") == "pad 47 cathode -> unconnected (u undoes)"
        forearm.cursor = 14
        assert await said("a") == (
            "channel 14 -> anode electrode A1; pad 14 cathode -> unconnected (u undoes)"
        )
        assert (await said("D")).endswith("more change(s) (u undoes)")
        assert await said("u", "u", "u", "u", "u", "u", "u", "u") == "nothing to undo"


async def _free_pad_14(pilot, editor: MappingEditorScreen) -> None:
    """Clear the sensors driving pad 14 (x on the hand), then the forearm's cursor on it."""
    hand, forearm = editor.query_one(HandView), editor.query_one(ForearmView)
    for s in editor.mapping.sensors_of(14):
        hand.cursor = s
        await pilot.press("x")
    await pilot.press("tab")
    forearm.cursor = 14
    await pilot.pause()
    assert forearm.has_focus and editor.mapping.sensors_of(14) == ()


async def test_the_anode_list_is_in_name_order(app: PsychotactApp) -> None:
    """Issue 31, item 4: after a on pad 14 the list read A3 ch14 above A1 ch47 (by channel);
    the order holds through a save and a reload."""
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        await _free_pad_14(pilot, editor)
        forearm = editor.query_one(ForearmView)
        await pilot.press("a")
        names = [a.name for a in editor.mapping.forearm.anode_electrodes]
        assert names == ["A1", "A2", "A3"]
        drawn = str(forearm.render())
        assert drawn.index("A1 ch47") < drawn.index("A2 ch48") < drawn.index("A3 ch14"), drawn
        await pilot.press("s")
        await pilot.pause()
    saved = load_mapping(app.store.mapping_path("P1"))
    assert [(a.name, a.channel) for a in saved.forearm.anode_electrodes] == [
        ("A1", 47),
        ("A2", 48),
        ("A3", 14),
    ]


async def test_an_edited_mapping_saves_no_stale_counts(app: PsychotactApp) -> None:
    """Issue 31, item 4: the saved description kept "62 channels to pads, 2 to anode
    electrodes" after edits; counts are the mapping's, said from it, never kept as words."""
    import tomllib

    path = app.store.mapping_path("P1")
    old = "Topographic one-to-one mapping after the thesis, chapter 5."
    path.write_text(  # as psychotact wrote it up to now
        path.read_text().replace(old, old[:-1] + " (62 channels to pads, 2 to anode electrodes).")
    )
    async with app.run_test(size=(170, 50)) as pilot:
        await pilot.press("m")
        editor = app.screen
        assert isinstance(editor, MappingEditorScreen)
        await _free_pad_14(pilot, editor)
        await pilot.press("a", "s")  # 61 channels to pads, 3 anode electrodes
        assert not editor.history.dirty
        await pilot.pause()
    assert tomllib.loads(path.read_text())["description"] == old


def _map_edit_beside_a_busy_port(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    then: Callable[[Pilot, PsychotactApp], Awaitable[None]],
) -> list[str]:
    """`map edit --subject P2` with the settings' stimulator port in use by another
    program; ``then`` once the editor is shown and the stimulators are settled. Returns
    the URLs the app tried to open."""
    import asyncio

    import psychotact.stim.shared as shared
    import psychotact.tui.app as tui_app
    from psychotact.cli import main

    data = tmp_path / "data"
    SubjectStore(data).create(Subject(id="P2"))
    config = tmp_path / "settings.toml"
    config.write_text('stimulator = "/dev/psychotact-port-in-use"\n')
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(data))
    monkeypatch.setenv("PSYCHOTACT_CONFIG", str(config))
    opened: list[str] = []

    def port_in_use(url: str, *args: object, **kw: object) -> None:
        opened.append(url)
        raise shared.PsychotactError(f"port in use: {url} is open in another program")

    monkeypatch.setattr(shared, "open_stimulator", port_in_use)

    def run_app(app: PsychotactApp) -> int:
        async def go() -> int:
            async with app.run_test(size=(100, 30)) as pilot:
                assert await until(pilot, lambda: isinstance(app.screen, MappingEditorScreen))
                assert await until(pilot, lambda: app.stimulators._ready.is_set())
                await pilot.pause()
                await then(pilot, app)
                await pilot.press("escape")
            return app.return_code or 0

        try:
            return asyncio.run(go())
        finally:
            app.stop_everything("app exit")

    monkeypatch.setattr(tui_app, "run_app", run_app)
    assert main(["map", "edit", "--subject", "P2"]) == 0
    return opened


def test_map_edit_opens_no_stimulator_and_its_header_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31 item 4: `map edit` next to an app on the same port showed a red
    "NOT CONNECTED (port in use ...)": the editor needs no stimulator, and opens none."""
    seen: dict[str, object] = {}

    async def look(pilot: Pilot, app: PsychotactApp) -> None:
        seen["header"] = app.sub_title
        seen["colour"] = app.stimulator_condition

    opened = _map_edit_beside_a_busy_port(tmp_path, monkeypatch, look)
    assert opened == []  # the port is left to the app that drives pads
    assert seen["header"] == "stimulator not opened · the mapping editor drives no pads"
    assert seen["colour"] == "unused"  # not the red of a box that is down


def test_f12_in_map_edit_speaks_of_no_screen_that_stimulates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31's walk: F12 in `map edit` said "a rearms on a screen that stimulates",
    and that app has none: it opens no stimulator (its header says why)."""
    said: list[str] = []

    async def stop(pilot: Pilot, app: PsychotactApp) -> None:
        await pilot.press("f12")
        assert await until(pilot, lambda: bool(app._notifications))
        said.extend(str(n.message) for n in app._notifications)

    _map_edit_beside_a_busy_port(tmp_path, monkeypatch, stop)
    stopped = (
        "Stimulation stopped: this app opens no stimulator (the mapping editor drives no pads)"
    )
    assert stopped in said, said
    assert not any("screen that stimulates" in line for line in said), said
