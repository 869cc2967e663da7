"""The link bench's "attainable" figures: what any planner must pay
(:mod:`psychotact.bench._attainable`), beside what the driver pays, under the profile and
under each profile fact a lab could establish on its box.

Also the encoding pass itself (every change sent in full, checked against the simulated
box), so it can run under a changed profile.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from psychotact.bench._attainable import (
    CostModel,
    cost_model,
    name_bytes,
    percentile_rank,
    relist_extra,
    slot_extra,
    to_wire_p99_floor,
    variants,
    workload_bounds,
)
from psychotact.bench._onset_bound import to_wire_p99_at_least
from psychotact.stim.profile import DeviceProfile


@dataclass(frozen=True)
class Encoded:
    bytes_per_update: float
    alone_s: list[float]  # each change's own wire time, replies included
    definitions: int  # velec definitions among the commands


def turnaround_s(profile: DeviceProfile) -> float:
    """The simulated box's reply turnaround: its processing, then ``Re:[] ok`` on the wire."""
    from psychotact.stim.simlink import PROCESSING_S

    ok = "Re:[] ok" + profile.link.line_ending
    return PROCESSING_S + profile.link.wire_seconds(len(ok))


def encode_all(events: list, planner_name: str, profile: DeviceProfile) -> Encoded:
    """Every change sent in full, one after another (no timing, no coalescing): the bytes
    per change of the encoding alone, and each change's own wire time (its commands' bytes
    at the baud plus a reply turnaround each). Checked against the simulated box."""
    from psychotact.bench._workloads import ANODES, amplitude_of
    from psychotact.stim.commands import Encoder, PadDrive
    from psychotact.stim.planner import DeviceView, Slot, clear_slot, naive_step, next_step
    from psychotact.stim.safety import Caps
    from psychotact.stim.simulator import SimulatedStimulator

    enc = Encoder(profile, Caps(global_cap_ma=6.0))
    keep = profile.encoding.unlisted_pads != "dropped"
    box = SimulatedStimulator(profile, enc.caps, heartbeat_s=None, keep_unlisted=keep)
    box.handle(profile.handshake.identify, 0.0)
    view = DeviceView(slots={v: Slot(selected=False) for v in profile.encoding.velec_ids})
    for vid in profile.encoding.velec_ids:
        view = clear_slot(enc, view, vid, ANODES).after
    # As the replay warms up: `stim on` is sent, every change counts from there on.
    box.handle(enc.stim_on().line, 0.0)
    view = replace(view, stim_on=True)
    planner = naive_step if planner_name == "naive" else next_step
    turn = turnaround_s(profile)
    total, alone, definitions = 0, [], 0
    since: dict[int, int] = {}  # pad -> the change that last set it, as the driver keeps it
    before: dict[int, PadDrive] = {}
    for k, (_, pads) in enumerate(events, start=1):
        wanted = {p: PadDrive(amplitude_of(p), profile.defaults.width_us) for p in pads}
        since.update({p: k for p in set(before) | set(wanted) if before.get(p) != wanted.get(p)})
        before, cost = wanted, 0.0
        while (step := planner(enc, view, wanted, ANODES, since=since)) is not None:
            n = len(enc.frame(step.command))
            total, cost = total + n, cost + profile.link.wire_seconds(n) + turn
            definitions += step.command.line.startswith("velec ") and "*name" in step.command.line
            (reply,) = box.handle(step.command.line, 0.0)
            if reply != "Re:[] ok":
                raise RuntimeError(f"the simulated box refused {step.command.line!r}: {reply}")
            view = step.after
        if box.stimulating() != {p: d.amp_ma for p, d in wanted.items()}:
            raise RuntimeError("the encoding left the box in the wrong state")
        if box.violations:
            raise RuntimeError(f"the encoding sent an amplitude over a cap: {box.violations[0]}")
        alone.append(cost)
    return Encoded(total / len(events), alone, definitions)


def workload_model(profile: DeviceProfile) -> tuple[CostModel, int]:
    """The profile's cost model for the workloads' pads and amplitudes; ``*name``'s bytes."""
    from psychotact.bench._workloads import ANODES, amplitude_of
    from psychotact.stim.commands import Encoder
    from psychotact.stim.safety import Caps

    enc = Encoder(profile, Caps(global_cap_ma=6.0))
    amps = {p: amplitude_of(p) for p in range(1, profile.pad_count + 1) if p not in ANODES}
    return cost_model(enc, amps, ANODES), name_bytes(enc)


def _fact_profiles(profile: DeviceProfile) -> dict[str, DeviceProfile]:
    enc = profile.encoding
    out = {"velec_ids_1_16": replace_encoding(profile, velec_ids=tuple(range(1, 17)))}
    if enc.pad_syntax == "sparse" and not enc.special_anodes:
        out["unlisted_pads_kept"] = replace_encoding(profile, unlisted_pads="kept")
    return out


def replace_encoding(profile: DeviceProfile, **changes: object) -> DeviceProfile:
    return profile.model_copy(update={"encoding": profile.encoding.model_copy(update=changes)})


def attainable(
    events: list, profile: DeviceProfile, driver: Encoded, naive: Encoded, bounded: bool
) -> dict[str, object]:
    """Per workload: the least bytes per update any planner pays and so the best ratio to
    naive, for the workloads whose latency has a goal (``bounded``) the least to-wire p99,
    and what each profile fact
    would unlock (the bound, and the driver's own ratio, under it)."""
    states = [s for _, s in events]
    model, name_len = workload_model(profile)
    bound, naive_model, per = workload_bounds(model, states)
    out: dict[str, object] = {
        "bytes_per_update_at_least": bound,
        "bytes_ratio_at_most": naive_model / bound,
        # of which the slot term (what len(velec_ids) forces; _attainable.slot_extra)
        "slot_term_bytes_per_update": slot_extra(model, states) / len(states),
        # ... the re-listing term (_attainable.relist_extra); the bound adds the larger
        "relist_term_bytes_per_update": relist_extra(model, states) / len(states),
    }
    if bounded:
        out["to_wire_p99_ms_at_least"] = _to_wire_bound_ms(events, model, per, profile)
    unlocks: dict[str, dict[str, float]] = {}
    facts = variants(model, name_len)
    for name, variant in facts.items():
        b, n, _ = workload_bounds(variant, states)
        unlocks[name] = {"bytes_ratio_at_most": n / b}
    # The driver's own figure under each fact: *name is no setting, so its bytes less.
    per_def = name_len
    ours = driver.bytes_per_update - per_def * driver.definitions / len(events)
    theirs = naive.bytes_per_update - per_def * naive.definitions / len(events)
    unlocks["no_name"]["driver_bytes_ratio"] = theirs / ours
    if bounded:
        shorter = facts["no_name"]
        unlocks["no_name"]["to_wire_p99_ms_at_least"] = 1000.0 * _onsets_p99(
            [t for t, _ in events], states, shorter, profile
        )
    for name, changed in _fact_profiles(profile).items():
        if name not in unlocks:
            b, n, _ = workload_bounds(workload_model(changed)[0], states)
            unlocks[name] = {"bytes_ratio_at_most": n / b}
        mine = encode_all(events, "driver", changed).bytes_per_update
        unlocks[name]["driver_bytes_ratio"] = (
            encode_all(events, "naive", changed).bytes_per_update / mine
        )
    out["unlocks"] = unlocks
    return out


def to_wire_bound_ms(events: list, profile: DeviceProfile) -> float:
    """The least to-wire p99 (ms) of any planner on ``events`` (the bound
    :func:`attainable` reports)."""
    model, _ = workload_model(profile)
    _, _, per = workload_bounds(model, [s for _, s in events])
    return _to_wire_bound_ms(events, model, per, profile)


def _to_wire_bound_ms(
    events: list, model: CostModel, per: list[int], profile: DeviceProfile
) -> float:
    times, states = [t for t, _ in events], [s for _, s in events]
    wire = [profile.link.wire_seconds(b) for b in per]
    exact = _onsets_p99(times, states, model, profile)
    return max(to_wire_p99_floor(times, wire), exact) * 1000.0


def _onsets_p99(
    times: list[float], states: list[frozenset[int]], model: CostModel, profile: DeviceProfile
) -> float:
    """The least to-wire p99 (seconds) on the workload's onsets of any planner that stages
    no guessed definitions (:mod:`psychotact.bench._onset_bound`), definitions costing what
    ``model`` says."""
    byte_s = profile.link.wire_seconds(1)
    return to_wire_p99_at_least(
        times,
        states,
        model.base * byte_s,
        {p: b * byte_s for p, b in model.on.items()},
        turnaround_s(profile),
        percentile_rank(len(times), 99),
    )


def print_unlocks(results: dict[str, dict]) -> None:
    """What each profile fact would unlock: the best ratio any planner reaches under it
    (a proven bound) and the driver's own ratio under it."""
    facts = sorted({f for r in results.values() for f in r["attainable"]["unlocks"]})
    print("\nbytes ratio vs naive if the box is found to ...: bound (any planner) / driver")
    print(f"{'workload':<18} {'as profiled':>12}  " + "  ".join(f"{f:>20}" for f in facts))
    for name, r in results.items():
        a = r["attainable"]
        cells = []
        for f in facts:
            u = a["unlocks"].get(f, {})
            cells.append(
                f"{u.get('bytes_ratio_at_most', float('nan')):>8.1f} / "
                f"{u.get('driver_bytes_ratio', float('nan')):>8.1f}x"
            )
        here = f"{a['bytes_ratio_at_most']:.1f} / {r['bytes_ratio']:.1f}x"
        print(f"{name:<18} {here:>12}  " + "  ".join(f"{c:>20}" for c in cells))
