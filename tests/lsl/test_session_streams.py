"""Issue 15, done when: a headless simulated session with --lsl, and a real pylsl inlet
here (loopback) resolves the three streams by name, receives every marker, and finds each
response marker's LSL time within 5 ms of the trial log's response time mapped through
the sidecar's clock pair."""

from __future__ import annotations

import bisect
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from psychotact.cli import main

pylsl = pytest.importorskip("pylsl")

RESOLVE_S = 120.0  # bounds for a failing test only: a loaded 2-core machine is slow
SESSION_S = 600.0
NAMES = ("psychotact-markers", "psychotact-eskin", "psychotact-stim")


# This run's own subject: another suite on the same machine streams the same names.
SUBJECT = f"L{os.getpid()}"


def _resolve(name: str) -> Any:
    mine = f"name='{name}' and contains(source_id, ':sub-{SUBJECT}:')"
    found = pylsl.resolve_bypred(mine, 1, RESOLVE_S)
    assert found, f"{name} did not resolve within {RESOLVE_S:g} s"
    return found[0]


def _pull_all(inlet: Any, into: list[tuple[Any, float]], chunk: bool = False) -> None:
    if chunk:
        samples, stamps = inlet.pull_chunk(timeout=0.0, max_samples=100_000)
        into.extend(zip(samples, stamps, strict=True))
        return
    while True:
        sample, stamp = inlet.pull_sample(timeout=0.0)
        if sample is None:
            return
        into.append((sample, stamp))


def _channels(info: Any) -> list[tuple[str, str]]:
    ch = info.desc().child("channels").child("channel")
    out = []
    while not ch.empty():
        out.append((ch.child_value("label"), ch.child_value("unit")))
        ch = ch.next_sibling("channel")
    return out


def test_a_session_streams_markers_stimulation_and_eskin_on_lsl(tmp_path: Path) -> None:
    data = Path(os.environ["PSYCHOTACT_DATA_DIR"])
    config = Path(os.environ["PSYCHOTACT_CONFIG"])
    # the session waits for this test's inlet before its first marker
    config.write_text("[lsl]\nwait_for_recorder_s = 300.0\n", encoding="utf-8")
    assert main(["subject", "new", SUBJECT]) == 0
    args = ["session", "--subject", SUBJECT, "--task", "PD", "--observer", "sim:3", "--seed", "5"]
    args += ["--amplitude", "2", "--repetitions", "1", "--phases", "fam,sup,val", "--lsl"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "psychotact", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        infos = {name: _resolve(name) for name in NAMES}
        for info in infos.values():
            assert f"sub-{SUBJECT}" in info.source_id() and "ses-01" in info.source_id()
        # inlets for the sampled streams first: the session starts once the markers' connects
        stim = pylsl.StreamInlet(infos["psychotact-stim"], max_buflen=600)
        eskin = pylsl.StreamInlet(infos["psychotact-eskin"], max_buflen=600)
        stim.open_stream(RESOLVE_S)
        eskin.open_stream(RESOLVE_S)
        # the full descriptions (a resolved info has none), while the outlets are up
        stim_info, eskin_info = stim.info(RESOLVE_S), eskin.info(RESOLVE_S)
        markers_in = pylsl.StreamInlet(infos["psychotact-markers"], max_buflen=600)
        markers_in.open_stream(RESOLVE_S)
        markers: list[tuple[Any, float]] = []
        stim_samples: list[tuple[Any, float]] = []
        eskin_samples: list[tuple[Any, float]] = []
        end = time.monotonic() + SESSION_S
        while time.monotonic() < end:
            sample, stamp = markers_in.pull_sample(timeout=0.5)
            if sample is not None:
                markers.append((sample, stamp))
                if json.loads(sample[0])["event"] == "session_end":
                    break
            _pull_all(stim, stim_samples)
            _pull_all(eskin, eskin_samples, chunk=True)
        out, _ = proc.communicate(timeout=SESSION_S)
        _pull_all(stim, stim_samples)
        _pull_all(eskin, eskin_samples, chunk=True)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    beh = data / f"sub-{SUBJECT}" / "ses-01" / "beh"
    sidecar = json.loads((beh / f"sub-{SUBJECT}_ses-01_task-PD_beh.json").read_text())
    pair = sidecar["psychotact"]["Clock"][-1]
    with (beh / f"sub-{SUBJECT}_ses-01_task-PD_beh.tsv").open(newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    got = [(json.loads(s[0]), t) for s, t in markers]
    events = [m["event"] for m, _ in got]
    assert events[0] == "session_start" and events[-1] == "session_end", events
    assert got[-1][0]["status"] == "complete"
    for m, _ in got:
        assert {"event", "task", "phase", "trial"} <= m.keys() and m["task"] == "PD"

    # every marker: a phase's start and end, each presentation's on and off, each answer
    phases = ["familiarization", "supervised", "validation"]
    assert [m["phase"] for m, _ in got if m["event"] == "phase_start"] == phases
    assert [m["phase"] for m, _ in got if m["event"] == "phase_end"] == phases
    presented = [(r["phase"], int(r["trial"])) for r in rows if r["pads_delivered"] != "n/a"]
    assert len(presented) == 9
    for event in ("stimulus_on", "stimulus_off"):
        assert [(m["phase"], m["trial"]) for m, _ in got if m["event"] == event] == presented
    answered = [r for r in rows if r["response"] != "n/a"]
    responses = {(m["phase"], m["trial"]): (m, t) for m, t in got if m["event"] == "response"}
    assert len(responses) == len(answered) == 6  # familiarization has no answers

    for r in answered:
        m, stamp = responses[(r["phase"], int(r["trial"]))]
        assert (m["stimulus"], m["response"]) == (r["stimulus"], r["response"])
        assert m["correct"] == (r["correct"] == "1")
        t = float(r["offset"]) + float(r["response_time"])  # the answer, session clock
        mapped = pair["LSL"] + (t - pair["SessionTime"])
        assert abs(stamp - mapped) < 0.005, (r["phase"], r["trial"], stamp, mapped)

    # stimulus_on is when the box acknowledged the first pad: a stimulation sample then
    stim_times = {round(t, 6): s for s, t in stim_samples}
    for m, stamp in got:
        if m["event"] == "stimulus_on":
            s = stim_times.get(round(stamp, 6))
            assert s is not None, f"no acknowledged change at {m['phase']} {m['trial']}"
            assert sorted(p + 1 for p, amp in enumerate(s) if amp > 0) == m["pads"]
            assert all(amp in (0.0, 2.0) for amp in s)
        if m["event"] == "stimulus_off":
            assert all(amp == 0.0 for amp in stim_times[round(stamp, 6)])

    # the streams describe their channels
    assert stim_info.channel_count() == 64 and stim_info.nominal_srate() == 0.0
    assert eskin_info.channel_count() == 64 and eskin_info.nominal_srate() == 2000.0
    assert eskin_info.channel_format() == pylsl.cf_float32
    assert _channels(eskin_info)[0] == ("S01_thumb1", "V") and len(_channels(eskin_info)) == 64
    assert _channels(stim_info)[0] == ("CH01_V1_r0c0", "mA")
    assert _channels(stim_info)[46] == ("CH47_anode", "mA")  # the default mapping's anode
    assert eskin_samples and all(len(s) == 64 for s, _ in eskin_samples)
    # the simulated hand's samples are on the same clock: each acknowledged onset falls
    # among them (2000 Hz: a sample within a millisecond)
    eskin_times = sorted(t for _, t in eskin_samples)
    for m, stamp in got:
        if m["event"] == "stimulus_on":
            k = bisect.bisect_left(eskin_times, stamp)
            near = eskin_times[max(0, k - 1) : k + 1]
            assert any(abs(t - stamp) < 0.001 for t in near), (m["phase"], m["trial"])
