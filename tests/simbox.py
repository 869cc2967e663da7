"""A simulated stimulator in its own process, on a pty, judged from its side of the wire.

``psychotact sim stimulator --pty`` logs every line it received. ``SimBox.stimulating()``
replays those lines into a fresh ``SimulatedStimulator``: what the box is doing now,
by the box's own rules, whatever the process that drove it believes or printed.
"""

from __future__ import annotations

import select
import signal
import subprocess
import sys
from datetime import datetime
from pathlib import Path

from psychotact.stim.profile_files import load_profile
from psychotact.stim.simulator import SimulatedStimulator
from tests.waiting import PROCESS_START_S


class SimBox:
    def __init__(self, folder: Path) -> None:
        self.log = folder / "device.log"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "psychotact",
                "sim",
                "stimulator",
                "--pty",
                "--heartbeat-s",
                "0",
                "--log",
                str(self.log),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.stderr = ""
        ready, _, _ = select.select([self.proc.stdout], [], [], PROCESS_START_S)
        self.url = self.proc.stdout.readline().strip() if ready and self.proc.stdout else ""
        if not self.url:
            self.close()
            raise AssertionError(f"the simulated stimulator printed no path: {self.stderr}")

    def heard(self) -> list[str]:
        """Every line the box received, in order."""
        if not self.log.exists():
            return []
        return [
            line.split(" < ", 1)[1] for line in self.log.read_text().splitlines() if " < " in line
        ]

    def timeline(self) -> list[tuple[datetime, str, dict[int, float]]]:
        """Every line the box received: when it logged it (UTC), the line, and the pads
        the box drove after it (pad -> mA)."""
        if not self.log.exists():
            return []
        box = SimulatedStimulator(load_profile("tactility64"), heartbeat_s=None)
        out = []
        for i, entry in enumerate(self.log.read_text().splitlines()):
            stamp, _, rest = entry.partition(" ")
            rest = rest.partition(" ")[2]
            if not rest.startswith("< "):
                continue
            box.handle(rest[2:], float(i))
            out.append((datetime.fromisoformat(stamp), rest[2:], box.stimulating()))
        return out

    def stimulating(self) -> dict[int, float]:
        """The pads the box drives after everything it heard so far (pad -> mA)."""
        box = SimulatedStimulator(load_profile("tactility64"), heartbeat_s=None)
        for i, line in enumerate(self.heard()):
            box.handle(line, float(i))
        return box.stimulating()

    def close(self) -> str:
        """Stop the box; its stderr (the safety-violation count)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, self.stderr = self.proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.stderr = self.proc.communicate()
        return self.stderr

    def __enter__(self) -> SimBox:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
