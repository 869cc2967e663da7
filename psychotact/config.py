"""Settings: one TOML file, environment overrides, command-line overrides.

Precedence, lowest first: defaults < settings file < ``PSYCHOTACT_*``
environment variables < command-line options. The settings file is
``$PSYCHOTACT_CONFIG`` or ``$XDG_CONFIG_HOME/psychotact/settings.toml``
(``~/.config/...``); it is optional.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from psychotact.eskin.settings import DetectorSettings
from psychotact.files.tomlfile import read_toml, save_toml, validate_as

_REPO_SUBJECTS = Path(__file__).resolve().parents[1] / "subjects"


def _default_data_dir() -> Path:
    return _REPO_SUBJECTS if _REPO_SUBJECTS.is_dir() else Path("subjects")


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    data_dir: Path = Field(default_factory=_default_data_dir)
    stimulator: str = "sim://"
    stimulator_profile: str = "tactility64"
    # Conservative: no pad is driven above this, whatever a calibration says.
    global_cap_ma: float = Field(default=6.0, ge=0.0, le=10.0)
    watchdog_s: float = Field(default=1.0, gt=0.0, le=30.0)
    eskin: str = "sim://"
    eskin_profile: str = "default"
    # The settings file's [detector] table: the chapter-5 detector's parameters.
    detector: DetectorSettings = Field(default_factory=DetectorSettings)
    # The settings file's [keys] table: a home-screen key per screen, e.g. mapping = "e".
    keys: dict[str, str] = Field(default_factory=dict)

    @field_validator("keys")
    @classmethod
    def _one_key_each(cls, v: dict[str, str]) -> dict[str, str]:
        bad = sorted(name for name, key in v.items() if len(key) != 1 or not key.isprintable())
        if bad:
            raise ValueError(f"give one printable character per screen (not for {', '.join(bad)})")
        return v


ENV_PREFIX = "PSYCHOTACT_"
# Settings with one value each: these have environment variables and a field on the screen.
SCALAR_FIELDS = tuple(n for n in Settings.model_fields if n not in ("detector", "keys"))


def config_path() -> Path:
    env = os.environ.get("PSYCHOTACT_CONFIG")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "psychotact" / "settings.toml"


def load_settings(path: Path | None = None, **overrides: Any) -> Settings:
    path = path or config_path()
    data: dict[str, Any] = read_toml(path) if path.exists() else {}
    for name in SCALAR_FIELDS:
        value = os.environ.get(ENV_PREFIX + name.upper())
        if value is not None:
            data[name] = value
    data.update({k: v for k, v in overrides.items() if v is not None})
    return validate_as(Settings, data, str(path))


def save_settings(settings: Settings, path: Path | None = None) -> None:
    data = settings.model_dump(mode="json")
    save_toml(path or config_path(), data, header="psychotact settings", backup=True)
