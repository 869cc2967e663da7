"""Shared fixtures: every test gets its own data directory and settings file."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# The suite runs on busy 2-core machines: a property test is judged by what it finds,
# never by how long one example took (no per-example deadline, no "too slow" check).
settings.register_profile("psychotact", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("psychotact")


@pytest.fixture(autouse=True)
def _isolated_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No test reads the developer's settings or writes into the repo's subjects/."""
    monkeypatch.setenv("PSYCHOTACT_CONFIG", str(tmp_path / "settings.toml"))
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("LC_ALL", "C.UTF-8")


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def repo_root() -> Path:
    return Path(__file__).resolve().parents[1]
