import json
import shutil
from pathlib import Path

import pytest
from textual.widgets import DataTable

from psychotact.cli import main
from psychotact.config import Settings
from psychotact.dashboard import subject_status
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import TaskId
from psychotact.session.paths import SessionPaths
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.home import HomeScreen
from psychotact.tui.screens.mapping_editor import MappingEditorScreen


def _cells(app: PsychotactApp) -> list[list[str]]:
    table = app.screen.query_one(DataTable)
    return [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]


async def test_dashboard_shows_subjects_created_by_the_cli(data_dir: Path) -> None:
    assert main(["subject", "new", "S1"]) == 0
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        assert isinstance(app.screen, HomeScreen)
        rows = _cells(app)
        assert rows[0][0] == "sub-S1"
        assert rows[0][3] == "none"  # no calibration yet
        assert "calibrate" in rows[0][1]
        # a subject created by the CLI while the app runs shows up on refresh
        assert main(["subject", "new", "S2"]) == 0
        await pilot.press("f5")
        assert [r[0] for r in _cells(app)] == ["sub-S1", "sub-S2"]


async def test_new_subject_from_the_dashboard(data_dir: Path) -> None:
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("N")
        await pilot.press(*"bad-id", "enter")
        assert "letters and digits" in str(app.screen.query_one("#new-error").render())
        for _ in range(6):
            await pilot.press("backspace")
        await pilot.press(*"P7", "enter")
        await pilot.pause()
        assert isinstance(app.screen, HomeScreen)
        assert SubjectStore(data_dir).exists("P7")
        assert _cells(app)[0][0] == "sub-P7"


async def test_the_command_palette_offers_new_subject_on_the_dashboard(data_dir: Path) -> None:
    """The README: Ctrl+P lists every action by name; N was not among them."""
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.pause()
        commands = {c.title: c for c in app.get_system_commands(app.screen)}
        assert "New subject" in commands
        commands["New subject"].callback()
        await pilot.pause()
        assert type(app.screen).__name__ == "NewSubjectScreen"


async def test_mapping_errors_show_and_next_step_opens_the_editor(data_dir: Path) -> None:
    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    path = store.mapping_path("S1")
    path.write_text(path.read_text().replace("1 = [\n    33,\n]", "1 = [\n    47,\n]"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        row = _cells(app)[0]
        assert row[2].startswith("error") and "mapping" in row[1]
        await pilot.press("enter")
        assert isinstance(app.screen, MappingEditorScreen)


def test_unfinished_session_is_offered_for_resume(data_dir: Path) -> None:
    assert main(["subject", "new", "S1"]) == 0
    store = SubjectStore(data_dir)
    private = store.folder("S1") / "ses-01" / "psychotact"
    private.mkdir(parents=True)
    schedule = {
        "task": "FD",
        "seed": 1,
        "repetitions": 1,
        "phases": [
            {
                "phase": "validation",
                "order": "blocked",
                "no_immediate_repeats": False,
                "stimuli": ["thumb", "index", "middle", "ring", "little", "palm"],
            }
        ],
    }
    (private / "task-FD_schedule.json").write_text(json.dumps(schedule))
    # left before its first stimulus: nothing to resume (defect 4)
    status = subject_status(store, "S1").tasks[TaskId.FD]
    assert status.resumable is None and "unfinished" not in status.summary
    assert subject_status(store, "S1").to_do(TaskId.FD)[:2] == ("calibrate", "calibration")
    journal = SessionPaths(store.folder("S1"), "S1", 1, TaskId.FD).journal
    journal.parent.mkdir(parents=True, exist_ok=True)
    journal.write_text(json.dumps({"event": "deliver", "trial": 1}) + "\n")
    status = subject_status(store, "S1").tasks[TaskId.FD]
    assert status.resumable == 1 and "unfinished" in status.summary


def test_dashboard_reads_the_calibration_age_from_its_name(data_dir: Path, repo_root: Path) -> None:
    assert main(["subject", "new", "S1"]) == 0
    store = SubjectStore(data_dir)
    demo_cals = sorted((repo_root / "subjects" / "sub-demo" / "calibration").glob("*.toml"))
    if not demo_cals:
        pytest.fail("the demo subject ships a calibration")
    target = store.folder("S1") / "calibration"
    target.mkdir()
    shutil.copy(demo_cals[-1], target / demo_cals[-1].name)
    status = subject_status(store, "S1")
    assert status.calibration is not None and status.calibration_count == 1
    assert status.calibration_day != "?" and status.calibration_age.endswith(" ago")
    assert status.to_do()[:2] == ("run FD", "session")


async def test_keys_from_the_settings_file_move_a_screen(data_dir: Path, tmp_path: Path) -> None:
    from psychotact.config import load_settings

    assert main(["subject", "new", "S1"]) == 0
    cfg = tmp_path / "keys.toml"
    cfg.write_text('[keys]\nmapping = "e"\nresults = "q"\n')
    app = PsychotactApp(load_settings(cfg))
    async with app.run_test(size=(160, 40)) as pilot:
        assert "fix" not in _cells(app)[0][1]
        await pilot.press("m")  # no longer the editor's key
        assert isinstance(app.screen, HomeScreen)
        await pilot.press("e")
        assert isinstance(app.screen, MappingEditorScreen)
        await pilot.press("escape")
        home = app.screen
        assert isinstance(home, HomeScreen)
        # "q" stays Quit: the results keep their default key, and the next step says so
        assert [d.key for d in home.destinations if d.name == "results"] == ["a"]
        assert "(c)" in _cells(app)[0][1]  # calibrate (c): the demo-less subject needs one


def _with_calibration(store: SubjectStore, subject: str, repo_root: Path) -> None:
    demo = sorted((repo_root / "subjects" / "sub-demo" / "calibration").glob("*.toml"))[-1]
    target = store.folder(subject) / "calibration"
    target.mkdir(exist_ok=True)
    shutil.copy(demo, target / demo.name)


async def test_a_session_left_before_its_first_stimulus_leaves_no_unfinished_row(
    data_dir: Path, repo_root: Path
) -> None:
    """Defect 4: the dashboard kept saying "ses-01 unfinished / resume FD ses-01"."""
    from tests.waiting import until

    assert main(["subject", "new", "S1"]) == 0
    _with_calibration(SubjectStore(data_dir), "S1", repo_root)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        assert _cells(app)[0][1] == "run FD (t)"
        await pilot.press("t")
        await pilot.click("#setup-start")
        screen = app.screen
        assert await until(pilot, lambda: screen.prepared is not None)  # on a worker
        assert screen.prepared.paths.schedule.exists()
        await pilot.press("escape")  # nothing presented: the session goes again
        assert isinstance(app.screen, HomeScreen)
        assert await until(pilot, lambda: not screen.prepared.paths.schedule.exists())
        assert await until(pilot, lambda: _cells(app)[0][4] == "-")
        assert _cells(app)[0][1] == "run FD (t)"


async def test_the_dashboard_follows_the_data_folder_while_shown(data_dir: Path) -> None:
    from tests.waiting import until

    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        assert _cells(app) == []
        assert main(["subject", "new", "S2"]) == 0  # the CLI, while the app runs: no F5
        assert await until(pilot, lambda: [r[0] for r in _cells(app)] == ["sub-S2"])


async def test_row_and_panel_give_the_same_next_step(data_dir: Path, repo_root: Path) -> None:
    """Defect 4: the row said "run SiD (t)" while the panel said "see results (a)"."""
    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    _with_calibration(store, "S1", repo_root)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        home = app.screen
        for task in ("FD", "SiD", "HD"):
            table = home.query_one(DataTable)
            table.cursor_coordinate = table.cursor_coordinate._replace(
                column=home._columns.index(task)
            )
            await pilot.pause()
            step = _cells(app)[0][1]
            assert step == f"run {task} (t)"
            assert f"next: {step}" in str(home.query_one("#detail").render())


def test_calibration_today_is_the_local_calendar_day(
    data_dir: Path, repo_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Defect 6: yesterday 16:55 showed as "today" at 06:16."""
    import time
    from datetime import UTC, datetime

    monkeypatch.setenv("TZ", "Europe/Ljubljana")
    time.tzset()
    try:
        assert main(["subject", "new", "S1"]) == 0
        store = SubjectStore(data_dir)
        _with_calibration(store, "S1", repo_root)  # 2026-12-14 16:55 UTC, 17:55 local
        next_morning = datetime(2026, 12, 15, 5, 16, tzinfo=UTC)  # 06:16 local
        status = subject_status(store, "S1", now=next_morning)
        assert status.calibration_summary == "yesterday"
        assert "2026-12-14 17:55, 12 h ago" in status.calibration_detail
        same_evening = datetime(2026, 12, 14, 22, 0, tzinfo=UTC)  # 23:00 local
        assert subject_status(store, "S1", now=same_evening).calibration_summary == "today"
        later = datetime(2026, 12, 18, 8, 0, tzinfo=UTC)
        assert subject_status(store, "S1", now=later).calibration_summary == "4 days ago"
    finally:
        monkeypatch.undo()
        time.tzset()


async def test_the_panel_says_what_the_mapping_warnings_are_and_where(data_dir: Path) -> None:
    """It said "mapping: ok, 2 warning(s)" and nothing more: which, and where to see them?"""
    assert main(["subject", "new", "S1"]) == 0  # the default mapping: pads 62, 63 shared
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:  # the smallest dashboard
        await pilot.pause()
        lines = str(app.screen.query_one("#detail").render()).splitlines()
        note = "mapping: ok, 2 warnings: pads 62 and 63 are each driven by two sensors"
        assert f"{note} (m: Mapping editor)" in lines  # one line: nothing wrapped
        await pilot.press("m")
        assert isinstance(app.screen, MappingEditorScreen)  # where they are listed


def test_the_mapping_warnings_in_words(data_dir: Path) -> None:
    from psychotact.dashboard import warnings_in_words

    assert main(["subject", "new", "S1"]) == 0
    default = SubjectStore(data_dir).mapping("S1")
    assert default.shared_pads == {62: (60, 63), 63: (61, 64)}
    assert warnings_in_words(default) == (
        "2 warnings: pads 62 and 63 are each driven by two sensors"
    )
    one = default.assign(63, 63)  # pad 62 now has sensor 60 alone, pad 63 three
    assert warnings_in_words(one) == (
        "1 warning: pad 63 is driven by three sensors (61, 63 and 64)"
    )
    mixed = default.add_pad(1, 62)  # pad 62 by three sensors, pad 63 by two
    assert warnings_in_words(mixed) == (
        "2 warnings: pads 62 and 63 are each driven by more than one sensor"
    )
    unmapped = default.clear(5)  # other kinds (and pad 5 idle): the first one's gist
    assert warnings_in_words(unmapped) == "4 warnings: 1 sensor(s) drive no pad, and 3 more"


def test_an_old_calibration_says_its_age_once(data_dir: Path, repo_root: Path) -> None:
    """It said "7 days ago, 2026-12-14 16:55, 7 days ago (1 on file)"."""
    from datetime import UTC, datetime

    assert main(["subject", "new", "S1"]) == 0
    store = SubjectStore(data_dir)
    _with_calibration(store, "S1", repo_root)  # 2026-12-14 16:55 UTC
    detail = subject_status(store, "S1", now=datetime(2026, 12, 21, 17, 0, tzinfo=UTC))
    assert detail.calibration_detail.count("days ago") == 1
    assert detail.calibration_detail.startswith("7 days ago, 2026-12-1")
    assert detail.calibration_detail.endswith(" (1 on file)")


async def test_the_next_step_column_widens_for_a_longer_step(
    data_dir: Path, repo_root: Path
) -> None:
    """At 100x30 the row said "run SpD (t" once the cursor moved from FD to SpD."""
    assert main(["subject", "new", "S1"]) == 0
    _with_calibration(SubjectStore(data_dir), "S1", repo_root)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:
        home = app.screen
        table = home.query_one(DataTable)
        assert _cells(app)[0][1] == "run FD (t)"
        await pilot.press("right", "right", "right")  # FD -> SpD
        await pilot.pause()
        assert _cells(app)[0][1] == "run SpD (t)"
        column = table.ordered_columns[home._columns.index("Next step")]
        assert column.get_render_width(table) - 2 * table.cell_padding >= len("run SpD (t)")


def _partial_calibration(
    store: SubjectStore, subject: str, repo_root: Path, keep: set[int]
) -> None:
    """The demo's calibration with only ``keep`` usable (the others skipped), saved new."""
    from psychotact.calibration.store import load, save_new

    demo = sorted((repo_root / "subjects" / "sub-demo" / "calibration").glob("*.toml"))[-1]
    cal = load(demo)
    pads = [
        p
        if p.pad in keep
        else p.model_copy(update={"status": "skipped", "threshold_ma": None, "working_ma": None})
        for p in cal.pads
    ]
    save_new(store.folder(subject), cal.model_copy(update={"subject": subject, "pads": pads}))


async def test_a_partial_calibration_says_how_many_pads_and_to_finish_it(
    data_dir: Path, repo_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 24, item 4: after a 1-of-61 calibration the dashboard said "calibration: today"
    and "next: run FD". Now "1 of 62 pads", and "finish calibration" for a task that needs
    the others; the same in ``subject list``."""
    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    _partial_calibration(store, "S1", repo_root, keep={1})
    status = subject_status(store, "S1")
    assert status.calibration_summary == "today, 1 of 62 pads"
    assert status.calibration_detail.endswith("(1 on file), 1 of 62 pads")
    for task in TaskId:
        assert status.to_do(task)[:2] == ("finish calibration", "calibration")
    assert status.to_do()[:2] == ("finish calibration", "calibration")
    capsys.readouterr()
    assert main(["subject", "list"]) == 0
    line = capsys.readouterr().out.splitlines()[1]
    assert "1 of 62 pads; next: finish calibration" in line, line
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.pause()
        row = _cells(app)[0]
        assert row[1] == "finish calibration (c)" and "today, 1 of 62 pads" in row
        panel = str(app.screen.query_one("#detail").render())
        assert "1 of 62 pads" in panel and "next: finish calibration (c)" in panel, panel
    async with PsychotactApp(Settings(data_dir=data_dir)).run_test(size=(100, 30)) as pilot:
        await pilot.pause()  # the narrow dashboard: the panel says it
        panel = str(pilot.app.screen.query_one("#detail").render())
        assert "1 of 62 pads" in panel and "next: finish calibration (c)" in panel, panel


def test_pads_no_task_needs_leave_the_next_step_alone(data_dir: Path, repo_root: Path) -> None:
    """A pad no class of a task plans does not hold that task up; the count still shows."""
    from psychotact.files.protocols import protocol_for
    from psychotact.session.plan import expected_pads

    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    mapping = store.mapping("S1")
    planned = {
        t: set().union(*(expected_pads(c, mapping) for c in protocol_for(t).classes))
        for t in TaskId
    }
    spare = next(p for p in mapping.forearm.cathodes if p not in planned[TaskId.SiD])
    _partial_calibration(store, "S1", repo_root, keep=set(mapping.forearm.cathodes) - {spare})
    status = subject_status(store, "S1")
    assert status.calibration_summary == "today, 61 of 62 pads"
    assert status.to_do(TaskId.SiD)[:2] == ("run SiD", "session")
    assert status.to_do(TaskId.FD)[:2] == ("finish calibration", "calibration")


async def test_the_dashboard_under_another_screen_leaves_the_data_folder_alone(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Textual counts the screen right under the top one as current: the dashboard under
    a session read every subject's files on the UI thread each second the folder changed
    (a session's files change all the time). It refreshes when it is shown again."""
    from tests.waiting import until

    assert main(["subject", "new", "S1"]) == 0
    watched: list[int] = []
    refreshed: list[int] = []
    real_watch, real_refresh = HomeScreen._watch, HomeScreen.action_refresh

    def watch(self: HomeScreen) -> None:
        watched.append(1)
        real_watch(self)

    def refresh(self: HomeScreen) -> None:
        refreshed.append(1)
        real_refresh(self)

    monkeypatch.setattr(HomeScreen, "_watch", watch)  # before the app: its timer calls it
    monkeypatch.setattr(HomeScreen, "action_refresh", refresh)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 40)) as pilot:
        assert isinstance(app.screen, HomeScreen)
        await pilot.press("o")  # the settings screen, over the dashboard
        assert not isinstance(app.screen, HomeScreen)
        refreshed.clear()
        seen = len(watched)
        for name in ("S2", "S3"):
            assert main(["subject", "new", name]) == 0  # the folder changes under it
            assert await until(pilot, lambda n=seen: len(watched) >= n + 2)  # two looks
            seen = len(watched)
        assert refreshed == []
        await pilot.press("escape")
        assert await until(pilot, lambda: [r[0] for r in _cells(app)][-1:] == ["sub-S3"])


def _session(
    store: SubjectStore, subject: str, number: int, task: TaskId, correct: list[int], status: str
) -> SessionPaths:
    """A session of ``task`` on disk: a validation-only schedule, its scored rows and its
    sidecar's status; an unfinished one ("running") has a delivery in its journal."""
    paths = SessionPaths(store.folder(subject), subject, number, task)
    paths.private.mkdir(parents=True, exist_ok=True)
    paths.tsv.parent.mkdir(parents=True, exist_ok=True)
    phase = {"phase": "validation", "order": "blocked", "no_immediate_repeats": False}
    schedule = {"task": task.value, "seed": 1, "repetitions": 1, "phases": [phase]}
    phase["stimuli"] = ["a"] * (len(correct) + (status != "complete"))
    paths.schedule.write_text(json.dumps(schedule))
    rows = "".join(f"validation\t1\t{c}\n" for c in correct)
    paths.tsv.write_text("phase\tvalid\tcorrect\n" + rows)
    paths.sidecar.write_text(json.dumps({"psychotact": {"Status": status}}))
    paths.journal.write_text(json.dumps({"event": "deliver", "trial": 1}) + "\n")
    return paths


async def test_a_done_task_hands_the_next_step_on_to_the_tasks_left(
    data_dir: Path, repo_root: Path
) -> None:
    """Issue 31, item 7: on a finished FD a subject with four tasks left read "see
    results". The step names the task it is for; Enter takes it there."""
    from psychotact.tui.screens.session import SessionScreen

    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    _with_calibration(store, "S1", repo_root)
    _session(store, "S1", 1, TaskId.FD, [1, 1, 0, 1, 1, 1], "complete")
    status = subject_status(store, "S1")
    assert status.to_do(TaskId.FD) == ("run SiD", "session", TaskId.SiD)
    assert status.to_do(TaskId.PD) == ("run PD", "session", TaskId.PD)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        home = app.screen
        assert _cells(app)[0][home._columns.index("FD")] == "01 done 83%"
        assert _cells(app)[0][1] == "run SiD (t)"
        assert "next: run SiD (t) (Enter)" in str(home.query_one("#detail").render())
        await pilot.press("enter")
        assert isinstance(app.screen, SessionScreen)
        assert app.selected_task is TaskId.SiD
        title = str(app.screen.query_one("#setup-title").render())
        assert title.startswith("New session ") and " of SiD for sub-S1" in title, title
        await pilot.press("escape")
        assert isinstance(app.screen, HomeScreen)
        table = home.query_one(DataTable)
        assert home._task_at(table.cursor_coordinate.column) is TaskId.SiD
    for task in TaskId:
        if task is not TaskId.FD:
            _session(store, "S1", 2, task, [1] * 6, "complete")
    assert subject_status(store, "S1").to_do(TaskId.FD)[:2] == ("see results", "results")


async def test_a_cell_says_the_state_and_accuracy_of_one_session(
    data_dir: Path, repo_root: Path
) -> None:
    """Issue 31, item 7: "01 unfinished 13%", the 13 % being ses-02's. The cell, the panel
    and the next step are all of the session to resume."""
    store = SubjectStore(data_dir)
    assert main(["subject", "new", "S1"]) == 0
    _with_calibration(store, "S1", repo_root)
    _session(store, "S1", 1, TaskId.FD, [1, 1], "running")  # 2 of 2 right so far
    _session(store, "S1", 2, TaskId.FD, [1, 0, 0, 0, 0, 0, 0, 0], "complete")  # 13 %
    fd = subject_status(store, "S1").tasks[TaskId.FD]
    assert fd.summary == "01 unfinished 100%"
    assert (fd.session, fd.resumable, fd.validation_accuracy) == (1, 1, 1.0)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        home = app.screen
        assert _cells(app)[0][home._columns.index("FD")] == "01 unfinished 100%"
        assert _cells(app)[0][1] == "resume FD ses-01 (t)"
        panel = str(home.query_one("#detail").render())
        assert "ses-01: phases done: none   validation accuracy: 100.0 % of 2" in panel, panel


def test_days_ago_are_counted_one_way(
    data_dir: Path, repo_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31, item 7: one calibration read "10 days ago" on the dashboard and "9 days
    ago" in ``subject list`` (calendar days there, 24 h periods here)."""
    import time
    from datetime import UTC, datetime

    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    try:
        assert main(["subject", "new", "S1"]) == 0
        store = SubjectStore(data_dir)
        _with_calibration(store, "S1", repo_root)  # 2026-12-14 16:55 UTC
        status = subject_status(store, "S1", now=datetime(2026, 12, 24, 9, 0, tzinfo=UTC))
        assert status.calibration_summary == "10 days ago"  # the dashboard's cell
        assert status.calibration_age == "2026-12-14 16:55, 10 days ago"  # subject list's
        assert status.calibration_detail == "10 days ago, 2026-12-14 16:55 (1 on file)"
    finally:
        monkeypatch.undo()
        time.tzset()


async def test_a_column_narrows_again_when_its_cells_do(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31 item 3: the FD column kept the width of the widest cell it ever held."""
    from psychotact.dashboard import TaskStatus
    from psychotact.model.subject import Subject

    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:
        home = app.screen
        assert isinstance(home, HomeScreen)
        table = home.query_one(DataTable)

        def fd_width() -> int:
            return table.ordered_columns[home._columns.index("FD")].get_render_width(table)

        await pilot.pause()
        narrow = fd_width()
        monkeypatch.setattr(TaskStatus, "summary", property(lambda self: "01 unfinished 13% x"))
        home.action_refresh()
        await pilot.pause()
        assert fd_width() > narrow
        monkeypatch.setattr(TaskStatus, "summary", property(lambda self: "-"))
        home.action_refresh()
        await pilot.pause()
        assert fd_width() == narrow


async def test_each_column_is_as_wide_as_its_cells_without_waiting_for_the_table(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31's walk: once, back from a finished session, the dashboard's cells were cut
    to their column labels' widths ("sub-dem  resume FD  01") until a key moved the
    cursor. DataTable measures new rows on its own next idle; the refresh gives each
    column its width itself, so the cells are whole in the first frame after it."""
    from psychotact.dashboard import TaskStatus
    from psychotact.model.subject import Subject

    SubjectStore(data_dir).create(Subject(id="P1"))
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30)) as pilot:
        home = app.screen
        assert isinstance(home, HomeScreen)
        table = home.query_one(DataTable)
        await pilot.pause()
        monkeypatch.setattr(TaskStatus, "summary", property(lambda self: "01 unfinished 13%"))
        home.action_refresh()  # looked at before the table has had an idle of its own
        for name, column in zip(home._columns, table.ordered_columns, strict=True):
            cells = [str(c) for c in table.get_column(column.key)]
            needed = max(len(name), *map(len, cells))
            assert column.get_render_width(table) == needed + 2 * table.cell_padding, (
                name,
                cells,
            )
        await pilot.pause()
        assert "01 unfinished 13%" in " ".join(
            strip.text for strip in home._compositor.render_strips()
        )
