"""``psychotact sim stimulator``: the simulated box on a pty or a loopback TCP port.

The real serial transport then talks to it exactly as to the Bluetooth SPP port:
``psychotact stim --stimulator /dev/pts/N info`` or ``socket://127.0.0.1:PORT``.
Replies leave after the wire time of the profile's baud rate, so timing is realistic.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import socket
import sys
import time
import tty
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from psychotact.errors import DeviceError, InputError
from psychotact.stim.profile import DeviceProfile, load_profile
from psychotact.stim.safety import Caps
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.traffic import EVENT, RECEIVED, SENT, TrafficLog

if TYPE_CHECKING:
    from psychotact.context import Context

POLL_S = 0.05


def add_arguments(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--pty", action="store_true", help="serve on a new pseudo-terminal (prints its path)"
    )
    where.add_argument(
        "--tcp", type=int, metavar="PORT", help="serve on 127.0.0.1:PORT (0 = any free port)"
    )
    p.add_argument(
        "--profile", default=None, help="device profile name or .toml path (default: settings)"
    )
    p.add_argument(
        "--cap",
        type=float,
        default=None,
        metavar="MA",
        help="the cap to count violations against (default: settings global_cap_ma)",
    )
    p.add_argument(
        "--replace-unlisted",
        action="store_true",
        help="pads left out of a velec redefinition are dropped (default: kept)",
    )
    p.add_argument(
        "--heartbeat-s", type=float, default=5.0, help="seconds between unsolicited lines (0: none)"
    )
    p.add_argument("--log", type=Path, default=None, help="write the device-side traffic log here")
    p.add_argument("--seed", type=int, default=0, help="seed of the unsolicited lines' timing")
    p.add_argument(
        "--strict",
        action="store_true",
        help="answer an error to commands about a velec that was never defined",
    )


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


def _serve_pty(device: SimulatedStimulator, profile: DeviceProfile, log: TrafficLog) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line editing: bytes pass as on a serial port
    print(os.ttyname(slave), flush=True)
    session = _Session(device, _Wire(profile, lambda b: os.write(master, b)), log)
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


def run(args: argparse.Namespace, ctx: Context) -> int:
    settings = ctx.settings
    profile = load_profile(args.profile or settings.stimulator_profile)
    cap = settings.global_cap_ma if args.cap is None else args.cap
    if args.tcp is not None and not 0 <= args.tcp <= 65535:
        raise InputError(f"port {args.tcp} is outside 0-65535", where="--tcp")
    device = SimulatedStimulator(
        profile,
        Caps(global_cap_ma=cap),
        keep_unlisted=not args.replace_unlisted,
        heartbeat_s=args.heartbeat_s or None,
        seed=args.seed,
        strict=args.strict,
    )
    log = TrafficLog(args.log)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        if args.pty:
            _serve_pty(device, profile, log)
        else:
            _serve_tcp(device, profile, log, args.tcp)
    except OSError as e:
        raise DeviceError(f"cannot serve the simulated stimulator: {e}") from None
    except KeyboardInterrupt:
        pass
    finally:
        log.record(EVENT, f"exit: {len(device.violations)} safety violations", time.monotonic())
        log.close()
        print(
            f"simulated stimulator: {device.lines_received} lines, "
            f"{len(device.violations)} safety violations",
            file=sys.stderr,
        )
    return 0
