"""The home screen: the study dashboard. Subjects down, tasks across; one key to act."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.coordinate import Coordinate
from textual.screen import ModalScreen, Screen
from textual.widgets import DataTable, Footer, Header, Input, Label, Static

from psychotact.dashboard import SubjectStatus, study_status
from psychotact.errors import PsychotactError
from psychotact.model.protocol import TaskId
from psychotact.model.subject import SUBJECT_ID_PATTERN, Subject
from psychotact.tui.destinations import destinations_with_keys

if TYPE_CHECKING:
    from psychotact.tui.app import PsychotactApp

TASKS = tuple(TaskId)
FIRST_TASK_COLUMN = 3  # subject, mapping, calibration, then the tasks


class NewSubjectScreen(ModalScreen[str | None]):
    DEFAULT_CSS = """
    NewSubjectScreen { align: center middle; }
    NewSubjectScreen > Vertical { width: 60; height: auto; border: thick $primary; background: $surface; padding: 1; }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label("New subject: a pseudonymous id, letters and digits only (no names)")
            yield Input(placeholder="e.g. 07", id="new-id")
            yield Static(id="new-error", classes="error")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        papp: PsychotactApp = self.app  # type: ignore[assignment]
        subject_id = event.value.strip()
        error = self.query_one("#new-error", Static)
        if not re.fullmatch(SUBJECT_ID_PATTERN, subject_id) or len(subject_id) > 32:
            error.update("use 1-32 letters and digits only, e.g. 07 or P3")
            return
        try:
            papp.store.create(Subject(id=subject_id))
        except PsychotactError as e:
            error.update(str(e))
            return
        self.dismiss(subject_id)

    def action_cancel(self) -> None:
        self.dismiss(None)


class HomeScreen(Screen[None]):
    BINDINGS = [
        Binding("enter", "next_action", "Next step"),
        Binding("N", "new_subject", "New subject"),
        Binding("f5", "refresh", "Refresh", show=False),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self) -> None:
        super().__init__()
        # The destinations' keys, as the settings file's [keys] table may have changed them.
        self.destinations, self._key_problems = destinations_with_keys(self.papp.settings.keys)
        for d in self.destinations:
            self._bindings.bind(d.key, f"go('{d.name}')", d.title)

    @property
    def papp(self) -> PsychotactApp:
        return self.app  # type: ignore[return-value]

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(
            "Study dashboard: pick a subject and a task, then a key (? for help)", classes="title"
        )
        yield DataTable(id="dashboard", cursor_type="cell", zebra_stripes=True)
        yield Static(id="detail", classes="panel")
        yield Static(id="status", classes="muted")
        yield Footer()

    def on_mount(self) -> None:
        for problem in self._key_problems:
            self.notify(problem, severity="warning", timeout=10)
        table = self.query_one(DataTable)
        table.add_columns(
            "Subject", "Mapping", "Calibration", *(t.value for t in TASKS), "Next step"
        )
        # The rows come with on_screen_resume, which Textual sends on the first showing too.

    def on_screen_resume(self) -> None:
        self.action_refresh()

    def action_refresh(self) -> None:
        store = self.papp.store
        self._rows: list[SubjectStatus] = study_status(store)
        table = self.query_one(DataTable)
        keep = table.cursor_coordinate if table.row_count else Coordinate(0, FIRST_TASK_COLUMN)
        table.clear()
        for row in self._rows:
            table.add_row(
                f"sub-{row.subject}",
                row.mapping,
                row.calibration_summary,
                *(row.tasks[t].summary for t in TASKS),
                self._step_text(row.next_action()),
                key=row.subject,
            )
        if self._rows:
            wanted = self.papp.selected_subject
            ids = [r.subject for r in self._rows]
            r = ids.index(wanted) if wanted in ids else 0
            c = keep.column if 0 <= keep.column < len(table.columns) else FIRST_TASK_COLUMN
            table.cursor_coordinate = Coordinate(r, c)
            self._select(r, c)
        hint = "" if self._rows else "   no subjects yet: press N to create one"
        self.query_one("#status", Static).update(f"data: {store.data_dir}{hint}")

    def _select(self, row: int, column: int) -> None:
        if not 0 <= row < len(self._rows):
            return
        status = self._rows[row]
        self.papp.selected_subject = status.subject
        task = (
            TASKS[column - FIRST_TASK_COLUMN]
            if FIRST_TASK_COLUMN <= column < FIRST_TASK_COLUMN + len(TASKS)
            else None
        )
        if task is not None:
            self.papp.selected_task = task
        chosen = self.papp.selected_task
        lines = [
            f"[b]sub-{status.subject}[/b]   mapping: {status.mapping}   calibration: {status.calibration_summary}",
        ]
        if chosen is not None:
            t = status.tasks[chosen]
            acc = (
                f"{100 * t.validation_accuracy:.1f} % of {t.validation_trials}"
                if t.validation_accuracy is not None
                else "-"
            )
            lines.append(
                f"[b]{chosen.value}[/b]: sessions {', '.join(f'ses-{n:02d}' for n in t.sessions) or 'none'}"
                f"   phases done: {', '.join(t.phases_done) or 'none'}   validation accuracy: {acc}"
            )
        lines.append(f"next: [b]{self._step_text(status.next_action(chosen))}[/b]")
        self.query_one("#detail", Static).update("\n".join(lines))

    def on_data_table_cell_highlighted(self, event: DataTable.CellHighlighted) -> None:
        self._select(event.coordinate.row, event.coordinate.column)

    def on_data_table_cell_selected(self, event: DataTable.CellSelected) -> None:
        self.action_next_action()  # Enter on a cell: take the next step for it

    def _step_text(self, step: tuple[str, str]) -> str:
        text, name = step
        key = next((d.key for d in self.destinations if d.name == name), "")
        return f"{text} ({key})" if key else text

    def action_next_action(self) -> None:
        row = self.query_one(DataTable).cursor_coordinate.row
        if not 0 <= row < len(self._rows):
            self.action_new_subject()
            return
        _text, name = self._rows[row].next_action(self.papp.selected_task)
        self.action_go(name)

    def action_new_subject(self) -> None:
        def created(subject_id: str | None) -> None:
            if subject_id:
                self.papp.selected_subject = subject_id
                self.notify(f"created sub-{subject_id} with the default mapping")
                self.action_refresh()

        self.app.push_screen(NewSubjectScreen(), created)

    def action_go(self, name: str) -> None:
        for dest in self.destinations:
            if dest.name == name:
                self.papp.open_destination(dest)
                return
