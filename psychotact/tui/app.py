"""The psychotact app: home screen, destinations, and the emergency stop on every screen."""

from __future__ import annotations

from collections.abc import Callable, Iterable

from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.screen import Screen

from psychotact.config import Settings
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import TaskId
from psychotact.tui.destinations import DESTINATIONS, Destination

EMERGENCY_KEY = "f12"


class PsychotactApp(App[None]):
    TITLE = "psychotact"
    CSS_PATH = "app.tcss"
    BINDINGS = [
        # priority: works on every screen, inside modals and while an Input has focus.
        Binding(EMERGENCY_KEY, "emergency_stop", "STOP stim", priority=True, show=True),
        Binding("question_mark", "help", "Help"),
    ]

    def __init__(
        self, settings: Settings, start: Callable[[PsychotactApp], Screen] | None = None
    ) -> None:
        super().__init__()
        self.settings = settings
        self._start = start
        self.store = SubjectStore(settings.data_dir)
        self.selected_subject: str | None = None
        self.selected_task: TaskId | None = None
        # Called, in order, by the emergency stop; every one runs even if one fails.
        self.stop_handlers: list[Callable[[], None]] = []

    @property
    def stimulator_label(self) -> str:
        return f"stimulator: {self.settings.stimulator} (simulated)" if self.settings.stimulator.startswith("sim") else f"stimulator: {self.settings.stimulator}"

    def on_mount(self) -> None:
        self.sub_title = self.stimulator_label
        from psychotact.tui.screens.home import HomeScreen

        self.push_screen(HomeScreen())
        if self._start is not None:
            self.push_screen(self._start(self))

    def open_destination(self, dest: Destination) -> None:
        self.push_screen(dest.make(self))

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        yield SystemCommand("Emergency stop", "stop all stimulation now", self.action_emergency_stop)
        for dest in DESTINATIONS:
            yield SystemCommand(dest.title, dest.help, lambda d=dest: self.open_destination(d))

    def action_help(self) -> None:
        from psychotact.tui.screens.help import HelpScreen

        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def action_emergency_stop(self) -> None:
        failures = []
        for handler in list(self.stop_handlers):
            try:
                handler()
            except Exception as e:  # a failing handler must not keep the others from running
                failures.append(str(e))
        if failures:
            self.notify("STOP sent, but: " + "; ".join(failures), severity="error", timeout=10)
        else:
            self.notify("Stimulation stopped", severity="warning", timeout=4)
