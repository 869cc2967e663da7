"""``psychotact subject new|list``: pseudonymous subjects in the data directory."""

from __future__ import annotations

import argparse

from psychotact.context import Context
from psychotact.errors import InputError
from psychotact.files.subjects import SubjectStore
from psychotact.files.tomlfile import validate_as
from psychotact.model.subject import Subject

NAME = "subject"
HELP = "create or list pseudonymous subjects"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(
        dest="subject_command", metavar="ACTION", required=True, parser_class=type(p)
    )
    new = sub.add_parser("new", help="create a subject with a copy of the default mapping")
    new.add_argument("id", metavar="ID", help="pseudonymous id, letters and digits (e.g. 07)")
    new.add_argument("--age", type=int)
    new.add_argument("--sex", choices=["M", "F", "O", "n/a"])
    new.add_argument("--handedness", choices=["R", "L", "A", "n/a"])
    new.add_argument("--notes", default="")
    sub.add_parser("list", help="list subjects")


def run(args: argparse.Namespace, ctx: Context) -> int:
    store = SubjectStore(ctx.data_dir)
    if args.subject_command == "list":
        ids = store.ids()
        if not ids:
            print(f"no subjects in {store.data_dir}")
        for sid in ids:
            print(sid)
        return 0
    fields = {k: getattr(args, k) for k in ("id", "age", "sex", "handedness", "notes")}
    subject = validate_as(Subject, {k: v for k, v in fields.items() if v is not None}, "subject")
    if not subject.id:
        raise InputError("subject id is empty")
    folder = store.create(subject)
    print(f"created {folder}")
    return 0
