"""``psychotact subject-view``: the subject's own screen of a running session (never the answer)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psychotact.commands._args import subject_id_arg

if TYPE_CHECKING:
    from psychotact.context import Context

NAME = "subject-view"
HELP = "the subject's screen of the session running on this data folder (for a second display)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--subject",
        metavar="ID",
        type=subject_id_arg,
        help="which session, when several are running",
    )
    p.add_argument(
        "--plain",
        action="store_true",
        help="print one JSON line per change of what the subject sees "
        "(t, phase, trial, total, text, pads, sensors), for screen readers, logs and tests",
    )
    p.add_argument(
        "--wait", action="store_true", help="wait for a session to start instead of failing"
    )


def run(args: argparse.Namespace, ctx: Context) -> int:
    import sys

    from psychotact.subjectview import client, wire

    data_dir = ctx.settings.data_dir
    subject: str | None = args.subject
    if args.wait:
        path = client.wait_for_socket(data_dir, subject)
    else:
        path = client.find_socket(data_dir, subject)
    if args.plain:
        try:
            reason = client.run_plain(path)
        except BrokenPipeError:  # the reader went away (| head): nothing left to say
            return 0
        print(f"psychotact: {reason}", file=sys.stderr)
        return 0
    from psychotact.subjectview.app import SubjectViewApp, mapping_for

    app = SubjectViewApp(
        lambda: client.messages(path), mapping_for(data_dir, wire.subject_of(path))
    )
    app.run()
    return app.return_code or 0
