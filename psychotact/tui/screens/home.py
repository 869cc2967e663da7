"""The home screen: subjects and tasks, and the ways on from here."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, Label, ListItem, ListView, Static

from psychotact.errors import InputError
from psychotact.files.protocols import all_protocols
from psychotact.tui.destinations import DESTINATIONS

if TYPE_CHECKING:
    from psychotact.tui.app import PsychotactApp


class HomeScreen(Screen[None]):
    BINDINGS = [
        *(Binding(d.key, f"go('{d.key}')", d.title) for d in DESTINATIONS),
        Binding("r", "refresh", "Refresh", show=False),
        Binding("q", "app.quit", "Quit"),
    ]

    @property
    def papp(self) -> PsychotactApp:
        return self.app  # type: ignore[return-value]

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with Vertical(classes="panel", id="subjects-panel"):
                yield Label("Subjects", classes="title")
                yield ListView(id="subjects")
            with Vertical(classes="panel", id="tasks-panel"):
                yield Label("Tasks", classes="title")
                yield Static(id="tasks")
            with Vertical(classes="panel", id="go-panel"):
                yield Label("Go to", classes="title")
                yield Static(
                    "\n".join(f"[b]{d.key}[/b]  {d.title}: {d.help}" for d in DESTINATIONS),
                    id="destinations",
                )
        yield Static(id="status", classes="muted")
        yield Footer()

    def on_mount(self) -> None:
        self.action_refresh()

    def on_screen_resume(self) -> None:
        self.action_refresh()

    def action_refresh(self) -> None:
        store = self.papp.store
        subjects = self.query_one("#subjects", ListView)
        subjects.clear()
        ids = store.ids()
        for sid in ids:
            subjects.append(ListItem(Label(f"sub-{sid}"), name=sid))
        if ids:
            wanted = self.papp.selected_subject
            subjects.index = ids.index(wanted) if wanted in ids else 0
            self.papp.selected_subject = ids[subjects.index or 0]
        status = self.query_one("#status", Static)
        status.update(
            f"data: {store.data_dir}"
            + ("" if ids else "  (no subjects yet: psychotact subject new ID)")
        )
        try:
            lines = [
                f"[b]{t.value:<4}[/b] {p.name}: {len(p.classes)} classes, chance {100 * p.chance:.1f} %"
                for t, p in all_protocols().items()
            ]
        except InputError as e:
            lines = [f"[red]{e}[/red]"]
        self.query_one("#tasks", Static).update("\n".join(lines))

    def on_list_view_highlighted(self, event: ListView.Highlighted) -> None:
        if event.item is not None and event.item.name:
            self.papp.selected_subject = event.item.name

    def action_go(self, key: str) -> None:
        for dest in DESTINATIONS:
            if dest.key == key:
                self.papp.open_destination(dest)
                return
