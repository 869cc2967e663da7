"""The app keeps what it started with out of full collections while it runs (bench ui:
a full collection of the whole heap held the UI thread 40-80 ms while the hand streamed),
and gives it back when it exits (a test process, or a caller, starts many apps)."""

from __future__ import annotations

import gc
from pathlib import Path

from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from tests.waiting import until


async def test_the_running_app_freezes_its_startup_objects_and_unfreezes_on_exit(
    tmp_path: Path,
) -> None:
    gc.unfreeze()
    app = PsychotactApp(Settings(data_dir=tmp_path / "data", stimulator="sim://?heartbeat_s=0"))
    async with app.run_test(size=(100, 30)) as pilot:
        assert await until(pilot, lambda: gc.get_freeze_count() > 0)
        # what the app was built of is among the frozen, so no full collection scans it
        assert gc.get_freeze_count() > 10_000
    assert gc.get_freeze_count() == 0
