"""The simulated box served on a pty or a loopback TCP port (``psychotact sim stimulator``).

The real serial transport then talks to it exactly as to the Bluetooth SPP port:
``psychotact stim --stimulator /dev/pts/N info`` or ``socket://127.0.0.1:PORT``.
Replies leave after the wire time of the profile's baud rate, so timing is realistic.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time
import tty
from collections import deque
from collections.abc import Callable

from psychotact.errors import DeviceError
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.traffic import EVENT, RECEIVED, SENT, TrafficLog

POLL_S = 0.05
MAX_LINE = 8192  # bytes; the longest real command (a full 64-pad definition) is ~1.5 kB
MAX_BACKLOG = 256 * 1024  # unread reply bytes a peer may hold before it is cut off
TURN_LINES = 16  # lines of one peer handled before the next peer's turn
MAX_PENDING = 256  # a peer this far behind is not read from until it catches up


class _Client:
    """One peer: its partial line, its replies waiting for their wire time, its backlog.

    Lines longer than ``MAX_LINE`` are answered with one error and dropped up to their
    newline; a peer whose unread replies pass ``MAX_BACKLOG`` bytes is cut off. Neither
    can slow the box down for anyone else.
    """

    def __init__(self, name: str, send: Callable[[bytes], int], profile: DeviceProfile) -> None:
        self.name = name
        self._send = send
        self.profile = profile
        self.buf = bytearray()
        self.discarding = False  # inside an over-long line: drop up to its newline
        self.out: deque[tuple[float, bytes]] = deque()  # (due, bytes) in order
        self.backlog = 0
        self.free_at = 0.0
        self.blocked = False  # the peer's buffers are full: wait until it can take more
        self.pending: deque[tuple[float, str | None]] = deque()  # (arrival, line) to handle

    def lines(self, data: bytes) -> list[str | None]:
        """Complete lines in ``data`` (None: an over-long line was dropped)."""
        out: list[str | None] = []
        start = 0
        while True:
            end = data.find(b"\n", start)
            chunk = data[start:] if end < 0 else data[start:end]
            if self.discarding:
                if end >= 0:
                    self.discarding = False
            else:
                self.buf += chunk
                if len(self.buf) > MAX_LINE:
                    self.buf.clear()
                    out.append(None)
                    self.discarding = end < 0
                elif end >= 0:
                    out.append(self.buf.decode("ascii", "replace").strip("\r"))
                    self.buf.clear()
            if end < 0:
                return out
            start = end + 1

    def queue(self, line: str, ready: float) -> None:
        """Send ``line`` once its bytes would have crossed the wire (from ``ready`` on)."""
        data = (line + self.profile.link.line_ending).encode("ascii")
        start = max(ready, self.free_at)
        self.free_at = start + self.profile.link.wire_seconds(len(data))
        self.out.append((self.free_at, data))
        self.backlog += len(data)

    @property
    def overrun(self) -> bool:
        return self.backlog > MAX_BACKLOG

    def next_due(self) -> float | None:
        return self.out[0][0] if self.out and not self.blocked else None

    def flush(self, now: float) -> None:
        """Send what is due, without blocking (raises OSError if the peer is gone)."""
        self.blocked = False
        while self.out and self.out[0][0] <= now:
            due, data = self.out[0]
            try:
                n = self._send(data)
            except BlockingIOError:
                n = 0
            self.backlog -= n
            if n < len(data):
                self.out[0] = (due, data[n:])
                self.blocked = True
                return
            self.out.popleft()


class _Box:
    """The one simulated box and whoever talks to it. The last peer to identify owns the
    box's session: when it goes, stimulation stops (an SPP drop); others come and go."""

    def __init__(self, device: SimulatedStimulator, log: TrafficLog) -> None:
        self.device, self.log = device, log
        self.t0 = time.monotonic()
        self.owner: _Client | None = None

    def now(self) -> float:
        return time.monotonic() - self.t0

    def feed(self, client: _Client, data: bytes) -> None:
        arrived = time.monotonic()
        client.pending.extend((arrived, text) for text in client.lines(data))

    def turn(self, client: _Client) -> None:
        """Handle a few of the peer's lines: a flood from one peer delays no other."""
        link = client.profile.link
        identify = client.profile.handshake.identify
        for _ in range(min(TURN_LINES, len(client.pending))):
            arrived, text = client.pending.popleft()
            if text is None:
                self.log.record(
                    EVENT, f"{client.name}: line over {MAX_LINE} bytes dropped", self.now()
                )
                client.queue(
                    f"{client.profile.encoding.reply_prefix}[] error line too long", arrived
                )
                continue
            if not text.strip():
                continue
            # The real wire takes this long for the line's bytes (a pty delivers at once).
            ready = arrived + link.wire_seconds(len(text) + 2)
            self.log.record(RECEIVED, text, self.now())
            replies = self.device.handle(text, self.now())
            if text.rpartition("] ")[2] == identify and self.device.identified:
                self.owner = client
            for reply in replies:
                self.log.record(SENT, reply, self.now())
                client.queue(reply, ready)
        # A reply never leaves before its command is in the device log.
        self.log.flush()

    def tick(self) -> None:
        lines = self.device.poll(self.now())
        for line in lines:
            self.log.record(SENT, line, self.now())
            if self.owner is not None:
                self.owner.queue(line, time.monotonic())

    def gone(self, client: _Client, why: str) -> None:
        if client is self.owner:
            self.owner = None
            self.device.disconnect(self.now())
            self.log.record(EVENT, f"client gone: stimulation stopped ({why})", self.now())
        else:
            self.log.record(EVENT, f"client gone ({why})", self.now())


def _wait_s(clients: list[_Client]) -> float:
    if any(c.pending for c in clients):
        return 0.0
    due = [d for c in clients if (d := c.next_due()) is not None]
    return max(0.0, min([POLL_S, *(d - time.monotonic() for d in due)]))


def _serve_pty(device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line editing: bytes pass as on a serial port
    os.set_blocking(master, False)
    print(os.ttyname(slave), flush=True)
    box = _Box(device, log)
    peer = _Client("pty", lambda b: os.write(master, b), profile)
    box.owner = peer
    while True:
        blocked = [master] if peer.blocked else []
        reading = [master] if len(peer.pending) < MAX_PENDING else []
        ready, _, _ = select.select(reading, blocked, [], _wait_s([peer]))
        if ready:
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                data = b""
            except OSError:
                return
            box.feed(peer, data)
        box.owner = peer
        box.turn(peer)
        box.tick()
        try:
            peer.flush(time.monotonic())
        except OSError:
            return
        if peer.overrun:  # nobody reads the pty: what a real port would drop, dropped
            peer.out.clear()
            peer.backlog = 0


def _serve_tcp(
    device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog, port: int
) -> None:
    server = socket.create_server(("127.0.0.1", port))
    server.setblocking(False)
    print(f"socket://127.0.0.1:{server.getsockname()[1]}", flush=True)
    box = _Box(device, log)
    peers: dict[socket.socket, _Client] = {}

    def drop(conn: socket.socket, why: str) -> None:
        client = peers.pop(conn)
        with contextlib.suppress(OSError):
            conn.close()
        box.gone(client, why)

    while True:
        clients = list(peers.values())
        blocked = [conn for conn, c in peers.items() if c.blocked]
        reading = [conn for conn, c in peers.items() if len(c.pending) < MAX_PENDING]
        ready, _, _ = select.select([server, *reading], blocked, [], _wait_s(clients))
        for sock in ready:
            if sock is server:
                try:
                    conn, addr = server.accept()
                except OSError:
                    continue
                conn.setblocking(False)
                peers[conn] = _Client(f"{addr[0]}:{addr[1]}", conn.send, profile)
                log.record(EVENT, f"client {addr[0]}:{addr[1]} connected", box.now())
                continue
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                continue
            except OSError as e:  # reset by the peer, or worse: that peer only
                drop(sock, e.strerror or type(e).__name__)
                continue
            if not data:
                drop(sock, "closed")
                continue
            box.feed(peers[sock], data)
        for client in list(peers.values()):
            box.turn(client)
        box.tick()
        now = time.monotonic()
        for conn, client in list(peers.items()):
            try:
                client.flush(now)
            except OSError as e:
                drop(conn, e.strerror or type(e).__name__)
                continue
            if client.overrun:
                drop(conn, f"over {MAX_BACKLOG} bytes of replies unread")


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
