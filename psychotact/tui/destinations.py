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
    # What the settings file's [keys] table calls it, e.g. ``mapping = "e"``.
    name: str

    def make(self, app: PsychotactApp) -> Screen:
        module_name, class_name = self.screen.split(":")
        factory: Callable[[PsychotactApp], Screen] = getattr(import_module(module_name), class_name)
        return factory(app)


DESTINATIONS: list[Destination] = [
    Destination(
        "a",
        "Results",
        "study table, confusion matrices, per-subject accuracy; export",
        "psychotact.tui.screens.results:ResultsScreen",
        "results",
    ),
    Destination(
        "c",
        "Calibration",
        "thresholds (method of limits) and intensity matching per pad",
        "psychotact.tui.screens.calibration:CalibrationScreen",
        "calibration",
    ),
    Destination(
        "l",
        "Live view",
        "e-skin contacts and the pads they drive, closed loop running",
        "psychotact.tui.screens.live:LiveScreen",
        "live",
    ),
    Destination(
        "m",
        "Mapping editor",
        "edit the selected subject's sensor-to-pad mapping",
        "psychotact.tui.screens.mapping_editor:MappingEditorScreen",
        "mapping",
    ),
    Destination(
        "s",
        "Stimulator console",
        "connect, identity and battery; pulse one pad; all off",
        "psychotact.tui.screens.stim_console:StimConsoleScreen",
        "stimulator",
    ),
    Destination(
        "t",
        "Study session",
        "familiarization, supervised training and validation of a task",
        "psychotact.tui.screens.session:SessionScreen",
        "session",
    ),
    Destination(
        "o",
        "Settings",
        "data folder, stimulator URL and profile, global cap, watchdog, e-skin port",
        "psychotact.tui.screens.settings:SettingsScreen",
        "settings",
    ),
]

# Keys the home screen keeps for itself; a destination cannot take them.
RESERVED_KEYS = frozenset({"q", "N", "f5", "enter", "question_mark", "?", "f12"})


def destinations_with_keys(keys: dict[str, str]) -> tuple[list[Destination], list[str]]:
    """The destinations with the settings' ``[keys]`` applied, and what could not be applied."""
    from dataclasses import replace

    by_name = {d.name: d for d in DESTINATIONS}
    problems = [
        f"keys.{n}: no screen called {n!r} (screens: {', '.join(sorted(by_name))})"
        for n in keys
        if n not in by_name
    ]
    out = []
    for d in DESTINATIONS:
        key = keys.get(d.name, d.key)
        if key in RESERVED_KEYS:
            problems.append(f"keys.{d.name}: {key!r} is kept for the home screen; using {d.key!r}")
            key = d.key
        out.append(replace(d, key=key))
    counts: dict[str, int] = {}
    for d in out:
        counts[d.key] = counts.get(d.key, 0) + 1
    clashes = sorted(k for k, n in counts.items() if n > 1)
    if clashes:
        problems.append(
            f"keys: {', '.join(map(repr, clashes))} given to two screens; using the defaults"
        )
        return list(DESTINATIONS), problems
    return out, problems
