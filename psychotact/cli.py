"""The command line: global options, then one subcommand per module in ``commands/``.

Each module in ``psychotact.commands`` defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args, ctx) -> int``; it is found by
discovery, so adding a subcommand touches no shared file. Exit codes:
0 ok, 2 bad input or usage, 3 device problem, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from psychotact import __version__, commands
from psychotact.config import load_settings
from psychotact.context import Context
from psychotact.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, PsychotactError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every bad input
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def command_modules() -> list[ModuleType]:
    mods = [
        importlib.import_module(f"{commands.__name__}.{info.name}")
        for info in pkgutil.iter_modules(commands.__path__)
        if not info.name.startswith("_")
    ]
    return sorted(mods, key=lambda m: m.NAME)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="psychotact",
        description="Electrotactile psychophysics for upper-limb prosthetics. "
        "Without a subcommand, opens the app.",
    )
    parser.add_argument("--version", action="version", version=f"psychotact {__version__}")
    parser.add_argument(
        "--data-dir",
        type=Path,
        help="the data directory (default: $PSYCHOTACT_DATA_DIR, the settings' data_dir, "
        "a clone's subjects/, else the user data folder; psychotact doctor shows it)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        help="the settings file (default: ~/.config/psychotact/settings.toml)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        settings = load_settings(args.config, data_dir=args.data_dir)
        ctx = Context(settings=settings)
        module = getattr(args, "_module", None)
        if module is None:
            from psychotact.commands import app

            return app.run(args, ctx)
        return int(module.run(args, ctx) or 0)
    except PsychotactError as e:
        print(f"psychotact: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("psychotact: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def entry() -> None:
    sys.exit(main())
