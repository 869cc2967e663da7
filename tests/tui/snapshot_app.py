"""An app for snapshot tests: the header's link state is fixed, so the picture is stable."""

from __future__ import annotations

from pathlib import Path

from psychotact.tui import app as app_module
from psychotact.tui.app import PsychotactApp


class SnapshotApp(PsychotactApp):
    # CSS_PATH is relative to the defining class's file: point it back at the app's.
    CSS_PATH = str(Path(app_module.__file__).parent / "app.tcss")

    @property
    def stimulator_label(self) -> str:  # whatever the simulated link is doing right now
        return "stimulator: sim:// (simulated)"

    @property
    def stimulator_header(self) -> str:  # the header's part of it, likewise
        return "stimulator: sim:// (simulated)"

    @property
    def stimulator_condition(self) -> str:  # the header's colour, likewise
        return "simulated"
