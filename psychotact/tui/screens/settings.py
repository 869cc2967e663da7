"""The settings screen: every setting, where it comes from, edited and saved atomically."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from pydantic import ValidationError
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, VerticalScroll
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Label, Static

from psychotact.config import ENV_PREFIX, SCALAR_FIELDS, Settings, config_path, save_settings
from psychotact.files.subjects import SubjectStore
from psychotact.files.tomlfile import describe_validation_error
from psychotact.stim.safety import Caps

if TYPE_CHECKING:
    from psychotact.tui.app import PsychotactApp

HELP = {
    "data_dir": "folder of subject data (sub-<ID>/...)",
    "stimulator": "stimulator URL: sim://, /dev/rfcomm0, COM5, socket://127.0.0.1:PORT, ble://ADDRESS",
    "stimulator_profile": "device profile name or .toml path",
    "global_cap_ma": "no pad is ever driven above this (mA), whatever a calibration says",
    "watchdog_s": "stimulation stops if the app stops answering for this long (s)",
    "eskin": "e-skin URL: sim://, /dev/ttyACM0, socket://127.0.0.1:PORT",
    "eskin_profile": "e-skin frame profile",
}


class SettingsScreen(Screen[None]):
    DEFAULT_CSS = """
    SettingsScreen Grid { grid-size: 3; grid-columns: 22 60 1fr; grid-rows: 3; height: auto; padding: 0 1; }
    SettingsScreen Grid Label { padding: 1 0 0 0; }
    SettingsScreen .help { color: $text-muted; padding: 1 0 0 1; }
    """
    BINDINGS = [
        Binding("ctrl+s", "save", "Save"),
        Binding("escape", "app.pop_screen", "Back"),
    ]

    def __init__(self, app: PsychotactApp) -> None:
        super().__init__()
        self._papp = app

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(
            f"Settings file: {config_path()}   (Ctrl+S saves; environment variables win over the file)",
            classes="muted",
        )
        settings = self._papp.settings
        with VerticalScroll(), Grid():
            for name in SCALAR_FIELDS:
                env = os.environ.get(ENV_PREFIX + name.upper())
                yield Label(name)
                yield Input(
                    str(getattr(settings, name)), id=f"set-{name}", disabled=env is not None
                )
                note = (
                    f"set by ${ENV_PREFIX}{name.upper()}" if env is not None else HELP.get(name, "")
                )
                yield Static(note, classes="help")
        yield Static(
            "The contact detector's parameters (alpha, alpha_th, beta, baseline_samples, ...) are "
            "the settings file's [detector] table; home-screen keys its [keys] table "
            '(results, calibration, live, mapping, stimulator, session, settings = "x").',
            classes="muted",
        )
        yield Static(id="settings-status")
        yield Footer()

    def edited(self) -> Settings:
        data: dict[str, object] = {
            name: self.query_one(f"#set-{name}", Input).value for name in SCALAR_FIELDS
        }
        # edited in the file's [detector] and [keys] tables
        data["detector"] = self._papp.settings.detector
        data["keys"] = self._papp.settings.keys
        return Settings.model_validate(data)

    def action_save(self) -> None:
        status = self.query_one("#settings-status", Static)
        try:
            settings = self.edited()
        except ValidationError as e:
            status.update(f"[red]not saved: {describe_validation_error(e)}[/red]")
            return
        try:
            save_settings(settings)
        except OSError as e:
            status.update(f"[red]not saved: {e}[/red]")
            return
        self._papp.settings = settings
        self._papp.store = SubjectStore(settings.data_dir)
        self._apply_cap(settings)
        status.update(f"[green]saved {config_path()}[/green]")
        self.notify(
            "settings saved; a new stimulator URL or watchdog takes effect when you reconnect"
        )

    def _apply_cap(self, settings: Settings) -> None:
        """A new global cap holds at once: pads now above it are turned off by the driver."""
        shared = self._papp.stimulators
        shared.settings = settings
        driver = shared.driver
        if driver is not None and driver.caps.global_cap_ma != settings.global_cap_ma:
            driver.set_caps(
                Caps(global_cap_ma=settings.global_cap_ma, pad_caps_ma=driver.caps.pad_caps_ma)
            )
