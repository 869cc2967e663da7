"""``psychotact sim DEVICE``: serve a simulated device over a pty or loopback TCP.

The serving is a feature of each device package (``stim.serve``, ``eskin.serve``); here
are each device's options and their checks.

``sim stimulator``: the box of :mod:`psychotact.stim.simulator`, served by
:mod:`psychotact.stim.serve`. ``sim hand``: :mod:`psychotact.eskin.serve` plays a script:
``--script fd`` plays every class of a task in order; ``--script fd:index`` one class;
several ``--script`` options play one after the other; the whole list repeats unless
``--once``. The hand is still (noise only) for ``--lead-s`` from when a reader takes its
frames (while none does, it stays still), so a reader can take its hands-off baseline
however late it connects.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from psychotact.cliargs import number, whole_number
from psychotact.config import Context
from psychotact.errors import InputError
from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import Contact
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import Caps
from psychotact.stim.serve import serve
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.traffic import TrafficLog

NAME = "sim"
HELP = "serve a simulated stimulator or e-skin hand on a pty or loopback TCP port"

Run = Callable[[argparse.Namespace, Context], int]


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="sim_device", metavar="DEVICE", required=True, parser_class=type(p))
    for name, (help_text, arguments, run_device) in sorted(DEVICES.items()):
        q = sub.add_parser(name, help=help_text, description=help_text)
        arguments(q)
        q.set_defaults(_sim=run_device)


def run(args: argparse.Namespace, ctx: Context) -> int:
    return int(args._sim(args, ctx) or 0)


def _where(p: argparse.ArgumentParser, tcp_help: str) -> None:
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--pty", action="store_true", help="serve on a new pseudo-terminal (prints its path)"
    )
    where.add_argument("--tcp", type=whole_number(0, 65535), metavar="PORT", help=tcp_help)


# -- the stimulator --------------------------------------------------------------------
def stimulator_arguments(p: argparse.ArgumentParser) -> None:
    _where(p, "serve on 127.0.0.1:PORT (0 = any free port)")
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


def run_stimulator(args: argparse.Namespace, ctx: Context) -> int:
    settings = ctx.settings
    profile = load_profile(args.profile or settings.stimulator_profile)
    cap = settings.global_cap_ma if args.cap is None else args.cap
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
        serve(device, profile, log, None if args.pty else args.tcp)
    finally:
        print(
            f"simulated stimulator: {device.lines_received} lines, "
            f"{len(device.violations)} safety violations",
            file=sys.stderr,
        )
    return 0


# -- the hand --------------------------------------------------------------------------
def hand_arguments(p: argparse.ArgumentParser) -> None:
    _where(p, "serve on 127.0.0.1:PORT (socket://127.0.0.1:PORT)")
    p.add_argument(
        "--script",
        action="append",
        default=[],
        metavar="TASK[:CLASS]",
        help="contact script from the protocol files, e.g. fd or fd:index (default: fd)",
    )
    p.add_argument(
        "--gap-s", type=number(0.0), default=1.5, help="still time between contacts (default 1.5)"
    )
    p.add_argument(
        "--lead-s",
        type=number(0.0),
        default=2.0,
        help="still time before the first contact, from when a reader takes the frames "
        "(while none does, the hand stays still; default 2)",
    )
    p.add_argument("--once", action="store_true", help="play the script once, then stay still")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--dead",
        type=whole_number(1, 64),
        nargs="*",
        default=[],
        metavar="SENSOR",
        help="sensors that give a flat signal (to see the baseline check)",
    )
    p.add_argument(
        "--noisy",
        type=whole_number(1, 64),
        nargs="*",
        default=[],
        metavar="SENSOR",
        help="sensors with ten times the noise",
    )
    p.add_argument(
        "--seconds",
        type=number(0.0),
        default=0.0,
        help="stop after this long (default: until Ctrl-C)",
    )
    p.add_argument(
        "--touches",
        type=Path,
        metavar="FILE",
        help="write each contact's touches as it is scheduled (JSON lines: per sensor its "
        "onset and release, hand seconds = frame sample number / rate)",
    )


def parse_script(items: list[str]) -> list[tuple[str, Contact]]:
    """[(label, Contact)] for ``task`` and ``task:class`` items."""
    out: list[tuple[str, Contact]] = []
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


def run_hand(args: argparse.Namespace, ctx: Context) -> int:
    # The e-skin's modules (scipy.signal) only here: the simulated box starts without them.
    from psychotact.eskin.pipeline import profile_named
    from psychotact.eskin.serve import Output, play
    from psychotact.eskin.simulator import HandNoise, SimulatedHand

    script = parse_script(args.script)
    profile = profile_named(ctx.settings.eskin_profile)
    noise = HandNoise(dead=tuple(args.dead), noisy=tuple(args.noisy))
    hand = SimulatedHand(seed=args.seed, noise=noise, profile=profile, keep_log=False)
    try:
        log = args.touches.open("w", encoding="utf-8") if args.touches else None
    except OSError as e:
        raise InputError(f"cannot write it: {e.strerror or e}", where=str(args.touches)) from None
    out = Output.pty() if args.pty else Output.tcp(args.tcp)
    print(f"simulated hand on {out.address}", flush=True)
    try:
        play(
            hand,
            out,
            script,
            gap_s=args.gap_s,
            lead_s=args.lead_s,
            once=args.once,
            seconds=args.seconds,
            touches=log,
        )
    except KeyboardInterrupt:
        pass
    finally:
        out.close()
        if log is not None:
            log.close()
    return 0


DEVICES: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Run]] = {
    "stimulator": (
        "the Tactility stimulator (text protocol, --pty or --tcp PORT)",
        stimulator_arguments,
        run_stimulator,
    ),
    "hand": (
        "the simulated e-skin hand (2 kHz frames, --pty or --tcp PORT)",
        hand_arguments,
        run_hand,
    ),
}
