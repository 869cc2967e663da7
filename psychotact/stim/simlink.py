"""The in-process link to a simulated box, with the wire's timing at the profile's baud.

Bytes take ``bits_per_byte / baud`` seconds each in each direction and queue behind
earlier bytes, so congestion and latency are those of the real serial link. A line
reaches the device when its last byte does; replies travel back the same way.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

from psychotact.stim.clock import Clock
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.simulator import PROCESSING_S, SimulatedStimulator
from psychotact.stim.transport import LinkLost

__all__ = ["PROCESSING_S", "SimLink", "WireRecord"]


@dataclass(frozen=True)
class WireRecord:
    start: float  # first byte on the wire
    end: float  # last byte on the wire
    n_bytes: int


class SimLink:
    def __init__(self, device: SimulatedStimulator, profile: DeviceProfile, clock: Clock) -> None:
        self.device = device
        # A box nobody has talked to yet holds no velec definitions to clear.
        self.fresh = device.lines_received == 0
        self.profile = profile
        self.clock = clock
        self.description = "sim:// (simulated, in-process)"
        self.writes: deque[WireRecord] = deque(maxlen=100_000)
        self._cond = threading.Condition()
        self._tx_free_at = 0.0
        self._rx_free_at = 0.0
        self._rx: deque[tuple[float, bytes]] = deque()
        self._inbox = bytearray()
        self._lost: str | None = None
        self._mute = False

    # -- failure injection (tests, benchmarks) -----------------------------------
    def drop(self, why: str = "simulated link drop") -> None:
        """The link breaks: both ends notice; the box ends its session."""
        with self._cond:
            self._lost = why
            self.device.disconnect(self.clock.now())
            self._cond.notify_all()

    def mute(self, muted: bool = True) -> None:
        """The box keeps receiving but stops answering (replies time out)."""
        with self._cond:
            self._mute = muted

    # -- Link --------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        with self._cond:
            if self._lost:
                raise LinkLost(f"stimulator link lost: {self._lost}")
            now = self.clock.now()
            start = max(now, self._tx_free_at)
            end = start + self.profile.link.wire_seconds(len(data))
            self._tx_free_at = end
        self.clock.advance_to(end)  # the wire's time passes (simulated: nothing else runs)
        with self._cond:
            if self._lost:
                raise LinkLost(f"stimulator link lost: {self._lost}")
            self.writes.append(WireRecord(start, end, len(data)))
            self._inbox += data
            while b"\n" in self._inbox:
                line, _, rest = bytes(self._inbox).partition(b"\n")
                self._inbox = bytearray(rest)
                facts = self.device.facts
                if not facts.pipelining and self._rx_free_at > end:
                    continue  # this box takes no line while its last reply is on its way
                replies = self.device.handle(line.decode("ascii", "replace") + "\n", end)
                if not self._mute:
                    for reply in replies:
                        self._send_back(reply, end + facts.processing_s)
            self._cond.notify_all()

    def _send_back(self, line: str, ready: float) -> None:
        data = (line + self.profile.link.line_ending).encode("ascii")
        start = max(ready, self._rx_free_at)
        self._rx_free_at = start + self.profile.link.wire_seconds(len(data))
        self._rx.append((self._rx_free_at, data))

    def read(self, timeout_s: float) -> bytes:
        real_deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                if self._lost:
                    raise LinkLost(f"stimulator link lost: {self._lost}")
                now = self.clock.now()
                if not self._mute:
                    for line in self.device.poll(now):
                        self._send_back(line, now)
                if self._rx and self._rx[0][0] <= now:
                    out = bytearray()
                    while self._rx and self._rx[0][0] <= now:
                        out += self._rx.popleft()[1]
                    return bytes(out)
                real_left = real_deadline - time.monotonic()
                if real_left <= 0:
                    return b""
                if self._rx:
                    real_left = min(real_left, self.clock.real(self._rx[0][0] - now))
                self._cond.wait(real_left)

    def next_arrival(self) -> float | None:
        """Clock time the next line from the box arrives (None: nothing on its way)."""
        with self._cond:
            return self._rx[0][0] if self._rx and not self._lost else None

    def close(self) -> None:
        with self._cond:
            if not self._lost:
                self._lost = "closed"
                self.device.disconnect(self.clock.now())
            self._cond.notify_all()
