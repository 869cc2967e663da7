"""A headless ``--source live`` session per coding: the simulated hand in a process of its
own (``psychotact sim hand --pty``) through the e-skin pipeline, the detector and the online
coder to the pty stimulator, in real time; judged from the box's side (issue 26, item 4).

Each session gets a hand of its own, still while the session takes its hands-off baseline,
then grasping the HD classes in turn (whatever the trial presents: a live trial codes the
contact that comes). The box logs every line it heard; replayed into a fresh simulated
box they give its timeline. One box serves every session; each session's lines are
its slice of the log.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import select
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.session.log import read_rows
from tests.coding.test_pty_sessions import amplitudes_per_pad, heard_with_times, on_intervals
from tests.coding.test_pty_sessions import timeline as box_timeline
from tests.simbox import SimBox
from tests.waiting import PROCESS_START_S

# Every coding. (sequential's first scan step was an event before its row's onset: the
# row's times were rounded to 0.1 ms, the events' to 1 us; now one grid, trial_log.time_text.)
SCHEMES = ("latched", "intensity", "regional", "event", "sequential")
AMPLITUDE = 3.0
TRIALS = 3  # HD's classes, once each
# A pty holds about 60 ms of frames, as a real port's buffer does: a session descheduled
# longer on a loaded machine loses frames (the reader releases its contacts at the gap).
HAND_LINK = ("--pty",)
# Still for 3 s from when the session takes the frames (its hands-off baseline takes
# about 1 s of them); then a grasp every ~5 s (2.5 s still between: the trial's answer
# comes in it, so each trial catches the next grasp from its start).
HAND_SCRIPT = ("--script", "hd", "--gap-s", "2.5", "--lead-s", "3", "--seed", "5")
SESSION = ["session", "--subject", "LIVE", "--task", "HD", "--source", "live", "--seed", "7"]
SESSION += ["--phases", "validation", "--repetitions", "1"]


@pytest.fixture(scope="module")
def box(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SimBox]:
    with SimBox(tmp_path_factory.mktemp("box")) as b:
        yield b


@contextlib.contextmanager
def served_hand() -> Iterator[str]:
    """``psychotact sim hand`` (HAND_LINK, HAND_SCRIPT); its address."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "psychotact", "sim", "hand", *HAND_LINK, *HAND_SCRIPT],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], PROCESS_START_S)
    first = proc.stdout.readline().strip() if ready else ""
    assert first.startswith("simulated hand on "), first
    # the hand prints a line per contact: drain them so it never blocks on a full pipe
    drain = subprocess.Popen(["cat"], stdin=proc.stdout, stdout=subprocess.DEVNULL)
    try:
        yield first.removeprefix("simulated hand on ")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        drain.wait(timeout=10)


@pytest.fixture(scope="module")
def sessions(
    box: SimBox, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, tuple[list[tuple[float, dict[int, float]]], Path]]:
    """scheme -> (the box's timeline during its session, the session's folder)."""
    data = tmp_path_factory.mktemp("data")
    settings = data / "settings.toml"
    mp = pytest.MonkeyPatch()
    mp.setenv("PSYCHOTACT_DATA_DIR", str(data))
    mp.setenv("PSYCHOTACT_CONFIG", str(settings))
    # not a test of the guardian's watchdog: a loaded 2-core machine may starve the beat
    mp.setenv("PSYCHOTACT_WATCHDOG_S", "10")
    out = {}
    try:
        assert main(["subject", "new", "LIVE"]) == 0
        for k, scheme in enumerate(SCHEMES):
            before = len(heard_with_times(box))
            with served_hand() as hand:
                settings.write_text(f'eskin = "{hand}"\n', encoding="utf-8")
                session = ["--session", f"{k + 1:02d}", "--stimulator", box.url]
                subject = ["--observer", f"sim:{k}", "--amplitude", str(AMPLITUDE)]
                code = main([*SESSION, *session, *subject, "--coding", scheme])
            assert code == 0, scheme
            folder = data / "sub-LIVE" / f"ses-{k + 1:02d}"
            out[scheme] = (box_timeline(heard_with_times(box)[before:]), folder)
    finally:
        mp.undo()
    return out


def test_every_live_trial_was_delivered_and_records_its_coding(sessions: dict) -> None:
    for scheme, (tl, folder) in sessions.items():
        tsv = next(folder.glob("beh/*_beh.tsv"))
        rows = read_rows(tsv)[0]
        assert all(r.source == "live" for r in rows), scheme
        # every class valid and answered once: the box acknowledged every pad the coding
        # asked for, for as long (settle's judgement); a trial the box did not run as
        # asked (a held-up session on a loaded machine) is judged so and presented again
        valid = [r for r in rows if r.valid]
        assert len(valid) == TRIALS and all(r.response and r.pads_delivered != "n/a" for r in valid)
        again = [r.invalid_reason or "" for r in rows if not r.valid]
        assert len(again) <= TRIALS, again
        assert all(why.startswith("not delivered as planned: ") for why in again), again
        prov = json.loads(next(folder.glob("beh/*_beh.json")).read_text())["psychotact"]
        assert prov["Status"] == "complete" and prov["Source"] == "live"
        assert prov["Coding"]["Scheme"] == scheme, prov["Coding"]
        # the caps hold, by the box's own rules: nothing above the session's amplitude
        assert tl[-1][1] == {} and all(a <= AMPLITUDE for _, p in tl for a in p.values())


QUIET_S = 1.8  # the box all off this long: the next trial's (a hold is ~1 s, the still 2.5 s)
BURST_S = 1.0  # longer than an event burst (150 ms), shorter than a grasp's hold


Timeline = list[tuple[float, dict[int, float]]]


def episodes(tl: Timeline) -> list[Timeline]:
    """The box's timeline cut where it was all off for ``QUIET_S``: one part a trial that
    drove pads (a live trial codes one grasp; the hand is still between grasps), each
    from its first state on to the all off that ends it."""
    out: list[Timeline] = []
    off_since: float | None = None
    for t, pads in tl:
        if not pads:
            off_since = t if off_since is None else off_since
            if out:
                out[-1].append((t, pads))
            continue
        if not out or (off_since is not None and t - off_since >= QUIET_S):
            out.append([])  # the last one ended at the all off that began the quiet
        out[-1].append((t, pads))
        off_since = None
    return out


def follows(scheme: str, trial: Timeline) -> None:
    """One trial's states on the box follow the scheme, and the caps hold."""
    amps = {a for _t, p in trial for a in p.values()}
    if scheme == "latched":
        assert amps == {AMPLITUDE}
    elif scheme == "intensity":  # by contact strength, within the pad's range
        assert all(AMPLITUDE / 2 <= a <= AMPLITUDE for a in amps)
    elif scheme == "event":  # bursts at press and release, never the whole hold
        assert max(max(r) for r in on_intervals(trial).values()) < BURST_S
    elif scheme == "sequential":
        assert max(len(p) for _t, p in trial) <= 6  # the default max_pads
    elif scheme == "regional":
        assert len({p for _t, pads in trial for p in pads}) <= 6  # one pad per region
    assert all(a <= AMPLITUDE for a in amps)  # the caps hold


def _states(cells: dict[str, str]) -> dict[int, float]:
    pads, amps = cells["pads"].split(","), cells["amplitudes"].split(",")
    return {int(p): float(a) for p, a in zip(pads, amps, strict=True)}


def test_each_trial_ran_on_the_box_what_its_row_and_events_file_say(sessions: dict) -> None:
    """Per trial: the pads the box ran (its own log) are the row's ``pads_delivered`` and
    its events' pads, at the amplitudes the events file gives, as the scheme codes them."""
    for scheme, (tl, folder) in sessions.items():
        rows = read_rows(next(folder.glob("beh/*_beh.tsv")))[0]
        driven = [r for r in rows if r.pads_delivered != "n/a"]
        with next(folder.glob("beh/*_events.tsv")).open(encoding="utf-8") as f:
            events = list(csv.DictReader(f, delimiter="\t"))
        trials = episodes(tl)
        assert len(trials) == len(driven), (scheme, len(trials), len(driven))
        for row, trial in zip(driven, trials, strict=True):
            delivered = {int(p) for p in row.pads_delivered.split(",")}
            ran = {p for _t, pads in trial for p in pads}
            assert ran == delivered, (scheme, row.trial)
            assert row.onset is not None and row.offset is not None
            logged = [_states(e) for e in events if row.onset <= float(e["onset"]) < row.offset]
            assert {p for pads in logged for p in pads} == delivered, (scheme, row.trial)
            # the amplitudes the events file gives are the box's
            box_amps = {(p, a) for _t, pads in trial for p, a in pads.items()}
            assert {(p, a) for pads in logged for p, a in pads.items()} == box_amps
            follows(scheme, trial)


def test_latched_drives_every_pad_at_one_amplitude(sessions: dict) -> None:
    amps = amplitudes_per_pad(sessions["latched"][0])
    assert len(amps) > 20 and all(a == {AMPLITUDE} for a in amps.values())


def test_intensity_drives_pads_at_several_amplitudes_within_their_range(sessions: dict) -> None:
    amps = amplitudes_per_pad(sessions["intensity"][0])
    assert len(amps) > 20
    assert sum(len(a) >= 2 for a in amps.values()) > len(amps) // 2  # by contact strength
    # a rehearsal at 3.0 mA: the range is [1.5 (half the working amplitude), 3.0]
    assert all(AMPLITUDE / 2 <= x <= AMPLITUDE for a in amps.values() for x in a)


def test_regional_drives_one_pad_per_region(sessions: dict) -> None:
    tl = sessions["regional"][0]
    assert 1 <= max(len(p) for _, p in tl) <= 6  # six regions in an HD grasp
    assert len({p for _, pads in tl for p in pads}) <= 6
