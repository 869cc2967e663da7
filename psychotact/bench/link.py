"""``psychotact bench link``: pad-state workloads through the driver over the simulated link.

Each workload (FD touches, an 8-pad finger at once, SiD grasps, SpD spreading
contacts, random bursts of 200 changes/s) is replayed in real time through the
driver over ``sim://`` at the profile's baud (115 200), once with the driver's
encoding and once with the naive one (a full definition of all 64 pads per change),
in the same run. Per workload: bytes per update; the p50/p99 time from a state
change to the last byte on the wire of the command that makes it (or a newer state)
real, and to the box's acknowledgement of it; and the floor, the least time the wire
allows for each change (:mod:`psychotact.bench._floor`). Goals, on every workload:
>= 10x fewer bytes than naive (under the default profile also >= 50 % of the proven best
ratio, the ``attainable`` below); acknowledged p99 <= 1.5x the floor's p99 where the wire keeps
up (FD, a finger, SiD); to-wire p99 within 1.1x of the proven bound (below) for the
single-finger workloads (the mean over ``--seeds`` seeds, each against its own bound; seed 1
is fd-touches' best case), within 2x of it where the wire is overloaded (SpD, bursts: there
the floor is no bound, a batching planner goes below it on bursts and none reaches it on
SpD, and it moves with the encoding); under bursts the delay does not grow with run length
(p99 of the last third vs the first third); no safety violation; the final box state as
wanted.

Beside each bytes, floor and to-wire goal, ``attainable``: what no planner obeying the
profile's encoding rules can beat (a proven bound, :mod:`psychotact.bench._attainable`; for
bytes, each change's least commands plus the larger of what the number of velec ids forces
and what re-listing a velec's running pads forces where no pad is in two velecs; for
the to-wire p99 a search over every way to send the onsets,
:mod:`psychotact.bench._onset_bound`, exact for runs of up to 10 pads, on equal pad costs
for longer ones),
and what each profile fact a lab could establish would unlock. A goal beyond it is still
reported missed. The single-finger goal is stated against its bound, not as a fixed number
of milliseconds: the earlier "< 20 ms" was below the bound on fd-touches (24.2 ms for seed
1: no planner that defines a pad only once its contact has come reaches 20 ms there), so no
driver could meet it; the bound's premise is ``SINGLE_FINGER_PREMISE`` (``LOADED_PREMISE``
for SpD and bursts). ``overhead``: a change's time to the wire less its command's wire time.

The table's first line states the profile's facts the figures depend on (velec ids, pads
left out of a redefinition, line ending); ``PROBED_PROFILE`` is the box as issue 30 item 4
supposes it probed (16 ids, unlisted pads kept, LF alone), no real box's.

``--box pty``: the same workloads to the simulated box in a process of its own, through the
guardian and with the port opened directly, in one run (:mod:`psychotact.bench._link_pty`).
"""

from __future__ import annotations

import argparse
import json
import random
import time
from typing import TYPE_CHECKING

from psychotact.bench import goal
from psychotact.bench import verdict as bench_verdict
from psychotact.bench._attainable import RELIST_PREMISE, SLOT_PREMISE
from psychotact.bench._link_attainable import (
    Encoded,
    attainable,
    encode_all,
    print_unlocks,
    to_wire_bound_ms,
    turnaround_s,
)
from psychotact.cliargs import number, whole_number

if TYPE_CHECKING:
    from psychotact.config import Context
    from psychotact.stim.profile import DeviceProfile

NAME = "link"
HELP = "pad-state workloads through the driver over the simulated 115200-baud link vs naive"

BYTES_GOAL = 10.0
# under the default profile, bytes also at least this share of the proven best ratio to naive
# (issue 30: the best is about 21x on SpD and bursts, where 10x alone asks for 47 %)
BYTES_SHARE_GOAL = 0.5
DEFAULT_PROFILE = "tactility64"
# The profile the goals under item 4's facts are stated for (issue 30): not a real box's,
# beside the benches so no stimulator setting finds it by name
PROBED_PROFILE = "psychotact/bench/profiles/tactility64-probed16.toml"
FLOOR_GOAL = 1.5  # acknowledged p99 over the floor's p99, every workload
# single-finger workloads: to-wire p99 at most this multiple of the proven least p99
SINGLE_FINGER_OVER_BOUND = 1.1
SINGLE_FINGER = ("fd-touches", "finger-8-at-once")
SINGLE_FINGER_PREMISE = (
    "no planner that defines a pad only once its contact has come goes below it, even one "
    "that knows every later change (an exact search over every way to send the onsets; "
    "the wire idle at each run's start, every definition as short as the encoding allows)"
)
# where the wire is overloaded (a contact spreading over the hand, bursts): the floor is
# no bound there (a batching planner goes below it on bursts, none reaches it on SpD), so
# the goal is the to-wire p99 against the proven bound, as for a single finger
LOADED_OVER_BOUND = 2.0
LOADED = ("spd-spreading", "bursts-200/s")
LOADED_PREMISE = (
    "no planner that defines a pad only once its contact has come goes below it, even one "
    "that knows every later change: its onsets alone (releases counted as never late), "
    "runs of up to 10 pads by an exact search over every way to send them, longer runs "
    "with every pad at the least pad's cost (then consecutive groups in the order the "
    "pads come are optimal); the wire idle at each run's start, every definition as short "
    "as the encoding allows"
)
OVER_BOUND = {
    **{name: SINGLE_FINGER_OVER_BOUND for name in SINGLE_FINGER},
    **{name: LOADED_OVER_BOUND for name in LOADED},
}
# the floor goal's own bound: no acknowledgement comes before its command's last byte and the
# box's reply turnaround, so the least ack p99 is the to-wire bound plus that, over the floor
FLOOR_PREMISE = (
    "the proven least to-wire p99 (as for a single finger: " + SINGLE_FINGER_PREMISE + ") "
    "plus the simulated box's reply turnaround, over the floor's p99"
)
PREMISE = {
    **{name: SINGLE_FINGER_PREMISE for name in SINGLE_FINGER},
    **{name: LOADED_PREMISE for name in LOADED},
}
# the proven best bytes ratio's premise (psychotact.bench._attainable: per change, then the
# slot term)
BYTES_PREMISE = (
    "no planner obeying the profile's encoding rules sends fewer bytes, every change sent in "
    "full: each change's least commands (pads that come on are listed, pads that go off "
    "are zeroed or their velec deselected), " + SLOT_PREMISE + "; " + RELIST_PREMISE
)
SEEDS = 20  # single-finger: the goal is the mean over this many seeds (seed 1 is a good one)
GROWTH_GOAL = 1.5  # last-third p99 over first-third p99 under sustained bursts


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--seeds",
        type=whole_number(1, 1000),
        default=SEEDS,
        help=f"single-finger workloads: their latency goal is the mean over this many seeds "
        f"from --seed on, each against its own bound (default {SEEDS})",
    )
    p.add_argument(
        "--only",
        action="append",
        default=None,
        metavar="WORKLOAD",
        help="run only this workload (repeatable)",
    )
    p.add_argument(
        "--burst-seconds",
        type=number(0, 3600, above=True),
        default=6.0,
        help="length of the burst workload",
    )
    p.add_argument(
        "--clock",
        choices=("real", "simulated"),
        default="real",
        help="real time (default), or simulated time: the same driver stepped by a virtual "
        "clock, the same figures on any machine",
    )
    p.add_argument(
        "--profile",
        default=DEFAULT_PROFILE,
        help=f"device profile name or .toml path (default: the packaged {DEFAULT_PROFILE}; "
        f"its bytes goal is also >= {BYTES_SHARE_GOAL:.0%} of the proven best ratio); "
        f"{PROBED_PROFILE}: the box as issue 30 item 4 supposes it probed (not a real box's)",
    )
    p.add_argument(
        "--box",
        choices=("sim", "pty"),
        default="sim",
        help="sim: the in-process simulated box (default); pty: the simulated box in a process "
        "of its own on a pty, real time, the port opened directly and through the guardian in "
        "the same run (what the guardian adds)",
    )
    p.add_argument(
        "--rounds",
        type=whole_number(1, 100),
        default=2,
        help="--box pty: how many times each way runs each workload (alternating)",
    )


def profile_facts(profile: DeviceProfile) -> dict[str, object]:
    """The device facts the link's figures depend on, as the profile states them."""
    enc, link = profile.encoding, profile.link
    return {
        "name": profile.name,
        "velec_ids": list(enc.velec_ids),
        "unlisted_pads": enc.unlisted_pads,
        "line_ending": "LF" if link.line_ending == "\n" else "CR LF",
        "pad_syntax": enc.pad_syntax,
        "reselect_restarts": enc.reselect_restarts,
        "baud": link.baud,
        # no profile item: the driver waits for each reply before the next command
        "pipelining": "not used (the driver sends each command after the previous reply)",
    }


def _facts_line(facts: dict[str, object]) -> str:
    ids = facts["velec_ids"]
    assert isinstance(ids, list)
    return (
        f"profile {facts['name']}: {len(ids)} velec ids ({', '.join(map(str, ids))}); "
        f"pads left out of a redefinition {facts['unlisted_pads']}; line ending "
        f"{facts['line_ending']}; {facts['pad_syntax']} pad syntax; pipelining "
        f"{facts['pipelining']}"
    )


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def replay(
    events: list,
    planner_name: str,
    profile_name: str,
    simulated: bool = False,
    url: str | None = None,
    guardian: bool = True,
) -> dict:
    """The workload through the driver over sim:// (or ``url``: a box in another process,
    through the guardian or, ``guardian=False``, not); per change: when its last byte was
    on the wire (sim:// only), and when the box acknowledged it.

    In real time (threads, the machine's load in every figure), or on simulated time: the
    same driver stepped by a virtual clock, the wire and the box on that clock, the same
    figures every run. A change whose time passes while a command is on its round trip is
    handed over when the round trip ends: the writer sees the wanted state only between
    commands, so that is when a real one would take it (it counts from its own time)."""
    from psychotact.bench._workloads import ANODES, SETUP, amplitude_of
    from psychotact.stim.claims import setup_caps
    from psychotact.stim.clock import VirtualClock
    from psychotact.stim.driver import open_stimulator
    from psychotact.stim.guarded import GuardedLink
    from psychotact.stim.planner import naive_step, next_step
    from psychotact.stim.profile_files import load_profile
    from psychotact.stim.safety import Caps

    profile = load_profile(profile_name)
    keep = int(profile.encoding.unlisted_pads != "dropped")
    stim = open_stimulator(
        url or f"sim://?heartbeat_s=0&keep_unlisted={keep}",
        profile,
        setup_caps(SETUP, Caps(global_cap_ma=6.0)),  # no anode or unconnected channel
        anodes=ANODES,
        clock=VirtualClock() if simulated else None,
        guardian=guardian,
    )
    try:
        stim.planner = naive_step if planner_name == "naive" else next_step
        written: list[tuple[int, float]] = []
        acked: list[tuple[int, float]] = []
        stim.on_state_written = lambda seq, t: written.append((seq, t))
        stim.on_acknowledged = lambda e: acked.append((e.seq, e.t))
        # Warm up as a session does: the first stimulus after connecting also pays `stim on`
        # and its 25 ms gap; steady state is what the workload measures.
        stim.pulse(min(events[0][1], default=1), 0.1, ms=20)
        stim.wait_idle(10)
        clock = stim.clock
        bytes0 = stim.state.bytes_sent
        changes: list[tuple[int, float]] = []
        t0 = clock.now() + 0.05
        for t, pads in events:
            delay = t0 + t - clock.now()
            if delay > 0:
                clock.sleep(delay) if simulated else time.sleep(delay)
            seq = stim.set_active({p: amplitude_of(p) for p in pads})
            changes.append((seq, t0 + t if simulated else clock.now()))
        if not stim.wait_idle(60):
            raise RuntimeError("the driver did not settle")
        sent = stim.state.bytes_sent - bytes0  # coalesced: skipped states cost nothing
        box = stim.simulator
        link = stim.link
        wire = [(w.start, w.end) for w in getattr(link, "writes", ())]
        wanted = {p: amplitude_of(p) for p in events[-1][1]}
        if box is not None:
            violations: int | None = len(box.violations)
            final_ok = box.stimulating() == wanted
        else:  # a box in another process counts its own violations; here, what it acknowledged
            violations = None
            final_ok = {p: d.amp_ma for p, d in stim.state.active.items()} == wanted
        startup_s = link.startup_s if isinstance(link, GuardedLink) else None
    finally:
        stim.close()
    return {
        "changes": changes,
        "written": written,
        "acked": acked,
        "sent": sent,
        "violations": violations,
        "final_ok": final_ok,
        "wire": wire,
        "startup_s": startup_s,
    }


def summarise(
    run: dict, times: list[float], alone_s: list[float], turnaround: float
) -> dict[str, float]:
    """Latencies of one replay against the floors of its workload (``times``: scripted).
    To the wire: from a change to the last byte of the command that made it (or a newer
    state) real, as the link's wire record has it. The driver learns of it a little later,
    when its write returns: that is ``seen_written``, and the gap is ``after_last_byte``.
    Overhead: a change's time to the wire less that command's wire time (the software's
    share, with any wait behind an earlier command), i.e. the time before its first byte."""
    from psychotact.bench._floor import command_on_wire, first_at_or_after, floors, utilisation

    changes = run["changes"]
    w_seq, w_t = [s for s, _ in run["written"]], [t for _, t in run["written"]]
    a_seq, a_t = [s for s, _ in run["acked"]], [t for _, t in run["acked"]]
    done_at = [first_at_or_after(w_seq, w_t, s) for s, _ in changes]
    seen_written = [(w - t) * 1000.0 for w, (_, t) in zip(done_at, changes, strict=True)]
    to_ack = [(first_at_or_after(a_seq, a_t, s) - t) * 1000.0 for s, t in changes]
    floor = [f * 1000.0 for f in floors(times, alone_s)]
    ends = [end for _, end in run["wire"]]
    on_wire = [command_on_wire(ends, run["wire"], w) for w in done_at]
    to_wire = [(e - t) * 1000.0 for (_, e), (_, t) in zip(on_wire, changes, strict=True)]
    overhead = [a - (e - s) * 1000.0 for a, (s, e) in zip(to_wire, on_wire, strict=True)]
    before = [(s - t) * 1000.0 for (s, _), (_, t) in zip(on_wire, changes, strict=True)]
    after = [(w - e) * 1000.0 for w, (_, e) in zip(done_at, on_wire, strict=True)]
    third = max(1, len(to_wire) // 3)
    ack99, floor99 = _percentile(to_ack, 99), _percentile(floor, 99)
    return {
        "updates": len(changes),
        "sent_bytes_per_update": run["sent"] / len(changes),
        "p50_ms": _percentile(to_wire, 50),
        "p99_ms": _percentile(to_wire, 99),
        "max_ms": max(to_wire),
        "seen_written_p99_ms": _percentile(seen_written, 99),
        "ack_p50_ms": _percentile(to_ack, 50),
        "ack_p99_ms": ack99,
        "floor_p50_ms": _percentile(floor, 50),
        "floor_p99_ms": floor99,
        "p99_over_floor": ack99 / floor99 if floor99 > 0 else float("inf"),
        "alone_floor_p99_ms": _percentile([a * 1000.0 for a in alone_s], 99),
        # the floor less its last reply: the wire's least time to this change's last byte
        "to_wire_floor_p99_ms": _percentile([f - turnaround * 1000.0 for f in floor], 99),
        "overhead_p50_ms": _percentile(overhead, 50),
        "overhead_p99_ms": _percentile(overhead, 99),
        "before_first_byte_p50_ms": _percentile(before, 50),
        "before_first_byte_p99_ms": _percentile(before, 99),
        "after_last_byte_p50_ms": _percentile(after, 50),
        "after_last_byte_p99_ms": _percentile(after, 99),
        "wire_utilisation": utilisation(times, alone_s),
        "p99_first_third_ms": _percentile(to_wire[:third], 99),
        "p99_last_third_ms": _percentile(to_wire[-third:], 99),
        "violations": run["violations"],
        "final_state_ok": run["final_ok"],
    }


def run(args: argparse.Namespace, ctx: Context) -> int:
    from psychotact.bench._workloads import WORKLOADS, random_bursts
    from psychotact.errors import InputError

    names = args.only or list(WORKLOADS)
    for name in names:
        if name not in WORKLOADS:
            raise InputError(
                f"no workload {name!r} (workloads: {', '.join(WORKLOADS)})", where="--only"
            )
    if args.box == "pty":
        from psychotact.bench import _link_pty

        if args.clock == "simulated":
            raise InputError("a box in another process runs in real time", where="--clock")
        figures = _link_pty.run_pty(
            replay, names, args.profile, args.seed, args.burst_seconds, args.rounds
        )
        pty_goals = _link_pty.goals(figures, SINGLE_FINGER)
        _link_pty.report(figures, pty_goals, args.profile, args.rounds, args.json)
        return bench_verdict(NAME, pty_goals, args.check)
    from psychotact.stim.profile_files import load_profile

    profile = load_profile(args.profile)
    results: dict[str, dict[str, object]] = {}
    for name in names:
        rng = random.Random(args.seed)
        # the bursts last --burst-seconds; the others have their own length
        bursts = WORKLOADS[name] is random_bursts
        events = random_bursts(rng, seconds=args.burst_seconds) if bursts else WORKLOADS[name](rng)
        runs, encoded = {}, {}
        for planner in ("driver", "naive"):
            encoded[planner] = done = encode_all(events, planner, profile)
            times = [t for t, _ in events]
            played = replay(events, planner, args.profile, args.clock == "simulated")
            runs[planner] = summarise(played, times, done.alone_s, turnaround_s(profile))
            runs[planner]["bytes_per_update"] = done.bytes_per_update
        ours, naive = runs["driver"], runs["naive"]
        results[name] = {
            "driver": ours,
            "naive": naive,
            "bytes_ratio": naive["bytes_per_update"] / ours["bytes_per_update"],
            "p99_ratio": naive["p99_ms"] / ours["p99_ms"] if ours["p99_ms"] else float("inf"),
            "p99_over_floor": ours["p99_over_floor"],
            # every workload's proven least to-wire p99, whether or not its goal is against it
            "attainable": _attainable(events, profile, encoded, True),
        }
        if name not in LOADED:
            least = results[name]["attainable"]
            assert isinstance(least, dict)
            least["ack_p99_over_floor_at_least"] = (
                least["to_wire_p99_ms_at_least"] + 1000.0 * turnaround_s(profile)
            ) / ours["floor_p99_ms"]
        if name in SINGLE_FINGER:
            results[name]["seeds"] = _over_seeds(name, args, ours, results[name])
    goals = _goals(results, share_goal=args.profile == DEFAULT_PROFILE)
    checked = _checked(goals)
    if args.json:
        print(
            json.dumps(
                {
                    "profile": args.profile,
                    "profile_facts": profile_facts(profile),
                    "baud": 115200,
                    "clock": args.clock,
                    "workloads": results,
                    "goal_figures": goals,
                    "goals": checked,
                },
                indent=2,
            )
        )
    else:
        print(_facts_line(profile_facts(profile)))
        _print_table(results, goals, args.profile, args.clock)
    return bench_verdict(NAME, checked, args.check)


def _over_seeds(name: str, args: argparse.Namespace, first: dict, result: dict) -> dict:
    """The driver's to-wire p99 over its proven bound on ``--seeds`` seeds of a workload
    (the first is the run above), per seed and their mean."""
    from psychotact.bench._workloads import WORKLOADS
    from psychotact.stim.profile_files import load_profile

    profile = load_profile(args.profile)
    per_seed = {
        str(args.seed): {
            "p99_ms": first["p99_ms"],
            "bound_ms": result["attainable"]["to_wire_p99_ms_at_least"],
        }
    }
    for seed in range(args.seed + 1, args.seed + args.seeds):
        events = WORKLOADS[name](random.Random(seed))
        played = replay(events, "driver", args.profile, args.clock == "simulated")
        p99 = summarise(played, [t for t, _ in events], [0.0] * len(events), 0.0)["p99_ms"]
        per_seed[str(seed)] = {"p99_ms": p99, "bound_ms": to_wire_bound_ms(events, profile)}
    for entry in per_seed.values():
        entry["over"] = entry["p99_ms"] / entry["bound_ms"]
    overs = [e["over"] for e in per_seed.values()]
    return {"per_seed": per_seed, "mean_over": sum(overs) / len(overs), "max_over": max(overs)}


def _attainable(events: list, profile, encoded: dict[str, Encoded], bounded: bool) -> dict:
    return attainable(events, profile, encoded["driver"], encoded["naive"], bounded)


def _with(entry: dict[str, object], attainable: object) -> dict[str, object]:
    """A goal entry that says, beside it, the best any planner can do (the goal's
    verdict unchanged: a goal beyond reach is still missed)."""
    return {**entry, "attainable": attainable}


def _checked(g: dict[str, object]) -> dict[str, dict[str, object]]:
    """The goals as every bench's JSON carries them: per workload, bytes and floor."""
    out = {}
    workloads = g["workloads"]
    assert isinstance(workloads, dict)
    for name, r in workloads.items():
        out[f"{name}_bytes_ratio_at_least"] = {
            **_with(
                goal(r["bytes_ratio"], BYTES_GOAL, r["bytes_ratio"] >= BYTES_GOAL),
                r["attainable"]["bytes_ratio_at_most"],
            ),
            "premise": BYTES_PREMISE,
        }
        if g.get("share_goal"):
            share = r["bytes_ratio"] / r["attainable"]["bytes_ratio_at_most"]
            out[f"{name}_bytes_share_of_best_at_least"] = {
                **_with(
                    goal(share, BYTES_SHARE_GOAL, share >= BYTES_SHARE_GOAL),
                    r["attainable"]["bytes_ratio_at_most"],
                ),
                "premise": BYTES_PREMISE,
            }
        if name not in LOADED:
            entry = goal(r["p99_over_floor"], FLOOR_GOAL, r["p99_over_floor"] <= FLOOR_GOAL)
            least = r["attainable"].get("ack_p99_over_floor_at_least")
            if least is not None:  # a goal below it is missed by every planner
                entry = {**_with(entry, least), "premise": FLOOR_PREMISE}
            out[f"{name}_p99_over_floor_at_most"] = entry
    for name, over in OVER_BOUND.items():
        if f"{name}_p99_over_bound" in g:
            out[f"{name}_p99_over_bound_at_most"] = {
                **goal(g[f"{name}_p99_over_bound"], over, bool(g[f"{name}_p99_ok"])),
                # the goal is a multiple of this bound (ms); the premise it holds under
                "attainable": workloads[name]["attainable"]["to_wire_p99_ms_at_least"],
                "premise": PREMISE[name],
            }
    if "burst_growth" in g:
        out["burst_growth_at_most"] = goal(
            g["burst_growth"], GROWTH_GOAL, bool(g["burst_bounded_ok"])
        )
    out["violations_zero"] = goal(g["violations"], 0, g["violations"] == 0)
    out["final_state_ok"] = goal(g["final_state_ok"], True, bool(g["final_state_ok"]))
    return out


def _goals(results: dict[str, dict], share_goal: bool = False) -> dict[str, object]:
    """The goal figures; ``share_goal``: the bytes goal also asks for ``BYTES_SHARE_GOAL``
    of the proven best ratio (the default profile's goal)."""
    out: dict[str, object] = {
        "share_goal": share_goal,
        "workloads": {
            name: {
                "bytes_ratio": r["bytes_ratio"],
                "p99_over_floor": r["driver"]["p99_over_floor"],
                "attainable": r["attainable"],
            }
            for name, r in results.items()
        },
    }
    ratios = [r["bytes_ratio"] for r in results.values()]
    if ratios:
        out["bytes_ratio_min"] = min(ratios)
        out["bytes_ratio_ok"] = min(ratios) >= BYTES_GOAL
    for name, most in OVER_BOUND.items():
        if name in results:
            p99 = results[name]["driver"]["p99_ms"]
            over = p99 / results[name]["attainable"]["to_wire_p99_ms_at_least"]
            if "seeds" in results[name]:  # single finger: the mean over the seeds
                over = results[name]["seeds"]["mean_over"]
            out[f"{name}_p99_ms"] = p99
            out[f"{name}_p99_over_bound"] = over
            out[f"{name}_p99_ok"] = over <= most
    if "bursts-200/s" in results:
        d = results["bursts-200/s"]["driver"]
        growth = d["p99_last_third_ms"] / max(d["p99_first_third_ms"], 1e-9)
        out["burst_growth"] = growth
        out["burst_bounded_ok"] = growth <= GROWTH_GOAL
    out["violations"] = sum(
        r[k]["violations"] for r in results.values() for k in ("driver", "naive")
    )
    out["final_state_ok"] = all(
        r[k]["final_state_ok"] for r in results.values() for k in ("driver", "naive")
    )
    return out


def _floor_least(r: dict) -> str:
    """The floor goal's proven least (ack p99 over the floor), said beside it."""
    least = r["attainable"].get("ack_p99_over_floor_at_least")
    if least is None:
        return ""
    ms = least * r["driver"]["floor_p99_ms"]
    if least > FLOOR_GOAL:
        return (
            f" (unattainable: no planner's ack p99 goes below {ms:.1f} ms, {least:.2f}x this "
            "floor, the proven bound)"
        )
    return f" (proven least {least:.2f}x, {ms:.1f} ms)"


def _print_table(
    results: dict[str, dict], goals: dict[str, object], profile: str, clock: str
) -> None:
    print(
        f"psychotact bench link: sim:// at 115200 baud, {clock} time, profile {profile}; "
        "driver vs naive (full definitions)"
    )
    head = (
        f"{'workload':<18} {'updates':>7}  {'bytes/upd':>9} {'naive':>7} {'ratio':>6}  "
        f"{'p50 ms':>7} {'p99 ms':>7} {'ack p99':>7} {'floor99':>7} {'/floor':>6} "
        f"{'alone99':>7} {'load':>5}  {'naive p99':>9}"
    )
    print(head)
    print("-" * len(head))
    for name, r in results.items():
        d, n = r["driver"], r["naive"]
        print(
            f"{name:<18} {d['updates']:>7}  {d['bytes_per_update']:>9.1f} "
            f"{n['bytes_per_update']:>7.1f} {r['bytes_ratio']:>5.1f}x  {d['p50_ms']:>7.1f} "
            f"{d['p99_ms']:>7.1f} {d['ack_p99_ms']:>7.1f} {d['floor_p99_ms']:>7.1f} "
            f"{d['p99_over_floor']:>5.2f}x {d['alone_floor_p99_ms']:>7.1f} "
            f"{d['wire_utilisation']:>5.2f}  {n['p99_ms']:>9.1f}"
        )
    print(
        "\np50/p99: change -> last byte on the wire; ack p99: change -> the box's ok; floor: "
        "the wire's least time (what is left of the previous change's own commands, then "
        "this change's, with their replies); alone99: this change's alone; load: the wire's "
        "load were every change sent alone (above 1 no sender reaches the floor)\n"
    )
    for name, r in results.items():
        ratio, over = r["bytes_ratio"], r["driver"]["p99_over_floor"]
        best = r["attainable"]["bytes_ratio_at_most"]
        share = (
            f"; {ratio / best:.1%} of it (goal >= {BYTES_SHARE_GOAL:.0%}): "
            f"{'ok' if ratio / best >= BYTES_SHARE_GOAL else 'MISSED'}"
            if goals.get("share_goal")
            else ""
        )
        floor = (
            f"ack p99 {over:.2f}x the floor (no goal: no bound where the wire is overloaded)"
            if name in LOADED
            else f"ack p99 {over:.2f}x the floor (goal <= {FLOOR_GOAL:g}x): "
            f"{'ok' if over <= FLOOR_GOAL else 'MISSED'}{_floor_least(r)}"
        )
        a = r["attainable"]
        slots = (
            f", {a['bytes_per_update_at_least']:.1f} B/upd at least, of them the larger of "
            f"the velec count's {a['slot_term_bytes_per_update']:.1f} and re-listing's "
            f"{a['relist_term_bytes_per_update']:.1f}"
        )
        print(
            f"{name}: {ratio:.1f}x fewer bytes (goal >= {BYTES_GOAL:g}x): "
            f"{'ok' if ratio >= BYTES_GOAL else 'MISSED'} (attainable: <= {best:.1f}x{slots}"
            f"{share}); {floor}"
        )
    print(f"(the bytes bound: {BYTES_PREMISE})")
    for name in SINGLE_FINGER:
        if f"{name}_p99_ms" in goals:
            d, a = results[name]["driver"], results[name]["attainable"]
            least = a["to_wire_p99_ms_at_least"]
            unnamed = a["unlocks"]["no_name"]["to_wire_p99_ms_at_least"]
            seeds = results[name]["seeds"]
            print(
                f"{name}: over {len(seeds['per_seed'])} seeds the p99 is on average "
                f"{seeds['mean_over']:.3f}x its seed's bound (at most {seeds['max_over']:.3f}x; "
                f"goal: mean <= {SINGLE_FINGER_OVER_BOUND:g}x): "
                f"{'ok' if goals[f'{name}_p99_ok'] else 'MISSED'}; per seed (p99 / bound ms): "
                + ", ".join(
                    f"{k} {e['p99_ms']:.1f}/{e['bound_ms']:.1f}"
                    for k, e in seeds["per_seed"].items()
                )
            )
            print(
                f"{name} seed {next(iter(seeds['per_seed']))}: p99 {goals[f'{name}_p99_ms']:.1f} "
                f"ms, {goals[f'{name}_p99_ms'] / least:.3f}x the bound {least:.1f} ms (the bound: "
                f"{SINGLE_FINGER_PREMISE}; without *name {unnamed:.1f} ms; the floor "
                f"as the ack goal counts it {d['to_wire_floor_p99_ms']:.1f} ms); before its "
                f"command's first byte (queueing behind earlier commands, then software) p50 "
                f"{d['overhead_p50_ms']:.2f} / p99 {d['overhead_p99_ms']:.2f} ms; the driver "
                f"saw the last byte written {d['after_last_byte_p50_ms']:.2f} / "
                f"{d['after_last_byte_p99_ms']:.2f} ms after it (p99 seen written "
                f"{d['seen_written_p99_ms']:.1f} ms)"
            )
    for name in LOADED:
        if f"{name}_p99_ms" in goals:
            least = results[name]["attainable"]["to_wire_p99_ms_at_least"]
            print(
                f"{name}: p99 {goals[f'{name}_p99_ms']:.1f} ms, "
                f"{goals[f'{name}_p99_over_bound']:.2f}x the bound {least:.1f} ms (goal <= "
                f"{LOADED_OVER_BOUND:g}x): {'ok' if goals[f'{name}_p99_ok'] else 'MISSED'} "
                f"(the bound: {LOADED_PREMISE})"
            )
    print_unlocks(results)
    if "burst_growth" in goals:
        d = results["bursts-200/s"]["driver"]
        print(
            f"bursts: p99 first third {d['p99_first_third_ms']:.1f} ms, last third "
            f"{d['p99_last_third_ms']:.1f} ms (growth {goals['burst_growth']:.2f}, goal <= "
            f"{GROWTH_GOAL:g}): {'ok' if goals['burst_bounded_ok'] else 'MISSED'}"
        )
    print(f"safety violations seen by the simulated box: {goals['violations']}")
    print(f"final box state as wanted: {goals['final_state_ok']}")
