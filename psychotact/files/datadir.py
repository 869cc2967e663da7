"""Where subject data goes by default, and why; where the settings file is.

Run from a clone of the repository (an editable install), the data folder is the
clone's ``subjects/``; installed anywhere else, it is the platform's user data
folder, never a folder next to the installed package.
"""

from __future__ import annotations

import os
import sys
import tomllib
from collections.abc import Mapping
from pathlib import Path

CLONE = "clone"
USER_DATA = "user data folder"


def clone_root(package_dir: Path | None = None) -> Path | None:
    """The checkout this package runs from: its parent holds psychotact's pyproject.toml."""
    root = (package_dir or Path(__file__).resolve().parents[1]).parent
    try:
        data = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # unreadable: not psychotact's checkout
        return None
    project = data.get("project")
    return root if isinstance(project, dict) and project.get("name") == "psychotact" else None


def user_data_dir(platform: str = sys.platform, env: Mapping[str, str] = os.environ) -> Path:
    """The platform's per-user data folder for psychotact."""
    home = Path.home()
    if platform == "win32":
        base = env.get("LOCALAPPDATA") or str(home / "AppData" / "Local")
        return Path(base) / "psychotact"
    if platform == "darwin":
        return home / "Library" / "Application Support" / "psychotact"
    xdg = env.get("XDG_DATA_HOME", "")
    # The XDG spec: a relative path is invalid and is ignored.
    data_home = Path(xdg) if xdg and Path(xdg).is_absolute() else home / ".local" / "share"
    return data_home / "psychotact"


def default_data_dir() -> tuple[Path, str]:
    """The data folder when nothing sets one, and why it is that one."""
    root = clone_root()
    if root is not None:
        return root / "subjects", CLONE
    return user_data_dir(), USER_DATA


def config_path() -> Path:
    """The settings file: ``$PSYCHOTACT_CONFIG``, else ``$XDG_CONFIG_HOME/psychotact/settings.toml``."""
    env = os.environ.get("PSYCHOTACT_CONFIG")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "psychotact" / "settings.toml"
