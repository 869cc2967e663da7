"""The simulated stimulator's TCP server under hostile clients (loopback only): resets,
endless lines and clients that never read cost nobody else anything."""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from psychotact.stim.driver import open_stimulator
from psychotact.stim.safety import Caps
from tests.waiting import wait_for

from .test_serial_transport import Served, _serve


@pytest.fixture
def tcp_sim(tmp_path: Path) -> Iterator[Served]:
    yield from _serve(tmp_path, "--tcp", "0")


def address(served: Served) -> tuple[str, int]:
    host, _, port = served.url.removeprefix("socket://").partition(":")
    assert host == "127.0.0.1"
    return host, int(port)


def ask(sock: socket.socket, line: bytes, timeout_s: float = 20.0) -> bytes:
    """Send one line, return the next line that comes back."""
    sock.settimeout(timeout_s)
    sock.sendall(line)
    got = b""
    while not got.endswith(b"\n"):
        chunk = sock.recv(4096)
        assert chunk, "the server closed the connection"
        got += chunk
    return got.splitlines()[0]


def a_driver_works(served: Served) -> None:
    with open_stimulator(served.url, caps=Caps(6.0)) as stim:
        stim.set_active({3: 1.0})
        assert stim.wait_idle(10) and not stim.state.stopped


def test_a_client_that_resets_its_connection_does_not_end_the_server(tcp_sim: Served) -> None:
    for _ in range(3):
        rude = socket.create_connection(address(tcp_sim))
        rude.sendall(b"iam TACTILITY\r\nbattery ?\r\n")
        rude.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        rude.close()  # RST, not FIN
    a_driver_works(tcp_sim)
    assert tcp_sim.proc.poll() is None


def test_an_endless_line_is_refused_and_starves_nobody(tcp_sim: Served) -> None:
    hog = socket.create_connection(address(tcp_sim))
    sent = threading.Event()

    def flood() -> None:
        block = b"x" * 65536
        for _ in range(160):  # 10 MB, no newline
            hog.sendall(block)
        sent.set()

    flooder = threading.Thread(target=flood, daemon=True)
    flooder.start()
    try:
        hog.settimeout(30)
        assert hog.recv(4096).startswith(b"Re:[] error line too long")
        a_driver_works(tcp_sim)  # served while the flood goes on
        assert wait_for(sent.is_set, 60)
        # The rest of the long line is dropped up to its newline; the next line is served.
        assert ask(hog, b"\r\niam TACTILITY\r\n").startswith(b"Re:[] ")
    finally:
        hog.close()
    assert tcp_sim.proc.poll() is None


def test_a_client_that_never_reads_is_cut_off_and_stalls_nobody(tcp_sim: Served) -> None:
    deaf = socket.create_connection(address(tcp_sim))
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        deaf.settimeout(0.5)
        queries = b"battery ?\r\n" * 2000
        cut_off = False
        for _ in range(100):  # ~2 MB of questions whose answers it never reads
            try:
                deaf.sendall(queries)
            except (ConnectionError, TimeoutError, OSError):
                cut_off = True
                break
        a_driver_works(tcp_sim)
        assert cut_off or wait_for(lambda: b"unread" in tcp_sim.log.read_bytes(), 30)
    finally:
        deaf.close()
    assert tcp_sim.proc.poll() is None
    assert wait_for(lambda: b"over 262144 bytes of replies unread" in tcp_sim.log.read_bytes())
