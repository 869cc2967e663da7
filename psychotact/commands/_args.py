"""Argument types the subcommands share (not a subcommand: the name starts with _)."""

from __future__ import annotations

import argparse

from psychotact.model.subject import subject_id


def subject_id_arg(text: str) -> str:
    """``--subject sub-07`` and ``--subject 07`` name the same subject; else the rule, in words."""
    try:
        return subject_id(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
