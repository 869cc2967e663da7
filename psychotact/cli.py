"""The command line: global options, then one subcommand per module in ``commands/``.

Each module in ``psychotact.commands`` defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args, ctx) -> int``; it is found by
discovery, so adding a subcommand touches no shared file. Exit codes:
0 ok, 2 bad input or usage, 3 device problem, 130 interrupted (Ctrl+C);
after SIGHUP, SIGQUIT or SIGTERM 128 + the signal's number (129, 131, 143),
once stimulation has stopped (``psychotact.signals``).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import logging
import os
import pkgutil
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import ModuleType
from typing import NoReturn

from psychotact import __version__, commands, debuglog
from psychotact.cliargs import make_numbers_safe
from psychotact.config import Context, given_settings_file, load_settings
from psychotact.errors import EXIT_BAD_INPUT, PsychotactError
from psychotact.signals import interrupted_exit_code, interrupted_message, stop_on_signals

_NOT_WRITABLE = (errno.EACCES, errno.EPERM, errno.EROFS)
# A write the disk refused (full, over a quota, over a file-size limit): exit 1, as for the
# session's own files; commands that drive a stimulator stop it before they get here.
_WRITE_REFUSED = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, like every bad input
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(  # type: ignore[override]  # typeshed: overloads
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        ns, extras = super().parse_known_args(args, namespace)
        if extras and not hasattr(ns, "_unrecognized_by"):  # the innermost subcommand's
            ns._unrecognized_by = self
        return ns, extras

    def parse_args(  # type: ignore[override]  # typeshed: overloads
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        ns, extras = self.parse_known_args(args, namespace)
        if extras:  # named by the subcommand that did not know them, and its --help
            getattr(ns, "_unrecognized_by", self).error(
                f"unrecognized arguments: {' '.join(extras)}"
            )
        return ns


def command_modules() -> list[ModuleType]:
    mods = [
        importlib.import_module(f"{commands.__name__}.{info.name}")
        for info in pkgutil.iter_modules(commands.__path__)
        if not info.name.startswith("_")
    ]
    return sorted(mods, key=lambda m: m.NAME)


def build_parser(commands_used: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The whole command line. With ``commands_used`` (the words of an invocation), only
    those commands get their options: the others are listed by name and help, and what
    their options need (the e-skin's scipy, the benchmarks, Textual) is not imported:
    every ``psychotact`` process starts in a fraction of the time (the simulated box,
    the stim command, ``--help``)."""
    used = None if commands_used is None else set(commands_used)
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
        help="the settings file, which must exist (default: $PSYCHOTACT_CONFIG, else "
        "~/.config/psychotact/settings.toml, where a missing file means the defaults)",
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="also print what caused a failure (tracebacks) on the terminal; it is always "
        "in the data folder's logs/psychotact.log",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        if used is None or mod.NAME in used:
            mod.add_arguments(p)
        p.set_defaults(_module=mod)
    make_numbers_safe(parser)  # no flag takes nan or inf; seeds are 0 to 2**32 - 1
    return parser


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def misplaced_option(
    parser: argparse.ArgumentParser,
    argv: Sequence[str],
    whole: Callable[[], argparse.ArgumentParser] | None = None,
) -> str | None:
    """A command's option given before any command (``psychotact --stimulator URL``):
    where it goes, in one line. argparse took its value for the command ("invalid choice:
    'sim://'"), which said nothing of the flag. ``whole`` builds the parser with every
    command's options when ``parser`` was built for one invocation's commands only."""
    commands = _commands(parser)
    takes_value = {
        o: a.nargs != 0 for a in parser._actions for o in a.option_strings
    }  # the global options: --data-dir DIR, --debug
    tokens = iter(argv)
    for token in tokens:
        if token in commands or token == "--" or not token.startswith("-"):
            return None  # a command (or a value argparse will judge) comes first
        flag = token.partition("=")[0]
        if flag in takes_value:
            if takes_value[flag] and "=" not in token:
                next(tokens, None)
            continue
        if whole is not None:  # which command takes the flag: every command's options
            commands = _commands(whole())
        users = sorted(n for n, p in commands.items() if flag in p._option_string_actions)
        if not users:
            return None  # not an option of any command: argparse says so
        first = "app" if "app" in users else users[0]
        action = commands[first]._option_string_actions[flag]
        metavar = action.metavar or (action.dest.upper() if action.nargs != 0 else "")
        example = f"psychotact {first} {flag} {metavar}".rstrip()
        others = [n for n in users if n != first]
        also = f" ({', '.join(others)} take it too)" if others else ""
        return f"{flag} is an option of a command and goes after it: {example}{also}"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(given)
    if (misplaced := misplaced_option(parser, given, build_parser)) is not None:
        parser.exit(EXIT_BAD_INPUT, f"{parser.prog}: error: {misplaced}\n")
    args = parser.parse_args(argv)
    try:
        return _run(args, argv)
    finally:
        debuglog.stop()


def _run(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    log = debuglog.setup(None, args.debug)  # until the data folder is known
    # Ctrl+C, SIGTERM, SIGHUP and SIGQUIT unwind every `with` around a stimulator (stim off).
    with stop_on_signals():
        try:
            config = given_settings_file(args.config) if args.config is not None else None
            settings = load_settings(config, data_dir=args.data_dir)
            log = debuglog.setup(settings.data_dir, args.debug)
            log.debug(
                "psychotact %s: %s", __version__, " ".join(sys.argv[1:] if argv is None else argv)
            )
            ctx = Context(settings=settings)
            module = getattr(args, "_module", None)
            if module is None:
                from psychotact.commands import app

                return app.run(args, ctx)
            return int(module.run(args, ctx) or 0)
        except PsychotactError as e:
            # the user's one line; the log keeps the chain (a bad input only with --debug)
            level = logging.DEBUG if e.exit_code == EXIT_BAD_INPUT else logging.ERROR
            log.log(level, "%s", e, exc_info=e)
            _say(f"psychotact: {e}")
            return e.exit_code
        except KeyboardInterrupt as e:
            log.info("%s", interrupted_message(e), exc_info=args.debug)
            _say(f"psychotact: {interrupted_message(e)}")
            return interrupted_exit_code(e)
        except OSError as e:
            if e.errno in _WRITE_REFUSED:
                code = errno.errorcode[e.errno]
                log.error("cannot write %s", e.filename, exc_info=e)
                _say(f"psychotact: cannot write {e.filename or 'a file'}: {e.strerror} ({code})")
                return 1
            if e.errno not in _NOT_WRITABLE:
                raise
            # reads go through read_toml (one line already): what is left is a write
            why = "read-only file system" if e.errno == errno.EROFS else "permission denied"
            log.debug("cannot write %s", e.filename, exc_info=e)
            _say(f"psychotact: cannot write {e.filename or 'a file'}: {why}")
            return EXIT_BAD_INPUT
        except Exception:
            log.critical("crashed", exc_info=True)  # a bug: the traceback follows as well
            raise


def _say(line: str) -> None:
    # After SIGHUP the terminal may be gone: a failed write must not turn into a traceback.
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr)


def entry() -> None:
    code = main()
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        # the terminal went away (SIGHUP, a closed pipe): exit with our code, not 120
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(code)
