"""Results: the study table, confusion matrices and per-subject accuracies, live from the
data folder's trial logs; export the report or a BIDS dataset from here."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rich.columns import Columns
from rich.markup import escape
from rich.table import Table
from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.screen import ModalScreen
from textual.widgets import DataTable, Input, Label, Select, SelectionList, Static
from textual.widgets.selection_list import Selection

from psychotact.model.protocol import PHASE_ORDER, TaskId
from psychotact.tui.base import AppScreen
from psychotact.tui.widgets.footer import StopFooter
from psychotact.tui.widgets.header import AppHeader

if TYPE_CHECKING:
    from textual.timer import Timer

    from psychotact.analysis.loading import Study
    from psychotact.analysis.tables import Analysis
    from psychotact.tui.base import BaseApp

# cividis at 0, .25, .5, .75, 1: ordered in colour and in grey, safe for colour-blind eyes.
CIVIDIS = (
    (0x00, 0x20, 0x4D),
    (0x41, 0x4D, 0x6B),
    (0x7C, 0x7B, 0x78),
    (0xBC, 0xAF, 0x6F),
    (0xFF, 0xEA, 0x46),
)


def cell_colour(value: float) -> str:
    """Background colour of a confusion cell (0 dark blue .. 1 yellow)."""
    x = min(1.0, max(0.0, value)) * (len(CIVIDIS) - 1)
    i = min(int(x), len(CIVIDIS) - 2)
    f = x - i
    rgb = [round(a + (b - a) * f) for a, b in zip(CIVIDIS[i], CIVIDIS[i + 1], strict=True)]
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def confusion_table(analysis: Analysis, task: str) -> Table:
    frame = analysis.confusion_frame(task, normalised=True)
    counts = analysis.confusion[task]
    table = Table(
        title=f"{task}, {int(counts.sum())} trials",
        title_justify="left",
        show_edge=False,
        pad_edge=False,
        padding=(0, 0),
    )
    table.add_column("", style="bold", no_wrap=True)
    for cid in frame.columns[1:]:
        table.add_column(cid, justify="center", min_width=6)
    for _, row in frame.iterrows():
        cells: list[Text] = []
        for v in row.iloc[1:]:
            if math.isnan(v):
                cells.append(Text(" n/a ", style="italic"))
            else:
                ink = "black" if v > 0.55 else "white"
                cells.append(Text(f" {v:.2f} ", style=f"{ink} on {cell_colour(v)}"))
        table.add_row(row["stimulus"], *cells)
    return table


def _pct(v: float) -> str:
    return "n/a" if math.isnan(v) else f"{100 * v:.1f}"


# Below this many columns the study table has short headers and tight "mean±SD" cells, so
# its last column is on screen at 100 columns (as the dashboard's WIDE does for its table).
WIDE = 130
SUMMARY_COLUMNS = (
    "task",
    "subjects",
    "trials",
    "chance %",
    "accuracy %",
    "balanced %",
    "near-miss %",
    "info bits",
)
SUMMARY_COLUMNS_NARROW = ("task", "subj", "trials", "chance", "acc %", "bal %", "near %", "bits")


class StudyLoaded(Message):
    def __init__(self, study: Study) -> None:
        super().__init__()
        self.study = study


class AnalysisReady(Message):
    def __init__(self, analysis: Analysis) -> None:
        super().__init__()
        self.analysis = analysis


class ExportDone(Message):
    def __init__(self, text: str, error: bool = False) -> None:
        super().__init__()
        self.text = text
        self.error = error


class ProblemsScreen(ModalScreen[None]):
    """Every warning about the trial logs and the analysis, one per line."""

    DEFAULT_CSS = """
    ProblemsScreen { align: center middle; }
    ProblemsScreen > VerticalScroll {
        width: 90%; height: 80%; border: thick $warning; background: $surface; padding: 0 1;
    }
    """
    BINDINGS = [Binding("escape,w,q", "dismiss", "Close")]

    def __init__(self, problems: list[str]) -> None:
        super().__init__()
        self.problems = problems

    def compose(self) -> ComposeResult:
        with VerticalScroll():
            yield Label(f"{len(self.problems)} warning(s)", classes="title")
            yield Static("\n".join(f"⚠ {escape(p)}" for p in self.problems), id="problems")
        yield StopFooter()


class LeaveOutScreen(ModalScreen[tuple[Path, str] | None]):
    """x on the results screen: a session and the reason it is left out (recorded by
    files/exclusion.py beside the session's files; nothing is deleted)."""

    DEFAULT_CSS = """
    LeaveOutScreen { align: center middle; }
    LeaveOutScreen > Vertical {
        width: 90; height: auto; border: thick $warning; background: $surface; padding: 1;
    }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, logs: list[Path]) -> None:
        super().__init__()
        self.logs = logs

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label("Leave a session out of the analysis (its files stay)", classes="title")
            yield Select(
                [(log.name.removesuffix("_beh.tsv"), log) for log in self.logs],
                allow_blank=False,
                id="leave-session",
            )
            yield Input(placeholder="the reason (recorded; Enter)", id="leave-reason")
            yield Static(id="leave-error", classes="error")
        yield StopFooter()

    def on_mount(self) -> None:
        self.query_one("#leave-reason", Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        reason = event.value.strip()
        if not reason:
            self.query_one("#leave-error", Static).update("give the reason")
            return
        log = self.query_one("#leave-session", Select).selection
        assert isinstance(log, Path)  # no blank: always one of the logs
        self.dismiss((log, reason))

    def action_cancel(self) -> None:
        self.dismiss(None)


class LeftOut(Message):
    def __init__(self, text: str, error: bool = False) -> None:
        super().__init__()
        self.text = text
        self.error = error


class ResultsScreen(AppScreen[None]):
    BINDINGS = [
        Binding("p", "cycle_phase", "Phase"),
        Binding("v", "toggle_valid", "Valid only"),
        # Short words: with the app's "? Help" and "f12 STOP stim" the row fits 100 columns.
        Binding("e", "export_report", "Report"),
        Binding("b", "export_bids", "BIDS"),
        Binding("w", "problems", "Warnings"),
        Binding("f5", "reload", "Reload"),
        Binding("x", "leave_out", "Leave out"),  # README step 3 names it: shown, it fits at 100
        Binding("escape", "app.pop_screen", "Back"),
    ]
    DEFAULT_CSS = """
    ResultsScreen #filters { width: 30; }
    ResultsScreen SelectionList { height: auto; max-height: 16; }
    ResultsScreen #summary { height: auto; max-height: 9; }
    ResultsScreen #subjects-table { height: auto; max-height: 14; }
    ResultsScreen #confusion { height: auto; }
    ResultsScreen #main { width: 1fr; }
    /* The titles wrap in a narrow terminal rather than lose their ends. */
    ResultsScreen #main > Label { width: 1fr; }
    """

    def __init__(self, app: BaseApp) -> None:
        super().__init__(app)
        self.study: Study | None = None
        self.analysis: Analysis | None = None
        self.phase = "validation"
        self.valid_only = True
        self.issues: list[str] = []
        self._export_timer: Timer | None = None
        self._export_note = ""
        self._wide: bool | None = None  # the study table's columns as they are now

    @property
    def data_dir(self) -> Path:
        return Path(self.papp.settings.data_dir)

    @property
    def export_dir(self) -> Path:
        return self.data_dir / "exports"

    def compose(self) -> ComposeResult:
        yield AppHeader()
        with Horizontal():
            with Vertical(id="filters", classes="panel"):
                yield Label("Tasks", classes="title")
                yield SelectionList[str](
                    *(Selection(t.value, t.value, True) for t in TaskId), id="tasks"
                )
                yield Label("Subjects", classes="title")
                yield SelectionList[str](id="subjects")
            with VerticalScroll(id="main"):
                yield Label(self._table_title(), id="table-title", classes="title")
                yield DataTable(id="summary", cursor_type="row", zebra_stripes=True)
                yield Label(
                    "Pooled confusion (rows: presented class, sum to 1; columns: answered class)",
                    classes="title",
                )
                yield Static(id="confusion")
                yield Label("Per subject", classes="title")
                yield DataTable(id="subjects-table", zebra_stripes=True)
        yield Static("loading trial logs…", id="results-status", classes="muted")
        yield StopFooter()

    def on_mount(self) -> None:
        self._set_summary_columns()
        self.query_one("#subjects-table", DataTable).add_columns(
            "task", "subject", "trials", "accuracy %", "95 % CI", "kappa", "p vs chance"
        )
        self.action_reload()

    def _is_wide(self) -> bool:
        width = self.app.size.width
        return width >= WIDE or width == 0

    def _set_summary_columns(self) -> None:
        """Long or short headers for the terminal's width (refilled when they change)."""
        wide = self._is_wide()
        if wide == self._wide:
            return
        self._wide = wide
        summary = self.query_one("#summary", DataTable)
        summary.clear(columns=True)
        summary.add_columns(*(SUMMARY_COLUMNS if wide else SUMMARY_COLUMNS_NARROW))
        if self.analysis is not None:
            self._fill_summary(self.analysis)

    def on_resize(self) -> None:
        self._set_summary_columns()

    def _table_title(self) -> str:
        trials = "valid trials" if self.valid_only else "all trials"
        return f"Study table ({self.phase} phase, {trials}; mean ± SD across subjects)"

    def action_cycle_phase(self) -> None:
        order = [p.value for p in PHASE_ORDER]
        self.phase = order[(order.index(self.phase) - 1) % len(order)]
        self._rescore()

    def action_toggle_valid(self) -> None:
        self.valid_only = not self.valid_only
        self._rescore()

    def _rescore(self) -> None:
        self.query_one("#table-title", Label).update(self._table_title())
        if self.study is not None:
            self._reanalyse()

    def _status(self, text: str) -> None:
        self.query_one("#results-status", Static).update(text)

    def action_reload(self) -> None:
        self._status(escape(f"loading trial logs from {self.data_dir} …"))
        self._load()

    @work(thread=True, exclusive=True, group="load", exit_on_error=False)
    def _load(self) -> None:
        from psychotact.analysis.loading import load_study

        self.post_message(StudyLoaded(load_study([self.data_dir])))

    def on_study_loaded(self, message: StudyLoaded) -> None:
        self.study = message.study
        subjects = self.query_one("#subjects", SelectionList)
        subjects.clear_options()
        names = (
            sorted(self.study.trials["subject"].astype(str).unique())
            if len(self.study.trials)
            else []
        )
        subjects.add_options([Selection(f"sub-{s}", s, True) for s in names])
        self._reanalyse()

    def on_selection_list_selected_changed(self, _: SelectionList.SelectedChanged) -> None:
        if self.study is not None:
            self._reanalyse()

    def _reanalyse(self) -> None:
        assert self.study is not None
        tasks = list(self.query_one("#tasks", SelectionList).selected)
        subjects = list(self.query_one("#subjects", SelectionList).selected)
        self._analyse(self.study, tasks, subjects, self.phase, self.valid_only)

    @work(thread=True, exclusive=True, group="analyse", exit_on_error=False)
    def _analyse(
        self, study: Study, tasks: list[str], subjects: list[str], phase: str, valid_only: bool
    ) -> None:
        from psychotact.analysis.tables import analyze

        # No task ticked: nothing to score (tasks=None would mean every task).
        result = analyze(
            study.trials,
            tasks=tasks or None,
            subjects=subjects if tasks else [],
            phase=phase,
            valid_only=valid_only,
        )
        self.post_message(AnalysisReady(result))

    def on_analysis_ready(self, message: AnalysisReady) -> None:
        self.analysis = a = message.analysis
        assert self.study is not None
        self._fill_summary(a)
        grids = [confusion_table(a, t) for t in a.tasks]
        self.query_one("#confusion", Static).update(
            Columns(grids, padding=(1, 3)) if grids else Text("no scored trials", style="italic")
        )
        subjects = self.query_one("#subjects-table", DataTable)
        subjects.clear()
        for _, r in a.per_subject.iterrows():
            subjects.add_row(
                r["task"],
                f"sub-{r['subject']}",
                str(int(r["n_trials"])),
                _pct(r["accuracy"]),
                f"{_pct(r['ci_low'])}–{_pct(r['ci_high'])}",
                "n/a" if math.isnan(r["kappa"]) else f"{r['kappa']:.2f}",
                f"{r['p_vs_chance']:.2g}",
            )
        self.issues = [str(p) for p in self.study.problems] + a.notes
        self.issues += self.study.excluded_lines()
        issues = self.issues
        status = escape(f"{len(self.study.files)} trial log(s) from {self.data_dir}")
        if self.study.excluded:
            status += escape(f", {len(self.study.excluded)} left out (marked excluded)")
        if issues:
            status += f"  ⚠ {escape(issues[0])}" + (
                f" (+{len(issues) - 1} more: [b]w[/b] lists them)" if len(issues) > 1 else ""
            )
        self._status(status)

    def _fill_summary(self, a: Analysis) -> None:
        summary = self.query_one("#summary", DataTable)
        summary.clear()
        wide = self._wide is not False
        pm = " ± " if wide else "±"
        for _, s in a.summary.iterrows():
            one = "n/a (1 subject)" if wide else "n/a"  # narrow: the subjects column says 1
            sd = one if math.isnan(s["accuracy_sd"]) else _pct(s["accuracy_sd"])
            bsd = (
                "n/a" if math.isnan(s["balanced_accuracy_sd"]) else _pct(s["balanced_accuracy_sd"])
            )
            summary.add_row(
                s["task"],
                str(int(s["n_subjects"])),
                str(int(s["n_trials"])),
                _pct(s["chance"]),
                f"{_pct(s['accuracy_mean'])}{pm}{sd}",
                f"{_pct(s['balanced_accuracy_mean'])}{pm}{bsd}",
                _pct(s["near_miss_share"]),
                f"{s['info_corrected_bits']:.2f}",
                key=s["task"],
            )

    def action_leave_out(self) -> None:
        if self.study is None or not self.study.files:
            self.notify("no session to leave out")
            return

        def chosen(picked: tuple[Path, str] | None) -> None:
            if picked is not None:
                self._leave_out(*picked)

        self.app.push_screen(LeaveOutScreen(sorted(self.study.files)), chosen)

    @work(thread=True, exclusive=True, group="leave-out", exit_on_error=False)
    def _leave_out(self, log: Path, reason: str) -> None:
        from psychotact.errors import PsychotactError
        from psychotact.files.exclusion import mark_excluded

        try:
            mark_excluded(log, reason)
        except (PsychotactError, OSError) as e:
            self.post_message(LeftOut(f"not left out: {e}", error=True))
            return
        self.post_message(LeftOut(f"left out {log.name.removesuffix('_beh.tsv')}: {reason}"))

    def on_left_out(self, message: LeftOut) -> None:
        self.notify(message.text, severity="error" if message.error else "information")
        if not message.error:
            self.action_reload()

    def action_problems(self) -> None:
        if not self.issues:
            self.notify("no warnings")
            return
        self.app.push_screen(ProblemsScreen(self.issues))

    def _exporting(self, what: str, out: Path) -> None:
        """Say at once that an export runs, and for how long, until it is done."""
        started = time.monotonic()
        self._export_note = escape(f"exporting {what} to {out} …")

        def tick() -> None:
            if self._export_timer is not None:
                self._status(f"{self._export_note} {int(time.monotonic() - started)} s")

        if self._export_timer is not None:
            self._export_timer.stop()
        self._export_timer = self.set_interval(0.5, tick)
        tick()

    def action_export_report(self) -> None:
        if self.analysis is None or not self.analysis.tasks:
            self.notify("nothing to export yet", severity="warning")
            return
        self._exporting("the report (tables, figures)", self.export_dir / "analysis")
        self._export_report(self.analysis)

    @work(thread=True, exclusive=True, group="export", exit_on_error=False)
    def _export_report(self, analysis: Analysis) -> None:
        from psychotact.analysis.report import write_outputs

        out = self.export_dir / "analysis"
        problems = [str(p) for p in self.study.problems] if self.study else []
        excluded = [str(e) for e in self.study.excluded] if self.study else []
        try:
            written = write_outputs(
                analysis, out, sources=[str(self.data_dir)], problems=problems, excluded=excluded
            )
        except OSError as e:
            self.post_message(ExportDone(f"export failed: {e}", error=True))
            return
        self.post_message(ExportDone(f"wrote {len(written)} files to {out}"))

    def action_export_bids(self) -> None:
        if self.study is None or self.study.trials.empty:
            self.notify("no trial logs to export", severity="warning")
            return
        self._exporting("a BIDS dataset", self.export_dir / "bids")
        self._export_bids(self.study)

    @work(thread=True, exclusive=True, group="export", exit_on_error=False)
    def _export_bids(self, study: Study) -> None:
        from psychotact.analysis.bids import export_bids
        from psychotact.errors import PsychotactError

        out = self.export_dir / "bids"
        try:
            # the lab's [bids] metadata as `export bids` writes it (the screen wrote none)
            result = export_bids(study, out, data_dirs=[self.data_dir], lab=self.papp.settings.bids)
        except (PsychotactError, OSError) as e:
            self.post_message(ExportDone(f"BIDS export failed: {e}", error=True))
            return
        # its size and its notes (a running session left out), as the command says them
        notes = "".join(f"; note: {n}" for n in result.notes)
        self.post_message(ExportDone(f"BIDS: {result.summary()}{notes}"))

    def on_export_done(self, message: ExportDone) -> None:
        if self._export_timer is not None:
            self._export_timer.stop()
            self._export_timer = None
        self.notify(message.text, severity="error" if message.error else "information", timeout=8)
        self._status(escape(message.text))
