"""The home screen: the study dashboard. Subjects down, tasks across; one key to act."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from rich.markup import escape
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.coordinate import Coordinate
from textual.screen import ModalScreen
from textual.widgets import DataTable, Input, Label, Static

from psychotact.dashboard import SubjectStatus, ToDo, study_status
from psychotact.errors import PsychotactError
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import TaskId
from psychotact.model.subject import SUBJECT_ID_RULE, Subject
from psychotact.model.subject import subject_id as parse_subject_id
from psychotact.tui.base import AppScreen, BaseApp
from psychotact.tui.destinations import DESTINATIONS, Destination
from psychotact.tui.widgets.footer import StopFooter
from psychotact.tui.widgets.header import AppHeader
from psychotact.tui.widgets.key_line import KeyLine

TASKS = tuple(TaskId)


class NewSubjectScreen(ModalScreen[str | None]):
    DEFAULT_CSS = """
    NewSubjectScreen { align: center middle; }
    NewSubjectScreen > Vertical { width: 60; height: auto; border: thick $primary; background: $surface; padding: 1; }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, store: SubjectStore) -> None:
        super().__init__()
        self.store = store

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(f"New subject: a pseudonymous id, {SUBJECT_ID_RULE}")
            yield Input(placeholder="e.g. 07", id="new-id")
            yield Static(id="new-error", classes="error")
        yield StopFooter()  # Escape and F12 named here too: the dialog hides the screen's

    def on_input_submitted(self, event: Input.Submitted) -> None:
        error = self.query_one("#new-error", Static)
        try:
            subject_id = parse_subject_id(event.value)  # sub-07 is 07
        except ValueError as e:
            error.update(escape(str(e)))
            return
        try:
            self.store.create(Subject(id=subject_id))
        except PsychotactError as e:
            error.update(escape(str(e)))
            return
        self.dismiss(subject_id)

    def action_cancel(self) -> None:
        self.dismiss(None)


WIDE = 130  # below this many columns the table leaves mapping and calibration to the panel
WATCH_S = 1.0  # how often the shown dashboard looks for changes in the data folder


def _widest(label: str, cells: Iterable[str]) -> int:
    """The columns a DataTable column needs for its label and cells (markup, as it draws)."""
    return max([Text.from_markup(label).cell_len, *(Text.from_markup(c).cell_len for c in cells)])


def folder_signature(root: Path, depth: int = 5) -> tuple[tuple[str, int, int], ...]:
    """Names, sizes and modification times under ``root``: cheap, and changes with any write."""
    out: list[tuple[str, int, int]] = []

    def walk(folder: Path, level: int) -> None:
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            return
        for e in entries:
            try:
                st = e.stat(follow_symlinks=False)
            except OSError:
                continue
            out.append((e.path, st.st_size, st.st_mtime_ns))
            if level < depth and e.is_dir(follow_symlinks=False) and e.name != "logs":
                walk(Path(e.path), level + 1)

    walk(root, 1)
    return tuple(out)


class HomeScreen(AppScreen[None]):
    BINDINGS = [
        Binding("enter", "to_do", "Next step"),
        Binding("N", "new_subject", "New subject"),
        Binding("f5", "refresh", "Refresh", show=False),
        Binding("q", "app.quit", "Quit"),
        # Listed on the screen, so the footer keeps its room. The settings file's [keys]
        # table moves them through the app's keymap (binding ids), never here.
        *(
            Binding(d.key, f"go('{d.name}')", d.title, show=False, id=d.binding_id)
            for d in DESTINATIONS
        ),
    ]

    def __init__(
        self,
        app: BaseApp,
        destinations: list[Destination] | None = None,
        key_problems: Sequence[str] = (),
    ) -> None:
        super().__init__(app)
        # The destinations with the keys the app's keymap gives them (for the text on screen).
        self.destinations = list(destinations or DESTINATIONS)
        self._key_problems = list(key_problems)
        self._rows: list[SubjectStatus] = []
        self._columns: tuple[str, ...] = ()
        self._signature: tuple[tuple[str, int, int], ...] | None = None

    def compose(self) -> ComposeResult:
        yield AppHeader()
        yield Static(
            "Study dashboard: pick a subject and a task, then a key (? for help)", classes="title"
        )
        yield KeyLine(  # wraps between items: "t Study / session" stays whole
            [f"[b]{escape(d.key)}[/b] {escape(d.title)}" for d in self.destinations],
            id="goto",
            classes="muted",
        )
        yield DataTable(id="dashboard", cursor_type="cell", zebra_stripes=True)
        yield Static(id="detail", classes="panel")
        yield Static(id="status", classes="muted")
        yield StopFooter()

    def on_mount(self) -> None:
        for problem in self._key_problems:
            self.notify(problem, severity="warning", timeout=10)
        # The rows come with on_screen_resume, which Textual sends on the first showing too;
        # while shown, a change in the data folder (another screen, the CLI) shows at once.
        self.set_interval(WATCH_S, self._watch, name="dashboard watch")

    def on_screen_resume(self) -> None:
        self.action_refresh()

    def on_resize(self) -> None:
        if self._rows and self._wanted_columns() != self._columns:
            self.action_refresh()
        self.call_after_refresh(self._say_status)

    def _watch(self) -> None:
        # Only while shown: Textual's is_current is true for the screen right under the top
        # one too, so a session, a calibration or the live view over the dashboard had it
        # walk the data folder and read every journal on the UI thread once a second (the
        # session's files change all the time; on_screen_resume refreshes on the way back).
        if (
            self.app.screen is self
            and folder_signature(self.papp.store.data_dir) != self._signature
        ):
            self.action_refresh()

    def _wanted_columns(self) -> tuple[str, ...]:
        wide = self.size.width >= WIDE or self.size.width == 0
        extra = ("Mapping", "Calibration") if wide else ()
        return ("Subject", "Next step", *extra, *(t.value for t in TASKS))

    def _task_at(self, column: int) -> TaskId | None:
        if not 0 <= column < len(self._columns):
            return None
        name = self._columns[column]
        return next((t for t in TASKS if t.value == name), None)

    def _column_of(self, task: TaskId) -> int:
        return self._columns.index(task.value)

    def action_refresh(self) -> None:
        store = self.papp.store
        self._signature = folder_signature(store.data_dir)
        self._rows = study_status(store)
        table = self.query_one(DataTable)
        chosen = self.papp.selected_task or TaskId.FD
        self.papp.selected_task = chosen
        keep_task = self._task_at(table.cursor_coordinate.column) if table.row_count else chosen
        columns = self._wanted_columns()
        rows: list[list[str]] = []
        for row in self._rows:
            named = {
                "Subject": f"sub-{row.subject}",
                "Next step": self._step_text(row.to_do(chosen)),
                "Mapping": row.mapping,
                "Calibration": row.calibration_summary,
                **{t.value: row.tasks[t].summary for t in TASKS},
            }
            rows.append([named[c] for c in columns])
        # The columns anew each time (a column kept the widest cell it ever held, so FD
        # stayed wide after its "01 unfinished 13%" became "01 done 80%"), each as wide as
        # its widest cell, said here: DataTable measures rows on its own next idle, and once,
        # back from a session, the cells stayed cut to their labels ("sub-dem  resume FD  01").
        table.clear(columns=True)
        for i, name in enumerate(columns):
            table.add_column(name, width=_widest(name, (line[i] for line in rows)))
        self._columns = columns
        for row, line in zip(self._rows, rows, strict=True):
            table.add_row(*line, key=row.subject)
        if self._rows:
            wanted = self.papp.selected_subject
            ids = [r.subject for r in self._rows]
            r = ids.index(wanted) if wanted in ids else 0
            c = self._column_of(keep_task or chosen)
            table.cursor_coordinate = Coordinate(r, c)
            self._select(r, c)
        self.call_after_refresh(self._say_status)

    def _say_status(self) -> None:
        """The data folder; no subjects yet; and the columns a narrow terminal cuts off
        (at 80x24 PD, SpD and HD went off the right edge with nothing to say so)."""
        hint = "" if self._rows else "   no subjects yet: press N to create one"
        table = self.query_one(DataTable)
        start = table.scroll_x
        end, right = start + table.scrollable_content_region.width, 0
        left: list[str] = []
        cut: list[str] = []
        for name, column in zip(self._columns, table.ordered_columns, strict=True):
            width = column.get_render_width(table)
            right += width
            if right - width < start:
                left.append(name)
            elif right > end:
                cut.append(name)
        if end > start and (left or cut):
            sides = [f"← {', '.join(left)}"] * bool(left) + [f"→ {', '.join(cut)}"] * bool(cut)
            hint += f"   [b]{'   '.join(sides)}: move there to see[/b]"
        data = escape(f"data: {self.papp.store.data_dir}")
        self.query_one("#status", Static).update(data + hint)

    def _select(self, row: int, column: int) -> None:
        if not 0 <= row < len(self._rows):
            return
        status = self._rows[row]
        self.papp.selected_subject = status.subject
        task = self._task_at(column)
        if task is not None and task != self.papp.selected_task:
            self.papp.selected_task = task
            self._update_steps()
        chosen = self.papp.selected_task
        mapping = f"mapping: {escape(status.mapping)}"
        calibration = f"calibration: {escape(status.calibration_detail)}"
        if status.mapping_note:  # on a line of its own, with where the warnings are listed
            editor = next((d for d in self.destinations if d.name == "mapping"), None)
            where = f" ({escape(editor.key)}: {editor.title})" if editor else ""
            lines = [
                f"[b]sub-{escape(status.subject)}[/b]   {calibration}",
                f"mapping: ok, {escape(status.mapping_note)}{where}",
            ]
        else:
            lines = [f"[b]sub-{escape(status.subject)}[/b]   {mapping}   {calibration}"]
        if chosen is not None:
            t = status.tasks[chosen]
            acc = (
                f"{100 * t.validation_accuracy:.1f} % of {t.validation_trials}"
                if t.validation_accuracy is not None
                else "-"
            )
            of = f"ses-{t.session:02d}: " if t.session is not None else ""  # the cell's session
            lines.append(
                f"[b]{chosen.value}[/b]: sessions {', '.join(f'ses-{n:02d}' for n in t.sessions) or 'none'}"
                f"   {of}phases done: {', '.join(t.phases_done) or 'none'}   validation accuracy: {acc}"
            )
        lines += [escape(s.text()) for s in status.studies]
        step = escape(self._step_text(status.to_do(chosen)))
        lines.append(f"next: [b]{step}[/b] (Enter)")
        self.query_one("#detail", Static).update("\n".join(lines))

    def _update_steps(self) -> None:
        """The Next step column follows the chosen task, so row and panel say the same."""
        table = self.query_one(DataTable)
        column = table.ordered_columns[self._columns.index("Next step")]
        steps = [self._step_text(s.to_do(self.papp.selected_task)) for s in self._rows]
        for status, step in zip(self._rows, steps, strict=True):
            table.update_cell(status.subject, column.key, step)
        column.width = _widest("Next step", steps)  # narrower again too
        table.refresh(layout=True)

    def on_data_table_cell_highlighted(self, event: DataTable.CellHighlighted) -> None:
        self._select(event.coordinate.row, event.coordinate.column)
        self.call_after_refresh(self._say_status)  # the table may have scrolled

    def on_data_table_cell_selected(self, event: DataTable.CellSelected) -> None:
        self.action_to_do()  # Enter on a cell: take the next step for it

    def _step_text(self, step: ToDo) -> str:
        key = next((d.key for d in self.destinations if d.name == step.destination), "")
        return f"{step.text} ({key})" if key else step.text

    def action_to_do(self) -> None:
        table = self.query_one(DataTable)
        row = table.cursor_coordinate.row
        if not 0 <= row < len(self._rows):
            self.action_new_subject()
            return
        step = self._rows[row].to_do(self.papp.selected_task)
        if step.task is not None and step.task != self.papp.selected_task:
            # a task that is done handed on to another: the cursor goes where the step is
            table.cursor_coordinate = Coordinate(row, self._column_of(step.task))
            self.papp.selected_task = step.task
        self.action_go(step.destination)

    def action_new_subject(self) -> None:
        def created(subject_id: str | None) -> None:
            if subject_id:
                self.papp.selected_subject = subject_id
                self.notify(f"created sub-{subject_id} with the default mapping")
                self.action_refresh()

        self.app.push_screen(NewSubjectScreen(self.papp.store), created)

    def action_go(self, name: str) -> None:
        for dest in self.destinations:
            if dest.name == name:
                self.app.push_screen(dest.make(self.papp))
                return
