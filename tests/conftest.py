"""Shared fixtures: every test gets its own data directory and settings file."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# The whole suite (no paths given: pyproject's testpaths) runs on this many pytest-xdist
# workers (pyproject's addopts say `-n auto`). Most of its time is waiting, not computing
# (real-time sessions, subprocesses, pty devices, the validators), so two a core on the
# 2-core machines it runs on. A run of some paths (an area's tests) stays in one process,
# as before; `-n N` on the command line chooses for itself.
SUITE_WORKERS = 4

# numba's cache of the compiled detector (psychotact.eskin.kernel) is this run's own: a
# directory made by the run's first process (its xdist workers and subprocesses inherit
# it through the environment), so two suites running at once never share one, and none
# writes beside the checkout's sources. numba reads the variable when it is imported,
# which the kernel does at its first detector, after this.
if "PSYCHOTACT_TEST_NUMBA_CACHE" not in os.environ:
    _numba_cache = tempfile.mkdtemp(prefix="psychotact-numba-")
    os.environ["PSYCHOTACT_TEST_NUMBA_CACHE"] = os.environ["NUMBA_CACHE_DIR"] = _numba_cache
    atexit.register(shutil.rmtree, _numba_cache, ignore_errors=True)

# The suite runs on busy 2-core machines: a property test is judged by what it finds,
# never by how long one example took (no per-example deadline, no "too slow" check).
settings.register_profile("psychotact", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("psychotact")

from psychotact.config import Settings  # noqa: E402  (after the numba cache's variable)


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    return SUITE_WORKERS if config.args_source == pytest.Config.ArgsSource.TESTPATHS else 0


# The watchdog of every test that does not test it (the settings' environment variable, so
# a session a test runs in a subprocess has it too): the settings' 1 s is a bound a busy
# machine can miss between two heartbeats (a fresh clone under 4 CPU burners: "stopped by
# the guardian: no heartbeat for 1 s"), which stops a session the test meant to run. A test
# of the watchdog sets its own (Settings(watchdog_s=...), its subprocess's
# PSYCHOTACT_WATCHDOG_S, open_stimulator(watchdog_s=...)); a test of the settings
# themselves (their defaults, what overrides them) is marked ``settings_as_shipped``.
# A test that builds its Settings itself (``Settings(data_dir=...)``: most UI tests) reads
# no environment, so the field's default is the test default too: the CI failed on
# test_the_header_says_what_the_stimulator_does_whole_at_80_columns, whose app's 1 s
# watchdog stopped the simulated box under load before the test looked at its header.
NOT_THE_WATCHDOG_S = 10.0
SHIPPED_WATCHDOG_S: float = Settings.model_fields["watchdog_s"].default


def _watchdog_default(seconds: float) -> None:
    """``Settings()``'s watchdog default (pydantic v2: the field's default, then a rebuild)."""
    Settings.model_fields["watchdog_s"].default = seconds
    Settings.model_rebuild(force=True)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "settings_as_shipped: no test default in the environment (PSYCHOTACT_WATCHDOG_S)",
    )


@pytest.fixture(autouse=True, scope="session")
def _not_the_watchdog() -> Iterator[None]:
    """For the whole run (a module's fixtures too); ``settings_as_shipped`` tests drop it."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PSYCHOTACT_WATCHDOG_S", f"{NOT_THE_WATCHDOG_S:g}")
        _watchdog_default(NOT_THE_WATCHDOG_S)
        try:
            yield
        finally:
            _watchdog_default(SHIPPED_WATCHDOG_S)


@pytest.fixture(autouse=True)
def _isolated_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest
) -> None:
    """No test reads the developer's settings or writes into the repo's subjects/."""
    monkeypatch.setenv("PSYCHOTACT_CONFIG", str(tmp_path / "settings.toml"))
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("LC_ALL", "C.UTF-8")
    if request.node.get_closest_marker("settings_as_shipped") is not None:
        monkeypatch.delenv("PSYCHOTACT_WATCHDOG_S", raising=False)
        _watchdog_default(SHIPPED_WATCHDOG_S)
        request.addfinalizer(lambda: _watchdog_default(NOT_THE_WATCHDOG_S))


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def repo_root() -> Path:
    return Path(__file__).resolve().parents[1]
