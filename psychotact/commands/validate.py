"""``psychotact validate FILE...``: check protocol and mapping files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from psychotact.context import Context
from psychotact.errors import EXIT_BAD_INPUT, InputError
from psychotact.files.mappings import mapping_from_data
from psychotact.files.tomlfile import read_toml, validate_as
from psychotact.model.protocol import Protocol

NAME = "validate"
HELP = "check protocol and mapping files; one line per problem"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", type=Path, metavar="FILE")


def check_file(path: Path) -> str:
    """Validate one file; returns what it is, raises InputError otherwise."""
    data = read_toml(path)
    if "task" in data or "classes" in data:
        validate_as(Protocol, data, str(path))
        return "protocol"
    if "sensors" in data or "forearm" in data:
        mapping = mapping_from_data(data, str(path))
        warnings = mapping.warnings()
        return "mapping" + (f" ({len(warnings)} warning(s))" if warnings else "")
    raise InputError("neither a protocol (no 'task') nor a mapping (no 'sensors')", where=str(path))


def run(args: argparse.Namespace, ctx: Context) -> int:
    failed = 0
    for path in args.files:
        try:
            kind = check_file(path)
            print(f"{path}: ok ({kind})")
        except InputError as e:
            print(str(e), file=sys.stderr)
            failed += 1
    return EXIT_BAD_INPUT if failed else 0
