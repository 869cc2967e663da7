"""Benchmarks: ``psychotact bench NAME``. One module per benchmark, found by discovery.

Each module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args, ctx) -> int``. A benchmark measures its baseline in the same run and
prints ratios against it; with ``--json`` it prints one JSON object instead, whose
``goals`` say each goal's value, target and whether it was met; ``--check`` makes
the command exit 1 when one is missed.
"""

from __future__ import annotations

import sys
from typing import Any

# name -> {"value": measured, "goal": target, "met": bool}; the name says the direction
Goals = dict[str, dict[str, Any]]


def goal(value: Any, target: Any, met: bool) -> dict[str, Any]:
    """One goal of a benchmark, as its JSON carries it."""
    return {"value": value, "goal": target, "met": bool(met)}


def verdict(name: str, goals: Goals, check: bool) -> int:
    """With ``--check``: 1 (and one line naming them) when a goal is missed; else 0."""
    missed = [n for n, g in goals.items() if not g["met"]]
    if check and missed:
        print(f"psychotact bench {name}: goal(s) missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0
