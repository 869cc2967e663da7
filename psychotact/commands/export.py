"""``psychotact export bids PATH... --out DIR``: share a study as a BIDS dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from psychotact.errors import EXIT_BAD_INPUT

if TYPE_CHECKING:
    from psychotact.config import Context

NAME = "export"
HELP = "export trial logs (and calibrations) as a BIDS dataset"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="format", metavar="FORMAT", required=True, parser_class=type(p))
    bids = sub.add_parser(
        "bids",
        help="a BIDS dataset the official validator accepts",
        description="a BIDS dataset the official validator accepts",
    )
    bids.add_argument(
        "paths",
        nargs="*",
        type=Path,
        metavar="PATH",
        help="data directories or trial logs (default: the data dir)",
    )
    bids.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="new or empty folder (or an earlier psychotact export)",
    )
    bids.add_argument("--name", default="psychotact study", help="dataset name")
    bids.add_argument(
        "--include-running",
        action="store_true",
        help="also export sessions still running (their subject locked), as they stand, "
        "marked ExportedWhileRunning in their sidecars (default: left out, with a note)",
    )
    bids.add_argument(
        "--author",
        action="append",
        default=[],
        dest="authors",
        help="an author for dataset_description.json; repeat for several (replaces "
        "the settings' [bids] authors)",
    )


def run(args: argparse.Namespace, ctx: Context) -> int:
    from psychotact.analysis.bids import export_bids, missing_lab_metadata, study_tasks
    from psychotact.analysis.loading import load_study_for_command

    paths = args.paths or [ctx.data_dir]
    study, problems = load_study_for_command(paths)
    missing = missing_lab_metadata(ctx.settings.bids, args.authors, study_tasks(study))
    if missing:  # before writing: it is about the settings, whatever the export meets
        print(
            f"note: the settings' [bids] table does not give {', '.join(missing)}: the BIDS "
            "validator will warn of each (recommended metadata only the lab can supply)",
            file=sys.stderr,
        )
    data_dirs = [p for p in paths if p.is_dir()]
    result = export_bids(
        study,
        args.out,
        data_dirs=data_dirs,
        name=args.name,
        authors=args.authors,
        include_running=args.include_running,
        lab=ctx.settings.bids,
    )
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    print(result.summary())
    return EXIT_BAD_INPUT if problems else 0
