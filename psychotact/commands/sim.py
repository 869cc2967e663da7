"""``psychotact sim DEVICE``: serve a simulated device over a pty or loopback TCP.

The serving is a feature of each device package (``stim.serve``, ``eskin.serve``);
the options and their checks for each device are in a private module here.
"""

from __future__ import annotations

import argparse

from psychotact.commands import _sim_hand, _sim_stimulator
from psychotact.context import Context

NAME = "sim"
HELP = "serve a simulated stimulator or e-skin hand on a pty or loopback TCP port"

DEVICES = {"stimulator": _sim_stimulator, "hand": _sim_hand}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="sim_device", metavar="DEVICE", required=True, parser_class=type(p))
    for name, module in sorted(DEVICES.items()):
        q = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(q)
        q.set_defaults(_sim=module)


def run(args: argparse.Namespace, ctx: Context) -> int:
    return int(args._sim.run(args, ctx) or 0)
