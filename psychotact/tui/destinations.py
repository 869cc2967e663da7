"""Where the home screen (and the command palette) can take you.

Each screen module adds one ``Destination`` here; the home screen shows them
with their keys and the command palette offers them by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from textual.screen import Screen

    from psychotact.tui.app import PsychotactApp


@dataclass(frozen=True)
class Destination:
    key: str
    title: str
    help: str
    # "module:Class"; the class is called with the app and returns a Screen.
    screen: str

    def make(self, app: PsychotactApp) -> Screen:
        module_name, class_name = self.screen.split(":")
        factory: Callable[[PsychotactApp], Screen] = getattr(import_module(module_name), class_name)
        return factory(app)


DESTINATIONS: list[Destination] = [
    Destination("a", "Results", "study table, confusion matrices, per-subject accuracy; export",
                "psychotact.tui.screens.results:ResultsScreen"),
    Destination("c", "Calibration", "thresholds (method of limits) and intensity matching per pad",
                "psychotact.tui.screens.calibration:CalibrationScreen"),
    Destination("l", "Live view", "e-skin contacts and the pads they drive, closed loop running",
                "psychotact.tui.screens.live:LiveScreen"),
    Destination(
        "m",
        "Mapping editor",
        "edit the selected subject's sensor-to-pad mapping",
        "psychotact.tui.screens.mapping_editor:MappingEditorScreen",
    ),
    Destination("s", "Stimulator console", "connect, identity and battery; pulse one pad; all off",
                "psychotact.tui.screens.stim_console:StimConsoleScreen"),
    Destination("t", "Study session", "familiarization, supervised training and validation of a task",
                "psychotact.tui.screens.session:SessionScreen"),
    Destination(
        "o",
        "Settings",
        "data folder, stimulator URL and profile, global cap, watchdog, e-skin port",
        "psychotact.tui.screens.settings:SettingsScreen",
    ),
]
