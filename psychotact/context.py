"""What every subcommand gets besides its own arguments."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from psychotact.config import Settings


@dataclass
class Context:
    settings: Settings

    @property
    def data_dir(self) -> Path:
        return self.settings.data_dir
