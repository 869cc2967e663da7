"""``psychotact sim hand``: the simulated hand serving the real frame format on a pty or TCP.

Scripts: ``--script fd`` plays every class of a task in order; ``--script
fd:index`` one class; several ``--script`` options play one after the other;
the whole list repeats unless ``--once``. The hand is still (noise only) for
``--lead-s`` first, so a reader can take its hands-off baseline.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

NAME = "hand"
HELP = "the simulated e-skin hand (64 piezo sensors, 2 kHz frames)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--pty", action="store_true", help="serve on a new pseudo-terminal (prints its path)"
    )
    where.add_argument(
        "--tcp", type=int, metavar="PORT", help="serve on 127.0.0.1:PORT (socket://127.0.0.1:PORT)"
    )
    p.add_argument(
        "--script",
        action="append",
        default=[],
        metavar="TASK[:CLASS]",
        help="contact script from the protocol files, e.g. fd or fd:index (default: fd)",
    )
    p.add_argument(
        "--gap-s", type=float, default=1.5, help="still time between contacts (default 1.5)"
    )
    p.add_argument(
        "--lead-s", type=float, default=2.0, help="still time before the first contact (default 2)"
    )
    p.add_argument("--once", action="store_true", help="play the script once, then stay still")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--dead",
        type=int,
        nargs="*",
        default=[],
        metavar="SENSOR",
        help="sensors that give a flat signal (to see the baseline check)",
    )
    p.add_argument(
        "--noisy",
        type=int,
        nargs="*",
        default=[],
        metavar="SENSOR",
        help="sensors with ten times the noise",
    )
    p.add_argument(
        "--seconds", type=float, default=0.0, help="stop after this long (default: until Ctrl-C)"
    )


def parse_script(items: list[str]) -> list[tuple[str, object]]:
    """[(label, Contact)] for ``task`` and ``task:class`` items."""
    from psychotact.errors import InputError
    from psychotact.files.protocols import protocol_for

    out: list[tuple[str, object]] = []
    for item in items or ["fd"]:
        task, _, cls = item.partition(":")
        protocol = protocol_for(task)
        if cls:
            try:
                chosen = [protocol.stim_class(cls)]
            except KeyError:
                known = ", ".join(protocol.class_ids)
                raise InputError(
                    f"{protocol.task.value} has no class {cls!r} (classes: {known})",
                    where="--script",
                ) from None
        else:
            chosen = list(protocol.classes)
        out.extend((f"{protocol.task.value}:{c.id}", c.contact) for c in chosen)
    return out


def run(args: argparse.Namespace, ctx) -> int:
    from psychotact.errors import InputError
    from psychotact.eskin.frames import encode_frames, profile_named
    from psychotact.eskin.simulator import HandNoise, SimulatedHand

    script = parse_script(args.script)
    if args.gap_s < 0 or args.lead_s < 0 or args.seconds < 0:
        raise InputError("--gap-s, --lead-s and --seconds must be >= 0")
    profile = profile_named(ctx.settings.eskin_profile)
    bad = [x for x in [*args.dead, *args.noisy] if not 1 <= x <= 64]
    if bad:
        raise InputError(f"unknown sensor(s) {bad} (sensors are 1-64)", where="--dead/--noisy")
    noise = HandNoise(dead=tuple(args.dead), noisy=tuple(args.noisy))
    hand = SimulatedHand(seed=args.seed, noise=noise, profile=profile, keep_log=False)
    out = _Output.pty() if args.pty else _Output.tcp(args.tcp)
    print(f"simulated hand on {out.address}", flush=True)
    block = profile.sample_rate_hz // 100
    t0 = time.perf_counter()
    next_at, k = args.lead_s, 0
    try:
        while not args.seconds or hand.time_s < args.seconds:
            due = hand.time_s >= next_at - 0.1 and hand.idle_after_s <= hand.time_s + 0.1
            if due and (k < len(script) or not args.once):
                label, contact = script[k % len(script)]
                hand.schedule(contact, max(next_at, hand.time_s), label)  # type: ignore[arg-type]
                print(f"{hand.time_s:8.2f} s  {label}", flush=True)
                next_at = hand.idle_after_s + args.gap_s
                k += 1
            first = hand.sample
            out.send(encode_frames(profile, first, hand.read(block)))
            wait = t0 + hand.sample / hand.rate - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
    except KeyboardInterrupt:
        pass
    finally:
        out.close()
    return 0


class _Output:
    """Where frames go: a pty master, or the one TCP client connected (frames dropped meanwhile)."""

    def __init__(self, address: str, fd: int | None = None, server=None) -> None:
        self.address, self._fd, self._server, self._client = address, fd, server, None

    @classmethod
    def pty(cls) -> _Output:
        import pty
        import tty

        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        out = cls(os.ttyname(slave), fd=master)
        out._slave = slave  # keep it open so the pty does not hang up between readers
        return out

    @classmethod
    def tcp(cls, port: int) -> _Output:
        import socket

        from psychotact.errors import DeviceError, InputError

        if not 0 <= port <= 65535:
            raise InputError(f"port {port} is not 0-65535 (0 = any free port)", where="--tcp")
        try:
            server = socket.create_server(("127.0.0.1", port))
        except OSError as e:
            raise DeviceError(f"cannot listen on 127.0.0.1:{port}: {e.strerror or e}") from None
        server.setblocking(False)
        return cls(f"socket://127.0.0.1:{server.getsockname()[1]}", server=server)

    def send(self, data: bytes) -> None:
        if self._fd is not None:
            # nobody reading: the bytes are lost, as on a real port
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(self._fd, data)
            return
        if self._client is None:
            try:
                self._client, _ = self._server.accept()
                self._client.setblocking(True)
            except BlockingIOError:
                return
        try:
            self._client.sendall(data)
        except OSError:
            self._client.close()
            self._client = None

    def close(self) -> None:
        for thing in (self._client, self._server):
            if thing is not None:
                thing.close()
        if self._fd is not None:
            os.close(self._fd)
        print("simulated hand stopped", file=sys.stderr)
