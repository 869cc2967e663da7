"""``psychotact sim DEVICE``: serve a simulated device over a pty or loopback TCP.

Each simulated device lives in its own package and provides
``add_arguments(parser)`` and ``run(args, ctx) -> int`` in the module named here.
"""

from __future__ import annotations

import argparse
import importlib

from psychotact.context import Context

NAME = "sim"
HELP = "serve a simulated stimulator or e-skin hand on a pty or loopback TCP port"

# device name -> (module, help)
DEVICES: dict[str, tuple[str, str]] = {
    "stimulator": (
        "psychotact.stim.serve",
        "the Tactility stimulator (text protocol, --pty or --tcp PORT)",
    ),
    "hand": (
        "psychotact.eskin.serve",
        "the simulated e-skin hand (2 kHz frames, --pty or --tcp PORT)",
    ),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="sim_device", metavar="DEVICE", required=True, parser_class=type(p))
    for name, (module_name, help_text) in sorted(DEVICES.items()):
        module = importlib.import_module(module_name)
        q = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(q)
        q.set_defaults(_sim=module)


def run(args: argparse.Namespace, ctx: Context) -> int:
    return int(args._sim.run(args, ctx) or 0)
