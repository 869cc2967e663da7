"""The real serial transport (pyserial) against ``psychotact sim stimulator`` in a subprocess."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from psychotact.stim.driver import open_stimulator
from psychotact.stim.guarded import GuardedLink
from psychotact.stim.safety import Caps
from tests.waiting import PROCESS_START_S, wait_for


@dataclass
class Served:
    url: str
    log: Path
    proc: subprocess.Popen


def _serve(tmp_path: Path, *where: str) -> Iterator[Served]:
    log = tmp_path / "device.log"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "psychotact",
            "sim",
            "stimulator",
            *where,
            "--log",
            str(log),
            "--heartbeat-s",
            "0.5",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], PROCESS_START_S)
        assert ready, "the simulated stimulator printed no address"
        url = proc.stdout.readline().strip()
        assert url, proc.stderr.read()
        yield Served(url, log, proc)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def pty_sim(tmp_path: Path) -> Iterator[Served]:
    yield from _serve(tmp_path, "--pty")


@pytest.fixture
def tcp_sim(tmp_path: Path) -> Iterator[Served]:
    yield from _serve(tmp_path, "--tcp", "0")


def device_heard(served: Served) -> list[str]:
    if not served.log.exists():
        return []
    return [
        line.split(" < ", 1)[1] for line in served.log.read_text().splitlines() if " < " in line
    ]


def test_driver_over_a_pty(pty_sim: Served) -> None:
    assert pty_sim.url.startswith("/dev/")
    with open_stimulator(pty_sim.url, caps=Caps(6.0)) as stim:
        assert stim.state.identity.hardware == "TACTILITY-64 (simulated)"
        assert stim.simulator is None
        stim.set_active({17: 2.5, 18: 2.5})
        assert stim.wait_idle(10)
        stim.all_off()
        assert stim.wait_idle(10)
    heard = device_heard(pty_sim)
    assert heard[0] == "iam TACTILITY"
    assert any("17=2.5,18=2.5" in line and "*selected 1" in line for line in heard)
    assert "stim on" in heard and heard[-7:] == [f"velec {v} *selected 0" for v in range(10, 17)]
    assert heard[-8] == "stim off"


def test_spy_url_logs_the_raw_bytes(pty_sim: Served, tmp_path: Path) -> None:
    spy_log = tmp_path / "spy.txt"
    with open_stimulator(f"spy://{pty_sim.url}?file={spy_log}", caps=Caps(6.0)) as stim:
        assert stim.state.identity.connection == "new connection"
    assert "iam TACTILITY" in spy_log.read_text()


def test_driver_over_loopback_tcp_and_the_device_stops_when_the_client_goes(
    tcp_sim: Served,
) -> None:
    assert tcp_sim.url.startswith("socket://127.0.0.1:")
    stim = open_stimulator(tcp_sim.url, caps=Caps(6.0))
    stim.set_active({3: 1.0})
    assert stim.wait_idle(10)
    link = stim.link
    assert isinstance(link, GuardedLink)  # the port is the guardian's
    os.kill(link.pid, signal.SIGKILL)  # the socket goes away without a goodbye
    assert wait_for(lambda: "client gone: stimulation stopped" in tcp_sim.log.read_text())
    tcp_sim.proc.send_signal(signal.SIGTERM)
    tcp_sim.proc.wait(timeout=5)
    log = tcp_sim.log.read_text()
    assert "exit: 0 safety violations" in log
    stim.close()


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "LC_ALL": "C.UTF-8"}
    return subprocess.run(
        [sys.executable, "-m", "psychotact", *args],
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=60,
        env=env,
    )


def test_cli_pulse_against_the_pty_and_a_refused_value_sends_nothing(pty_sim: Served) -> None:
    done = _cli(
        "stim", "--stimulator", pty_sim.url, "pulse", "--pad", "17", "--amp", "2.5", "--ms", "100"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "pulsed pad 17: 2.5 mA, 100 µs, 30 Hz, 100 ms"
    heard = device_heard(pty_sim)
    # the default mapping's set-up: its anode channels are the velec's return
    expect = "*pads 17=C,47=A,48=A *amp 17=2.5 *width 17=100 *selected 1"
    assert any(expect in line for line in heard), heard

    refused = _cli("stim", "--stimulator", pty_sim.url, "pulse", "--pad", "17", "--amp", "7.5")
    assert refused.returncode == 2
    assert refused.stderr == "psychotact: pad 17: 7.5 mA is above the global cap of 6 mA\n"
    assert device_heard(pty_sim) == heard  # the simulator saw nothing

    for bad in (
        ["--pad", "65", "--amp", "1"],
        ["--pad", "1", "--amp", "1", "--width", "7"],
        ["--pad", "1", "--amp", "1", "--freq", "0"],
    ):
        result = _cli("stim", "--stimulator", pty_sim.url, "pulse", *bad)
        assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
    assert device_heard(pty_sim) == heard


def test_cli_terminated_mid_pulse_stops_the_stimulator(pty_sim: Served) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "psychotact",
            "stim",
            "--stimulator",
            pty_sim.url,
            "pulse",
            "--pad",
            "5",
            "--amp",
            "1.0",
            "--ms",
            "20000",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        encoding="utf-8",
    )
    try:
        assert wait_for(lambda: "stim on" in device_heard(pty_sim), 60)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM
    assert err.strip() == "psychotact: interrupted (SIGTERM)"
    heard = device_heard(pty_sim)
    tail = heard[heard.index("stim on") + 1 :]
    assert tail[0] == "stim off" and tail[-7:] == [f"velec {v} *selected 0" for v in range(10, 17)]


def test_cli_info_and_off(pty_sim: Served) -> None:
    info = _cli("stim", "--stimulator", pty_sim.url, "info")
    assert info.returncode == 0, info.stderr
    assert "hardware:   TACTILITY-64 (simulated)" in info.stdout
    assert "battery:    87%" in info.stdout
    off = _cli("stim", "--stimulator", pty_sim.url, "off")
    assert off.returncode == 0 and "stimulation off" in off.stdout
    assert "stim off" in device_heard(pty_sim)


def test_cli_unreachable_port_is_a_device_error() -> None:
    done = _cli("stim", "--stimulator", "/dev/does-not-exist", "info")
    assert done.returncode == 3
    assert done.stderr.startswith("psychotact: cannot open stimulator port /dev/does-not-exist")
    assert len(done.stderr.splitlines()) == 1
    # said once, in words, with where to look (it read "[Errno 2] could not open port
    # /dev/does-not-exist: [Errno 2] No such file or directory: '/dev/does-not-exist'")
    assert ": no such port (psychotact doctor lists the ports it sees)" in done.stderr
    assert "Errno" not in done.stderr and done.stderr.count("/dev/does-not-exist") == 1


def test_closing_a_serial_link_logs_no_warning(pty_sim: Served) -> None:
    """Issue 31, item 8: every normal close logged "stimulator link lost on read (...):
    'NoneType' object cannot be interpreted as an integer" with a traceback."""
    import logging

    seen: list[str] = []

    class Kept(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())

    kept = Kept(logging.WARNING)
    logging.getLogger("psychotact").addHandler(kept)
    try:
        for _ in range(3):  # a close racing the reader's read: not every time
            with open_stimulator(pty_sim.url, caps=Caps(6.0)) as stim:
                stim.all_off()
                assert stim.wait_idle(10)
    finally:
        logging.getLogger("psychotact").removeHandler(kept)
    assert seen == []
