"""``psychotact bench coding``: every task under every feedback coding, simulated subjects.

For each task and each coding scheme (its default parameters), N simulated subjects
(seeded: subject k has seed k) run the whole protocol (familiarization, supervised,
validation, 5 presentations per class and phase) in process and as fast as the CPU
allows: the simulated hand and the chapter-5 detector make each trial's detections once
per subject, every scheme codes the same detections, and the session's simulated
observer (``session/observer.py``, whatever it is on this version) learns and answers
from the pad states. The link is taken as perfect (every planned state acknowledged).

Figures per task and scheme: validation accuracy (mean and SD across subjects); link
bytes per second of stimulus (the driver's own planner, commands framed as on the wire,
with message ids); stimulation charge per trial in µC (amplitude x pulse width x pulses
at the protocol's frequency, summed over pads: one phase of each biphasic pulse), a
comfort and battery proxy. Goal: the whole run within ``GOAL_S`` seconds.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

from psychotact.bench import goal
from psychotact.bench import verdict as bench_verdict

NAME = "coding"
HELP = "validation accuracy, link bytes/s and charge per trial: every task under every coding"
GOAL_S = 600.0
WORKING_MA = 3.0  # every pad's working amplitude in the simulated calibration
THRESHOLD_MA = 1.5  # and its threshold


def add_arguments(p: argparse.ArgumentParser) -> None:
    from psychotact.cliargs import whole_number

    p.add_argument(
        "--subjects", type=whole_number(1, 1000), default=3, help="simulated subjects (default 3)"
    )
    p.add_argument("--tasks", default="FD,SiD,PD,SpD,HD", help="comma-separated tasks")
    p.add_argument(
        "--schemes",
        default="latched,event,intensity,sequential,regional",
        help="comma-separated coding schemes (default parameters)",
    )
    p.add_argument(
        "--repetitions",
        type=whole_number(1, 100),
        default=None,
        help="presentations per class and phase (default: the protocol's, 5)",
    )


@dataclass
class Tally:
    correct: list[float] = field(default_factory=list)  # per subject: validation accuracy
    bytes: int = 0
    stimulus_s: float = 0.0
    charge_uc: float = 0.0
    trials: int = 0


class LinkCounter:
    """Bytes the driver's planner would send to reach each state, from the box's view."""

    def __init__(self, profile: Any, caps: Any, anodes: tuple[int, ...], frequency_hz: int):
        from psychotact.stim.commands import Encoder
        from psychotact.stim.planner import DeviceView, Slot

        self.enc = Encoder(profile, caps)
        self.anodes = anodes
        self.freq = frequency_hz
        slots = {
            v: Slot(selected=False, drives={}, unknown=False) for v in profile.encoding.velec_ids
        }
        self.view = DeviceView(slots=slots, stim_on=False, frequency_hz=frequency_hz)
        self.msg = 0

    def to(self, wanted: dict[int, Any]) -> int:
        from psychotact.stim.planner import next_step

        sent = 0
        for _ in range(64):
            step = next_step(self.enc, self.view, wanted, self.anodes, self.freq)
            if step is None:
                return sent
            self.msg = self.msg % 999 + 1
            sent += len(self.enc.frame(step.command, self.msg))
            self.view = step.after
        return sent


def _charge_uc(plan: Any, amplitudes: dict[int, float], width_us: int, freq: int) -> float:
    total = 0.0
    changes = plan.changes
    for a, b in itertools.pairwise(changes):
        if a.levels:
            per_pulse = sum(amp * w for _, amp, w in a.levels)
        else:
            per_pulse = sum(amplitudes[p] * width_us for p in a.pads)
        total += per_pulse * 1e-3 * freq * (b.t - a.t)  # mA x µs = nC
    return total


def _wanted(change: Any, amplitudes: dict[int, float], width_us: int) -> dict[int, Any]:
    from psychotact.stim.commands import PadDrive

    if change.levels:
        return {p: PadDrive(a, w) for p, a, w in change.levels}
    return {p: PadDrive(amplitudes[p], width_us) for p in change.pads}


DESCRIPTOR_SCHEMES = ("event", "intensity")  # the codings that read strengths and onsets


def run_task(
    task: str,
    schemes: list[str],
    subjects: int,
    repetitions: int | None,
    *,
    link: bool = True,
) -> dict:
    """Validation accuracy (and, with ``link``, bytes/s and charge) per scheme."""
    from psychotact.eskin.trial import HandTrialRunner
    from psychotact.files.protocols import protocol_for, task_id
    from psychotact.model.coding import parse_coding
    from psychotact.model.default_mapping import default_mapping
    from psychotact.model.forearm import Role
    from psychotact.model.protocol import PhaseId
    from psychotact.session.coding import Coder
    from psychotact.session.observer import SimulatedObserver, skin_for
    from psychotact.session.plan import restrict
    from psychotact.session.schedule import make_schedule
    from psychotact.session.stimulus import hand_plan
    from psychotact.stim.profile import load_profile
    from psychotact.stim.safety import Caps

    protocol = protocol_for(task_id(task))
    mapping = default_mapping()
    profile = load_profile("tactility64")
    width = protocol.stimulation.pulse_width_us
    freq = protocol.stimulation.frequency_hz
    amplitudes = {p: WORKING_MA for p in mapping.forearm.ids_with_role(Role.CATHODE)}
    drivable = frozenset(amplitudes)
    coders = {
        s: Coder.build(
            parse_coding(s),
            mapping,
            amplitudes,
            thresholds={p: THRESHOLD_MA for p in amplitudes},
            pad_caps={},
            global_cap_ma=profile.limits.amp_max_ma,
            width_us=width,
            limits=profile.limits,
        )
        for s in schemes
    }
    skin = skin_for(protocol, amplitudes, {p: THRESHOLD_MA for p in amplitudes})
    tallies = {s: Tally() for s in schemes}
    for subject in range(subjects):
        hand = HandTrialRunner(mapping, seed=subject)
        hand.calibrate()
        schedule = make_schedule(protocol, None, subject, repetitions=repetitions)
        observers = {s: SimulatedObserver(protocol, mapping, subject, skin=skin) for s in schemes}
        links = {
            s: LinkCounter(profile, Caps(profile.limits.amp_max_ma), mapping.forearm.anodes, freq)
            for s in schemes
        }
        hits = dict.fromkeys(schemes, 0)
        scored = 0
        for phase in schedule.phases:
            feedback = protocol.phase(phase.phase).correctness_feedback
            for class_id in phase.stimuli:
                stim_class = protocol.stim_class(class_id)
                act = hand.run_trial(
                    stim_class.contact,
                    label=class_id,
                    descriptors=any(s in DESCRIPTOR_SCHEMES for s in schemes),
                )
                validation = phase.phase == PhaseId.VALIDATION
                scored += validation
                for s in schemes:
                    plan = restrict(hand_plan(act, class_id, coders[s]), drivable)
                    tally, observer = tallies[s], observers[s]
                    if link:
                        for c in plan.changes:
                            tally.bytes += links[s].to(_wanted(c, amplitudes, width))
                        tally.charge_uc += _charge_uc(plan, amplitudes, width, freq)
                    tally.stimulus_s += plan.duration
                    tally.trials += 1
                    if phase.phase == PhaseId.FAMILIARIZATION:
                        observer.learn(class_id, plan.changes)
                        continue
                    answer = observer.answer(plan.changes)
                    if validation:
                        hits[s] += answer.class_id == class_id
                    if feedback:
                        observer.learn(class_id, plan.changes)
        for s in schemes:
            tallies[s].correct.append(hits[s] / scored if scored else math.nan)
    out = {}
    for s, t in tallies.items():
        out[s] = {
            "accuracy_mean": round(statistics.fmean(t.correct), 4),
            "accuracy_sd": round(statistics.stdev(t.correct), 4) if len(t.correct) > 1 else None,
            "bytes_per_s": round(t.bytes / t.stimulus_s, 1) if t.stimulus_s else 0.0,
            "charge_uc_per_trial": round(t.charge_uc / t.trials, 2) if t.trials else 0.0,
        }
    return out


def measure(args: argparse.Namespace) -> dict[str, Any]:
    from psychotact.errors import InputError
    from psychotact.files.protocols import task_id
    from psychotact.model.coding import SCHEME_NAMES

    tasks = [task_id(t.strip()).value for t in args.tasks.split(",") if t.strip()]
    schemes = [s.strip() for s in args.schemes.split(",") if s.strip()]
    bad = [s for s in schemes if s not in SCHEME_NAMES]
    if bad or not schemes:
        raise InputError(
            f"unknown scheme(s) {', '.join(bad) or '(none)'} (schemes are {', '.join(SCHEME_NAMES)})",
            where="--schemes",
        )
    t0 = time.perf_counter()
    table = {t: run_task(t, schemes, args.subjects, args.repetitions) for t in tasks}
    elapsed = time.perf_counter() - t0
    return {
        "benchmark": NAME,
        "subjects": args.subjects,
        "tasks": table,
        "runtime_s": round(elapsed, 1),
        "goals": {"runtime_s_at_most": goal(round(elapsed, 1), GOAL_S, elapsed <= GOAL_S)},
    }


def run(args: argparse.Namespace, ctx: object) -> int:
    figures = measure(args)
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"{args.subjects} simulated subjects per task and coding; chance: 1/classes")
        print(f"{'task':5} {'coding':11} {'accuracy':>15} {'bytes/s':>9} {'µC/trial':>9}")
        for task, rows in figures["tasks"].items():
            for scheme, r in rows.items():
                sd = "n/a" if r["accuracy_sd"] is None else f"{100 * r['accuracy_sd']:.1f}"
                acc = f"{100 * r['accuracy_mean']:.1f} ± {sd}"
                print(
                    f"{task:5} {scheme:11} {acc:>15} {r['bytes_per_s']:9.1f} "
                    f"{r['charge_uc_per_trial']:9.2f}"
                )
        g = figures["goals"]["runtime_s_at_most"]
        verdict = "within" if g["met"] else "NOT within"
        print(f"runtime {g['value']} s ({verdict} the {GOAL_S:.0f} s goal)")
    return bench_verdict(NAME, figures["goals"], args.check)
