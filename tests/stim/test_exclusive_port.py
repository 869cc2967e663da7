"""One program per port: a second opener is refused before it writes a byte."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from psychotact.stim.driver import open_stimulator
from psychotact.stim.link import PortInUse
from psychotact.stim.safety import Caps

from .test_serial_transport import Served, _serve, device_heard


@pytest.fixture
def pty_sim(tmp_path: Path) -> Iterator[Served]:
    yield from _serve(tmp_path, "--pty")


def test_a_second_opener_of_a_stimulating_port_is_refused(pty_sim: Served) -> None:
    with open_stimulator(pty_sim.url, caps=Caps(6.0)) as stim:
        stim.set_active({17: 2.0})
        assert stim.wait_idle(10)
        heard = device_heard(pty_sim)
        with pytest.raises(PortInUse, match=f"port in use: {pty_sim.url}"):
            open_stimulator(pty_sim.url, caps=Caps(6.0))
        done = subprocess.run(
            [sys.executable, "-m", "psychotact", "stim", "--stimulator", pty_sim.url, "off"],
            capture_output=True,
            text=True,
            encoding="utf-8",
            timeout=60,
            env=dict(os.environ),
        )
        assert done.returncode == 3
        assert done.stderr.splitlines() == [
            f"psychotact: port in use: {pty_sim.url} is open in another program (close it first)"
        ]
        assert device_heard(pty_sim) == heard  # neither second opener sent a byte
        assert not stim.state.stopped and {p for p in stim.state.active} == {17}
    # Once the first has closed, the port is free again.
    with open_stimulator(pty_sim.url, caps=Caps(6.0)) as again:
        assert again.state.link == "connected"
