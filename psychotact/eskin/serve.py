"""The simulated hand serving the real frame format on a pty or TCP (``psychotact sim hand``)."""

from __future__ import annotations

import contextlib
import os
import pty
import socket
import sys
import time
import tty
from collections.abc import Sequence

from psychotact.errors import DeviceError, InputError
from psychotact.eskin.frames import encode_frames
from psychotact.eskin.simulator import SimulatedHand
from psychotact.model.protocol import Contact


def play(
    hand: SimulatedHand,
    out: Output,
    script: Sequence[tuple[str, Contact]],
    *,
    gap_s: float,
    lead_s: float,
    once: bool,
    seconds: float,
) -> None:
    """Frames in real time: still for ``lead_s``, then the script's contacts ``gap_s`` apart.

    The script repeats unless ``once``; ``seconds`` 0 plays until interrupted.
    """
    profile = hand.profile
    block = profile.sample_rate_hz // 100
    t0 = time.perf_counter()
    next_at, k = lead_s, 0
    while not seconds or hand.time_s < seconds:
        due = hand.time_s >= next_at - 0.1 and hand.idle_after_s <= hand.time_s + 0.1
        if due and (k < len(script) or not once):
            label, contact = script[k % len(script)]
            hand.schedule(contact, max(next_at, hand.time_s), label)
            print(f"{hand.time_s:8.2f} s  {label}", flush=True)
            next_at = hand.idle_after_s + gap_s
            k += 1
        first = hand.sample
        out.send(encode_frames(profile, first, hand.read(block)))
        wait = t0 + hand.sample / hand.rate - time.perf_counter()
        if wait > 0:
            time.sleep(wait)


MAX_BACKLOG = 512 * 1024  # frame bytes a slow TCP reader may have queued (about 2 s)


class _Reader:
    """One TCP client: frames wait here while it is slow; a full queue drops new frames
    (whole blocks, so the stream resyncs at a frame), never the hand's pace."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.queue = bytearray()
        self.dropped = 0

    def push(self, data: bytes) -> None:
        if len(self.queue) + len(data) > MAX_BACKLOG:
            self.dropped += len(data)
        else:
            self.queue += data
        if self.queue:
            n = self.sock.send(self.queue)  # non-blocking; OSError: the client is gone
            del self.queue[:n]


class Output:
    """Where frames go: a pty master, or every TCP client connected (frames that a slow
    client cannot take are dropped for it alone)."""

    def __init__(
        self,
        address: str,
        fd: int | None = None,
        server: socket.socket | None = None,
        keep_open: int | None = None,
    ) -> None:
        self.address, self._fd, self._server = address, fd, server
        self._readers: list[_Reader] = []
        self._slave = keep_open  # keep it open so the pty does not hang up between readers
        self._pty_rest = b""  # what of the last block the pty master did not take

    @classmethod
    def pty(cls) -> Output:
        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        return cls(os.ttyname(slave), fd=master, keep_open=slave)

    @classmethod
    def tcp(cls, port: int) -> Output:
        if not 0 <= port <= 65535:
            raise InputError(f"port {port} is not 0-65535 (0 = any free port)", where="--tcp")
        try:
            server = socket.create_server(("127.0.0.1", port))
        except OSError as e:
            raise DeviceError(f"cannot listen on 127.0.0.1:{port}: {e.strerror or e}") from e
        server.setblocking(False)
        return cls(f"socket://127.0.0.1:{server.getsockname()[1]}", server=server)

    def send(self, data: bytes) -> None:
        if self._fd is not None:
            self._send_pty(self._fd, data)
            return
        assert self._server is not None  # a TCP output
        while True:
            try:
                client, _ = self._server.accept()
            except (BlockingIOError, OSError):
                break
            client.setblocking(False)
            self._readers.append(_Reader(client))
        for reader in list(self._readers):
            try:
                reader.push(data)
            except BlockingIOError:
                continue
            except OSError:  # reset, closed: that client only
                self._readers.remove(reader)
                with contextlib.suppress(OSError):
                    reader.sock.close()

    def _send_pty(self, fd: int, data: bytes) -> None:
        """Nobody reading, or a reader too slow: bytes are lost, as on a real port, but
        only whole blocks. The rest of a block the pty took in part goes out first, so a
        starved reader sees frames missing (a sequence gap), never a frame torn in two."""
        if self._pty_rest:
            self._pty_rest = self._pty_rest[self._write_some(fd, self._pty_rest) :]
            if self._pty_rest:
                return  # still full: this block is dropped whole
        self._pty_rest = data[self._write_some(fd, data) :]

    @staticmethod
    def _write_some(fd: int, data: bytes) -> int:
        try:
            return os.write(fd, data)
        except (BlockingIOError, OSError):
            return 0

    def close(self) -> None:
        for reader in self._readers:
            with contextlib.suppress(OSError):
                reader.sock.close()
        if self._server is not None:
            self._server.close()
        if self._fd is not None:
            os.close(self._fd)
        print("simulated hand stopped", file=sys.stderr)
