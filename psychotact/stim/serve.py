"""The simulated box served on a pty or a loopback TCP port (``psychotact sim stimulator``).

The real serial transport then talks to it exactly as to the Bluetooth SPP port:
``psychotact stim --stimulator /dev/pts/N info`` or ``socket://127.0.0.1:PORT``.
Replies leave after the wire time of the profile's baud rate, so timing is realistic.
"""

from __future__ import annotations

import os
import select
import socket
import time
import tty
from collections.abc import Callable

from psychotact.errors import DeviceError
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.traffic import EVENT, RECEIVED, SENT, TrafficLog

POLL_S = 0.05


class _Wire:
    """Replies leave one after another, each after its bytes' time on the wire."""

    def __init__(self, profile: DeviceProfile, send: Callable[[bytes], None]) -> None:
        self.profile = profile
        self.send = send
        self.free_at = 0.0

    def reply(self, line: str) -> None:
        data = (line + self.profile.link.line_ending).encode("ascii")
        now = time.monotonic()
        start = max(now, self.free_at)
        self.free_at = start + self.profile.link.wire_seconds(len(data))
        time.sleep(max(0.0, self.free_at - now))
        self.send(data)


class _Session:
    def __init__(self, device: SimulatedStimulator, wire: _Wire, log: TrafficLog) -> None:
        self.device, self.wire, self.log = device, wire, log
        self.buf = b""
        self.t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def feed(self, data: bytes) -> None:
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        for raw in lines:
            text = raw.decode("ascii", "replace").strip("\r")
            if not text.strip():
                continue
            # A pty delivers at once; the real wire takes this long for the line's bytes.
            time.sleep(self.wire.profile.link.wire_seconds(len(raw) + 1))
            self.log.record(RECEIVED, text, self.now())
            replies = self.device.handle(text, self.now())
            for reply in replies:
                self.log.record(SENT, reply, self.now())
            self.log.flush()  # a reply never leaves before its command is in the device log
            for reply in replies:
                self.wire.reply(reply)

    def tick(self) -> None:
        for line in self.device.poll(self.now()):
            self.log.record(SENT, line, self.now())
            self.wire.reply(line)


def _write_all(fd: int, data: bytes) -> None:
    while data:
        data = data[os.write(fd, data) :]


def _serve_pty(device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line editing: bytes pass as on a serial port
    print(os.ttyname(slave), flush=True)
    session = _Session(device, _Wire(profile, lambda b: _write_all(master, b)), log)
    while True:
        ready, _, _ = select.select([master], [], [], POLL_S)
        if ready:
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            session.feed(data)
        session.tick()


def _serve_tcp(
    device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog, port: int
) -> None:
    server = socket.create_server(("127.0.0.1", port))
    print(f"socket://127.0.0.1:{server.getsockname()[1]}", flush=True)
    while True:
        conn, _ = server.accept()
        log.record(EVENT, "client connected", time.monotonic())
        session = _Session(device, _Wire(profile, conn.sendall), log)
        with conn:
            while True:
                ready, _, _ = select.select([conn], [], [], POLL_S)
                if ready:
                    data = conn.recv(4096)
                    if not data:
                        break
                    session.feed(data)
                session.tick()
        device.disconnect(session.now())
        log.record(EVENT, "client gone: stimulation stopped", time.monotonic())


def serve(
    device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog, port: int | None
) -> None:
    """Serve on a new pty (``port`` None) or on 127.0.0.1:port, printing the address.

    Returns when the pty's other side is gone or on Ctrl+C; the traffic log is closed
    after, with the count of safety violations as its last line.
    """
    try:
        if port is None:
            _serve_pty(device, profile, log)
        else:
            _serve_tcp(device, profile, log, port)
    except OSError as e:
        raise DeviceError(f"cannot serve the simulated stimulator: {e}") from e
    except KeyboardInterrupt:
        pass
    finally:
        log.record(EVENT, f"exit: {len(device.violations)} safety violations", time.monotonic())
        log.close()
