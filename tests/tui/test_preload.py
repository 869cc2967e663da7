"""A session imports nothing and compiles nothing on its threads (issue 25: the UI loop's
stalls): the app imports what a session runs on, and compiles the detector, before its
loop runs (tui/preload.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from psychotact.cli import main

# A sim-hand session in the app, to its second row, in a process of its own (an audit
# hook cannot be removed, and this process has imported everything already); it prints
# every module imported, and the physio count table built, on a thread other than the one
# that built the app.
SESSION = """
import asyncio, json, sys, threading

off_main = []


def hook(event, args):
    if event == "import" and args[0] not in sys.modules:
        if threading.current_thread() is not threading.main_thread():
            off_main.append([threading.current_thread().name, args[0]])


sys.addaudithook(hook)

from psychotact.eskin import physio

table = physio._table  # the physio files' count table: 65 536 formats of Python, once


def recorded(*args):
    misses = table.cache_info().misses
    out = table(*args)
    if table.cache_info().misses > misses:
        if threading.current_thread() is not threading.main_thread():
            off_main.append([threading.current_thread().name, "physio count table"])
    return out


physio._table = recorded

from psychotact.config import load_settings
from psychotact.model.protocol import PhaseId
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.waiting import handled, until

req = Request(subject="T1", task="FD", phases=(PhaseId.VALIDATION,), source="sim-hand",
              amplitude_ma=1.5, seed=4, repetitions=1)


async def run():
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req, speed=20))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert await until(pilot, lambda: screen.deliverer is not None)
        await pilot.press("enter")
        r = screen.runner
        for _ in range(2):
            # tests.tui.app_steps.present_until_answerable's steps (not imported: its imports
            # on this thread would hide what the session imports on its own)
            for _attempt in range(3):
                assert await handled(pilot)
                n = len(r.rows)
                await pilot.press("space")
                assert await handled(pilot)
                invalid = lambda: [x.invalid_reason for x in r.rows[n:] if not x.valid]
                assert await until(pilot, lambda: r.stage == Stage.RESPONDING or invalid())
                if not invalid():
                    break
                (why,) = invalid()  # a trial a loaded machine held up: presented again
                assert "the session was held up" in (why or ""), why
                assert await until(pilot, lambda: r.stage == Stage.READY)
            else:
                raise AssertionError("3 presentations in a row were held up")
            await pilot.press("1")
        assert await until(pilot, lambda: sum(x.valid for x in r.rows) == 2)


asyncio.run(run())
print(json.dumps(off_main))
"""


def test_a_sim_hand_session_imports_nothing_off_the_app_s_thread(repo_root: Path) -> None:
    assert main(["subject", "new", "T1"]) == 0
    done = subprocess.run(
        [sys.executable, "-c", SESSION], cwd=repo_root, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    off_main = json.loads(done.stdout.splitlines()[-1])
    assert off_main == []
