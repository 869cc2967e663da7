"""The results screen: table, confusion grids and per-subject rows from the data folder;
task and subject choice; export of the report and of a BIDS dataset."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from textual.widgets import DataTable, SelectionList, Static

from psychotact.analysis.synthetic import generate_study
from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.results import ResultsScreen, cell_colour, confusion_table
from tests.waiting import workers_ended


def _rows(app: PsychotactApp, table_id: str) -> list[list[str]]:
    table = app.screen.query_one(table_id, DataTable)
    return [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]


async def _settle(app: PsychotactApp, pilot) -> None:
    assert await workers_ended(pilot)


async def test_results_screen_shows_and_exports(data_dir: Path) -> None:
    generate_study(data_dir, 3, tasks=["FD", "PD"], seed=7)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("a")
        assert isinstance(app.screen, ResultsScreen)
        await _settle(app, pilot)
        summary = _rows(app, "#summary")
        assert [r[0] for r in summary] == ["FD", "PD"]
        assert summary[0][1] == "3" and "±" in summary[0][4]
        per_subject = _rows(app, "#subjects-table")
        assert [r[1] for r in per_subject[:3]] == ["sub-S001", "sub-S002", "sub-S003"]
        console = Console(width=120, record=True)
        console.print(confusion_table(app.screen.analysis, "FD"))
        grid = console.export_text()
        n_fd = int(app.screen.analysis.confusion["FD"].sum())
        assert f"FD, {n_fd} trials" in grid and "thumb" in grid and "palm" in grid

        # untick FD: only PD is left; untick subject S001: two subjects
        tasks = app.screen.query_one("#tasks", SelectionList)
        tasks.deselect("FD")
        subjects = app.screen.query_one("#subjects", SelectionList)
        subjects.deselect("S001")
        await _settle(app, pilot)
        assert [r[0] for r in _rows(app, "#summary")] == ["PD"]
        assert _rows(app, "#summary")[0][1] == "2"
        assert {r[1] for r in _rows(app, "#subjects-table")} == {"sub-S002", "sub-S003"}

        # p cycles the scored phase (validation -> supervised -> familiarization)
        validation_acc = _rows(app, "#summary")[0][4]
        await pilot.press("p")
        await _settle(app, pilot)
        assert app.screen.analysis.phase == "supervised"
        assert "supervised phase" in str(app.screen.query_one("#table-title").render())
        assert _rows(app, "#summary")[0][4] != validation_acc
        await pilot.press("p", "p")
        await _settle(app, pilot)
        assert app.screen.analysis.phase == "validation"
        await pilot.press("v")
        await _settle(app, pilot)
        assert app.screen.analysis.valid_only is False
        await pilot.press("v")
        await _settle(app, pilot)

        await pilot.press("e")
        await _settle(app, pilot)
        out = data_dir / "exports" / "analysis"
        assert (out / "summary.tsv").read_text().splitlines()[1].startswith("PD\tlatched\t2\t")
        assert (out / "confusion_PD.png").exists()
        await pilot.press("b")
        await _settle(app, pilot)
        assert (data_dir / "exports" / "bids" / "dataset_description.json").exists()
        # the exports inside the data folder are not read back as trial logs
        await pilot.press("f5")
        await _settle(app, pilot)
        assert len(app.screen.study.files) == 6


async def test_results_screen_with_no_logs_says_so(data_dir: Path) -> None:
    data_dir.mkdir(parents=True)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("a")
        await _settle(app, pilot)
        status = str(app.screen.query_one("#results-status", Static).render())
        assert "no trial logs here" in status
        assert _rows(app, "#summary") == []
        await pilot.press("e")
        await pilot.pause()


def test_cell_colour_runs_dark_to_light() -> None:
    assert cell_colour(0.0) == "#00204d"
    assert cell_colour(1.0) == "#ffea46"
    assert cell_colour(0.5) == "#7c7b78"


async def test_warnings_open_and_an_export_says_it_runs(data_dir: Path, monkeypatch) -> None:
    """Item 11: "(+4 more)" could not be opened; an export showed nothing for seconds."""
    import threading

    from psychotact.analysis import report
    from psychotact.tui.screens.results import ProblemsScreen
    from tests.waiting import until

    release = threading.Event()
    real = report.write_outputs

    def slow(*args, **kwargs):
        release.wait(30)
        return real(*args, **kwargs)

    monkeypatch.setattr(report, "write_outputs", slow)

    generate_study(data_dir, 2, tasks=["FD"], seed=3)  # four tasks without logs: warnings
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("a")
        await _settle(app, pilot)
        screen = app.screen
        status = str(screen.query_one("#results-status", Static).render())
        assert "more: w lists them" in status
        await pilot.press("w")
        assert isinstance(app.screen, ProblemsScreen)
        listed = str(app.screen.query_one("#problems", Static).render())
        assert listed.count("⚠") == len(screen.issues) > 1
        await pilot.press("escape")
        assert app.screen is screen
        await pilot.press("e")  # at once, before the export is done: it says it runs
        status = lambda: str(screen.query_one("#results-status").render())  # noqa: E731
        assert await until(pilot, lambda: "exporting the report" in status())
        assert await until(pilot, lambda: " 1 s" in status())  # and for how long
        release.set()
        await _settle(app, pilot)
        assert "wrote" in str(screen.query_one("#results-status").render())


async def test_a_bids_export_says_its_size_and_writes_the_lab_s_metadata(data_dir: Path) -> None:
    """Issue 31 item 8: a BIDS export of a few rehearsals was 364 MB and nothing said so;
    `export bids` says it now, the results screen's b said "BIDS: 6 log(s) of 3
    subject(s) to ..." only, and wrote none of the settings' [bids] metadata."""
    import json

    from psychotact.config import BidsSettings

    generate_study(data_dir, 3, tasks=["FD", "PD"], seed=7)
    lab = BidsSettings(license="CC-BY-4.0", authors=["A. Researcher"])
    app = PsychotactApp(Settings(data_dir=data_dir, bids=lab))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("a")
        await _settle(app, pilot)
        await pilot.press("b")
        await _settle(app, pilot)
        await pilot.pause()
        said = str(app.screen.query_one("#results-status", Static).render())
        out = data_dir / "exports" / "bids"
        description = json.loads((out / "dataset_description.json").read_text())
        assert said.startswith(
            f"BIDS: wrote 6 trial log(s) of 3 subject(s) and 0 calibration(s) to {out}: "
        )
        assert said.rstrip().endswith("kB") or said.rstrip().endswith("MB"), said
        assert description["License"] == "CC-BY-4.0" and description["Authors"] == ["A. Researcher"]
