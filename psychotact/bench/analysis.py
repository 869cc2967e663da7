"""``psychotact bench analysis``: the full analysis against a plain pandas read, same run.

A generated study (default 1,000 subjects x 5 tasks x 3 phases, 17 presentations per
class and phase: about 1 M rows in 5,000 files) is written to a temporary folder. The
baseline reads every file with ``pandas.read_csv`` and concatenates them; the analysis
loads and checks the same files and computes every table (figures excluded). Goal: the
analysis within 3x the baseline.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from psychotact.bench import goal
from psychotact.bench import verdict as bench_verdict

GOAL_RATIO = 3.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subjects", type=int, default=1000, help="simulated subjects (default 1000)")
    p.add_argument(
        "--repetitions",
        type=int,
        default=17,
        help="presentations per class and phase (default 17, about 1 M rows)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--keep",
        type=Path,
        default=None,
        help="write the study here and keep it (default: a temporary folder)",
    )


NAME = "analysis"
HELP = "analyse a generated 1,000-subject study against a plain pandas read of its files"


def _baseline_read(files: list[Path]) -> int:
    import pandas as pd

    frame = pd.concat([pd.read_csv(f, sep="\t") for f in files], ignore_index=True)
    return len(frame)


def _measure(root: Path, args: argparse.Namespace) -> dict[str, Any]:
    from psychotact.analysis.loading import find_logs, load_study
    from psychotact.analysis.synthetic import generate_study
    from psychotact.analysis.tables import analyze

    t0 = time.perf_counter()
    generate_study(root, args.subjects, seed=args.seed, repetitions=args.repetitions)
    generate_s = time.perf_counter() - t0
    files, _ = find_logs([root])
    # Warm both paths once on a few files so neither pays the import cost in its timing.
    _baseline_read(files[:5])
    load_study(files[:5])

    t0 = time.perf_counter()
    rows = _baseline_read(files)
    read_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    study = load_study([root])
    load_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    result = analyze(study.trials)
    analyze_s = time.perf_counter() - t1
    total_s = load_s + analyze_s
    ratio = total_s / read_s
    return {
        "benchmark": NAME,
        "subjects": args.subjects,
        "files": len(files),
        "rows": rows,
        "rows_loaded": len(study.trials),
        "problems": len(study.problems),
        "tasks": len(result.summary),
        "generate_s": round(generate_s, 3),
        "baseline_read_s": round(read_s, 3),
        "load_s": round(load_s, 3),
        "analyze_s": round(analyze_s, 3),
        "analysis_total_s": round(total_s, 3),
        "ratio": round(ratio, 3),
        "goal_ratio": GOAL_RATIO,
        "ok": ratio <= GOAL_RATIO,
        "goals": {"ratio_to_read_at_most": goal(round(ratio, 3), GOAL_RATIO, ratio <= GOAL_RATIO)},
    }


def run(args: argparse.Namespace, ctx: object) -> int:
    from psychotact.errors import InputError

    if args.subjects < 1 or args.repetitions < 1:
        raise InputError("--subjects and --repetitions must be at least 1")
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        figures = _measure(args.keep, args)
    else:
        with tempfile.TemporaryDirectory(prefix="psychotact-bench-") as tmp:
            figures = _measure(Path(tmp), args)
    if args.json:
        print(json.dumps(figures))
    else:
        print(
            f"study: {figures['subjects']} subjects, {figures['files']} files, "
            f"{figures['rows']} rows (generated in {figures['generate_s']} s)"
        )
        print(f"baseline  pandas read + concat : {figures['baseline_read_s']:8.3f} s")
        print(f"analysis  load + check         : {figures['load_s']:8.3f} s")
        print(f"          metrics and tables   : {figures['analyze_s']:8.3f} s")
        print(f"          total                : {figures['analysis_total_s']:8.3f} s")
        verdict = "within" if figures["ok"] else "NOT within"
        print(f"ratio {figures['ratio']:.2f}x the read ({verdict} the {GOAL_RATIO:.0f}x goal)")
    return bench_verdict(NAME, figures["goals"], args.check)
