"""``psychotact calibrate --subject ID``: thresholds and intensity matching on every pad.

Without ``--observer`` it opens the calibration screen. With ``--observer
sim[:SEED]`` it runs headless: every presentation still goes through the
stimulator driver, and a simulated observer answers from the amplitude the
stimulator delivered. An interrupted calibration resumes where it stopped
(``calibration/in-progress.jsonl``); ``--restart`` sets it aside instead.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

NAME = "calibrate"
HELP = "calibrate a subject's pads: method-of-limits thresholds, then intensity matching"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subject", required=True, metavar="ID", help="the subject to calibrate")
    p.add_argument("--stimulator", metavar="URL", help="stimulator URL (default: the settings')")
    p.add_argument("--observer", metavar="sim[:SEED]",
                   help="answer with a simulated observer, headless, instead of opening the screen")
    p.add_argument("--preset", choices=["classic", "fast"], default=None,
                   help="classic (the thesis's method of limits, default) or fast")
    p.add_argument("--order", choices=["electrode", "shuffled"], default="electrode",
                   help="pad order: electrode by electrode, or shuffled (default electrode)")
    p.add_argument("--order-seed", type=int, default=0, help="seed of the shuffled order")
    p.add_argument("--stimulus-ms", type=int, default=None,
                   help="pulse train per presentation (default 1000; 40 with --observer)")
    p.add_argument("--task", metavar="TASK",
                   help="take pulse width and frequency from this task's protocol "
                        "(default: the ones all protocols share, 100 µs at 30 Hz)")
    p.add_argument("--restart", action="store_true",
                   help="set an interrupted calibration aside and start afresh")
    p.add_argument("--fresh-caps", action="store_true",
                   help="ignore caps lowered by discomfort in the current calibration")
    p.add_argument("--traffic-log", metavar="FILE", help="log every stimulator command and reply")


def run(args: argparse.Namespace, ctx: Any) -> int:
    from psychotact.calibration import journal as journal_mod
    from psychotact.calibration.live import prepare, protocol_stimulation
    from psychotact.calibration.observer import parse_observer
    from psychotact.calibration.run import Order
    from psychotact.calibration.store import StimulationSettings
    from psychotact.errors import InputError
    from psychotact.files.subjects import SubjectStore
    from psychotact.stim.profile import load_profile

    store = SubjectStore(ctx.data_dir)
    store.load(args.subject)
    settings = ctx.settings
    if args.stimulator:
        settings = settings.model_copy(update={"stimulator": args.stimulator})
    seed = parse_observer(args.observer) if args.observer else None
    stimulus_ms = args.stimulus_ms or (40 if seed is not None else 1000)
    if not 10 <= stimulus_ms <= 10_000:
        raise InputError(f"--stimulus-ms {stimulus_ms} is outside 10-10000 ms")
    profile = load_profile(settings.stimulator_profile)
    folder = store.folder(args.subject)
    path = journal_mod.journal_path(folder)
    if path.exists() and args.restart:
        print(f"set aside the interrupted calibration as {journal_mod.set_aside(path)}")
    if path.exists():
        plan, entries = journal_mod.read(path)
        if plan.subject != args.subject:
            raise InputError(f"journal is for subject {plan.subject!r}", where=str(path))
        wanted = f"sim:{seed}" if seed is not None else ""
        if plan.observer != wanted:
            who = lambda o: o or "a person (the screen)"  # noqa: E731
            raise InputError(
                f"the calibration in progress was answered by {who(plan.observer)}, not "
                f"{who(wanted)}: resume it the same way, or --restart", where=str(path))
        print(f"resuming the calibration in progress ({len(entries)} answers recorded, "
              f"preset {plan.preset}); --restart to start afresh", file=sys.stderr)
    else:
        frequency, width = protocol_stimulation(args.task)
        plan = prepare(
            store, args.subject, settings, profile.limits.amp_max_ma,
            preset_name=args.preset or "classic", order=Order(args.order),
            order_seed=args.order_seed,
            # Headless, the simulated observer answers at once: no interval to wait.
            stimulation=StimulationSettings(
                frequency_hz=frequency, pulse_width_us=width, stimulus_s=stimulus_ms / 1000,
                interval_s=0.0 if seed is not None else 1.0),
            observer=f"sim:{seed}" if seed is not None else "", fresh_caps=args.fresh_caps,
        )
    anodes = store.mapping(args.subject).forearm.anodes
    if seed is None:
        return _open_screen(ctx, settings, args.subject, plan)
    import signal

    from psychotact.calibration.headless import run_headless

    def _terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # unwinds through the driver's stop-on-close and the journal

    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return run_headless(store, plan, settings, profile, anodes, seed, args.traffic_log)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _open_screen(ctx: Any, settings: Any, subject: str, plan: Any) -> int:
    from psychotact.tui.app import PsychotactApp
    from psychotact.tui.screens.calibration import CalibrationScreen

    app = PsychotactApp(settings, start=lambda a: CalibrationScreen(a, plan=plan, standalone=True))
    app.selected_subject = subject
    app.run()
    return 0
