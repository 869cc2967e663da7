"""The link bench's "attainable": a lower bound on what any planner pays, never above it.

Checked against the encoder's own bytes, against the driver on every workload, and against
the true optimum found by exhaustive search over every plan on tiny boxes.
"""

from __future__ import annotations

import heapq
import itertools
import random
from dataclasses import replace

import pytest

from psychotact.bench._attainable import (
    CostModel,
    change_bounds,
    cost_model,
    most_at_depth,
    percentile_rank,
    relist_extra,
    slot_extra,
    to_wire_p99_floor,
    variants,
    workload_bounds,
)
from psychotact.bench._link_attainable import encode_all, replace_encoding, workload_model
from psychotact.bench._workloads import (
    ANODES,
    amplitude_of,
    fd_touches,
    finger_at_once,
    random_bursts,
    spd_spreading,
)
from psychotact.stim.commands import Encoder, PadDrive
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import Caps

PROFILE = load_profile("tactility64")


def _model(profile=PROFILE) -> CostModel:
    return workload_model(profile)[0]


@pytest.mark.parametrize("anodes", [ANODES, ()])
def test_the_cost_model_is_the_encoders_bytes_exactly(anodes: tuple[int, ...]) -> None:
    enc = Encoder(PROFILE, Caps(global_cap_ma=6.0))
    amps = {p: amplitude_of(p) for p in range(1, 65) if p not in anodes}
    model = cost_model(enc, amps, anodes)
    rng = random.Random(3)
    for _ in range(200):
        pads = rng.sample(sorted(amps), rng.randint(1, 20))
        cut = rng.randint(0, len(pads))
        on, zero = frozenset(pads[:cut]), frozenset(pads[cut:])
        drives = {p: PadDrive(amps[p], 100) for p in on} | {p: PadDrive(0.0, 100) for p in zero}
        for vid in PROFILE.encoding.velec_ids:
            line = enc.frame(enc.velec(vid, drives, selected=True, anodes=anodes))
            assert len(line) >= model.definition(on, zero)
        vid = PROFILE.encoding.velec_ids[0]  # all two-digit ids: the same bytes
        line = enc.frame(enc.velec(vid, drives, selected=rng.random() < 0.5, anodes=anodes))
        assert len(line) == model.definition(on, zero)


def test_the_models_naive_is_the_naive_encodings_bytes() -> None:
    events = fd_touches(random.Random(1), touches=3)
    naive = sum(_model().naive(s) for _, s in events) / len(events)
    assert naive == encode_all(events, "naive", PROFILE).bytes_per_update


WORKLOADS = {
    "fd": lambda: fd_touches(random.Random(2), touches=4),
    "finger": lambda: finger_at_once(random.Random(2), touches=6),
    "spd": lambda: spd_spreading(random.Random(2), grasps=1),
    "bursts": lambda: random_bursts(random.Random(2), seconds=0.6),
}


@pytest.mark.parametrize("fact", ["as profiled", "kept", "16 ids"])
@pytest.mark.parametrize("workload", sorted(WORKLOADS))
def test_the_driver_never_pays_less_than_the_bound(workload: str, fact: str) -> None:
    profile = {
        "as profiled": PROFILE,
        "kept": replace_encoding(PROFILE, unlisted_pads="kept"),
        "16 ids": replace_encoding(PROFILE, velec_ids=tuple(range(1, 17))),
    }[fact]
    events = WORKLOADS[workload]()
    bound = workload_bounds(_model(profile), [s for _, s in events])[0]  # with the slot term
    assert 0 < bound <= encode_all(events, "driver", profile).bytes_per_update


# -- the true optimum on tiny boxes -----------------------------------------------------
# A slot: (selected, stored if the box drops unlisted pads, stored if it keeps them), the
# sets as bit masks over the tiny box's pads. A plan is any sequence of definitions (any
# pads on, any of the slot's possibly stored pads at 0 mA, selected or not), deselects,
# stim on and stim off; after each change the box must run the wanted pads under both
# readings of a redefinition. Dijkstra over every state finds the cheapest plan.


_TABLES: list = []  # the last search's (model, pads, slots, definitions, moves)


def _search_tables(model: CostModel, pads: list[int], slots: int) -> tuple[dict, dict]:
    """A state's moves depend on the state, the model, the pads and the slots alone: listed
    once, searched again for every wanted set and every sequence of the same tiny box (the
    same moves in the same order as generating them each time). Only the last box's are
    kept (a test goes through its sequences box by box)."""
    if not (_TABLES and _TABLES[0] is model and _TABLES[1] == pads and _TABLES[2] == slots):
        _TABLES[:] = [model, list(pads), slots, {}, {}]
    return _TABLES[3], _TABLES[4]


def _optimum(
    model: CostModel,
    pads: list[int],
    slots: int,
    states: list[frozenset],
    premise: bool = False,
) -> int:
    """``premise``: only plans where, after every command, no pad is in two selected slots'
    stored definitions and every pad wanted before and after the change runs, both on the
    box that drops unlisted pads (the re-listing term's P1 and P2)."""
    bit = {p: 1 << i for i, p in enumerate(pads)}
    every = (1 << len(pads)) - 1

    def mask(s: frozenset) -> int:
        return sum(bit[p] for p in s)

    def members(m: int) -> frozenset:
        return frozenset(p for p in pads if m & bit[p])

    def subsets(m: int):
        sub = m
        while True:
            yield sub
            if sub == 0:
                return
            sub = (sub - 1) & m

    definition, listed = _search_tables(model, pads, slots)

    def generate(state):
        stim, box = state
        yield model.stim_off if stim else model.stim_on, (not stim, box)
        for i, (sel, dropped, kept) in enumerate(box):
            others = box[:i] + box[i + 1 :]
            if sel:
                yield model.deselect, (stim, tuple(sorted(((False, dropped, kept), *others))))
            for on in range(every + 1):
                for zero in subsets(kept & ~on):
                    if not on and not zero:
                        continue  # the gate sends no definition without a pad
                    if (on, zero) not in definition:
                        definition[on, zero] = model.definition(members(on), members(zero))
                    cost = definition[on, zero]
                    new_kept = on | (kept & ~zero)
                    for s in (False, True):
                        slot = (s, on, new_kept)
                        yield cost, (stim, tuple(sorted((slot, *others))))

    def moves(state):
        if state not in listed:
            listed[state] = list(generate(state))
        return listed[state]

    def runs(state) -> bool | int:
        stim, box = state
        if not stim:
            return 0
        dropped = kept = 0
        for sel, d, k in box:
            if sel:
                dropped, kept = dropped | d, kept | k
        if model.unlisted == "kept":  # the profile knows the box keeps them: that reading
            return kept
        if model.unlisted == "dropped":
            return dropped
        return dropped if dropped == kept else -1

    def obeys(state, stay: int) -> bool:
        stim, box = state
        seen = 0
        for sel, d, _ in box:
            if sel:
                if seen & d:
                    return False  # P1: a pad in two selected slots
                seen |= d
        return not stay or (stim and stay & ~seen == 0)  # P2: no wanted pad stops

    start = (True, tuple((False, 0, 0) for _ in range(slots)))
    reached = {start: 0}
    previous = 0
    for wanted in states:
        target = mask(wanted)
        stay, previous = previous & target, target
        dist = dict(reached)
        heap = [(c, i, s) for i, (s, c) in enumerate(reached.items())]
        heapq.heapify(heap)
        tie = itertools.count(len(heap))
        done: dict = {}
        while heap:
            c, _, s = heapq.heappop(heap)
            if s in done:
                continue
            done[s] = c
            for dc, nxt in moves(s):
                if premise and not obeys(nxt, stay):
                    continue
                if nxt not in done and c + dc < dist.get(nxt, 1 << 60):
                    dist[nxt] = c + dc
                    heapq.heappush(heap, (c + dc, next(tie), nxt))
        reached = {s: c for s, c in done.items() if runs(s) == target}
    return min(reached.values())


def _tiny(model: CostModel, pads: list[int]) -> CostModel:
    return replace(
        model,
        on={p: model.on[p] for p in pads},
        zero={p: model.zero[p] for p in pads},
    )


def _sequences(pads: list[int], n: int, rng: random.Random) -> list[list[frozenset]]:
    hand = [
        [frozenset(pads[:2]), frozenset(), frozenset(pads[:2]), frozenset()],  # stim off/on
        [frozenset(pads[:1]), frozenset(pads[:2]), frozenset(pads[1:2]), frozenset()],
        [frozenset(pads), frozenset(pads[1:]), frozenset(pads[:1]), frozenset(pads)],
    ]
    out = [seq[:n] for seq in hand]
    every = [frozenset(c) for r in range(len(pads) + 1) for c in itertools.combinations(pads, r)]
    for _ in range(4):
        seq, last = [], frozenset()
        for _ in range(n):
            last = rng.choice([s for s in every if s != last])
            seq.append(last)
        out.append(seq)
    return out


@pytest.mark.parametrize(("pads", "slots"), [([3, 7, 12], 2), ([5, 33], 3)])
def test_the_bound_never_exceeds_the_true_optimum(pads: list[int], slots: int) -> None:
    base = _model()
    rng = random.Random(len(pads) * 10 + slots)
    for model in (base, variants(base, 10)["no_name"]):
        tiny = _tiny(model, pads)
        for seq in _sequences(pads, 3 if len(pads) == 3 else 4, rng):
            best = _optimum(tiny, pads, slots, seq)
            assert sum(change_bounds(tiny, seq)) <= best, seq


def _walks(pads: list[int], n: int, rng: random.Random) -> list[list[frozenset]]:
    """Six random walks of ``n`` states, one pad switched at a time."""
    out = []
    for _ in range(6):
        seq, on = [], set()
        while len(seq) < n:
            on ^= {rng.choice(pads)}
            seq.append(frozenset(on))
        out.append(seq)
    return out


def _release_runs(pads: list[int], n: int, rng: random.Random) -> list[list[frozenset]]:
    """Sequences where pads go off one by one more often than there are slots: all on, then
    released in some order (some come back on), and random walks of one pad at a time."""
    out = []
    for _ in range(6):
        order = rng.sample(pads, len(pads))
        seq = [frozenset(pads)]
        for k in range(1, len(pads)):
            seq.append(frozenset(order[k:]))
        while len(seq) < n:
            seq.append(frozenset(rng.sample(pads, rng.randint(1, len(pads)))))
        out.append(seq[:n])
    return out + _walks(pads, n, rng)


@pytest.mark.parametrize(("pads", "slots"), [([3, 7, 12], 1), ([5, 33], 1), ([3, 7, 12], 2)])
def test_the_slot_term_never_takes_the_bound_above_the_true_optimum(
    pads: list[int], slots: int
) -> None:
    """The bytes bound with its slot term (what the velec count forces) against the cheapest
    plan of all, under the profile's rule and under each fact it holds for; and it does
    say more than the per-change terms where pads go off one by one."""
    base = _model()
    rng = random.Random(len(pads) * 100 + slots)
    tighter = 0
    for model in (base, variants(base, 10)["no_name"], replace(base, unlisted="kept")):
        tiny = replace(_tiny(model, pads), slots=slots)
        for seq in _release_runs(pads, 4 if slots == 1 else 3, rng):
            best = _optimum(tiny, pads, slots, seq)
            per = sum(change_bounds(tiny, seq))
            extra = slot_extra(tiny, seq)
            assert per + extra <= best, (seq, per, extra, best)
            tighter += extra > 0
    assert tighter >= 6  # the term counts where releases outrun the slots


def test_one_slot_makes_every_release_that_leaves_pads_on_a_definition() -> None:
    model = replace(_tiny(_model(), [3, 5, 7]), slots=1)
    seq = [frozenset({3, 5, 7}), frozenset({5, 7}), frozenset({7})]
    paid = model.cheapest_definition - model.deselect
    assert slot_extra(model, seq) == 2 * paid
    # two slots: one of the two releases may empty a velec
    assert slot_extra(replace(model, slots=2), seq) == paid
    assert slot_extra(replace(model, slots=0), seq) == 0  # no slot term
    assert _optimum(model, [3, 5, 7], 1, seq) >= sum(change_bounds(model, seq)) + 2 * paid


def test_the_stim_off_shortcut_is_counted_where_it_exists() -> None:
    """Off and on again with the same pads: stim off, stim on. The bound must allow it
    (the search finds it), so it is no higher than those two commands there."""
    model = _tiny(_model(), [3, 5])
    seq = [frozenset({3, 5}), frozenset(), frozenset({3, 5})]
    bounds = change_bounds(model, seq)
    assert bounds[1:] == [model.stim_off, model.stim_on]
    assert (
        _optimum(model, [3, 5], 2, seq)
        == model.definition(frozenset({3, 5})) + model.stim_off + model.stim_on
    )


# -- to the wire --------------------------------------------------------------------------


def test_far_apart_changes_reach_the_wire_no_sooner_than_their_bytes() -> None:
    times = [0.0, 1.0, 2.0]
    assert to_wire_p99_floor(times, [0.010, 0.020, 0.005]) == pytest.approx(0.020)


def test_a_change_that_comes_early_may_start_from_an_older_state() -> None:
    # The 20 ms change comes 3 ms after the one before: a planner may leave that one
    # unsent until then, so only ... the larger of what is forced counts.
    assert to_wire_p99_floor([0.0, 0.003], [0.010, 0.020]) == pytest.approx(0.010)


def test_the_wire_floor_is_never_above_the_best_latencies_brute_force() -> None:
    """Every way of letting some changes start from an older state (their predecessor
    then late past the gap): the best p99 of all of them is never below the floor."""
    rng = random.Random(7)
    for _ in range(60):
        n = rng.randint(1, 7)
        times = sorted(rng.uniform(0, 0.1) for _ in range(n))
        wire = [rng.uniform(0.001, 0.03) for _ in range(n)]
        best = float("inf")
        for early in itertools.product((False, True), repeat=n):
            if early[0]:
                continue  # the first change starts from the known state
            lat = [0.0 if early[k] else wire[k] for k in range(n)]
            for k in range(1, n):
                if early[k]:
                    lat[k - 1] = max(lat[k - 1], times[k] - times[k - 1] + 1e-12)
            p99 = sorted(lat)[percentile_rank(n, 99)]
            best = min(best, p99)
        assert to_wire_p99_floor(times, wire) <= best + 1e-12


def test_a_box_that_drops_unlisted_pads_needs_no_zeros_beside_a_definition() -> None:
    model = replace(_model(), unlisted="dropped")
    seq = [frozenset({3, 5}), frozenset({5, 7})]  # 3 off, 7 on: one definition of {5, 7}
    assert change_bounds(model, seq)[1] == model.definition(frozenset({7}))
    unknown = replace(model, unlisted="unknown")
    assert change_bounds(unknown, seq)[1] == model.definition(frozenset({7}), frozenset({3}))


def test_the_driver_pays_at_least_the_bound_on_a_box_that_drops_unlisted_pads() -> None:
    profile = replace_encoding(PROFILE, unlisted_pads="dropped")
    for make in WORKLOADS.values():
        events = make()
        bound = workload_bounds(_model(profile), [s for _, s in events])[0]
        assert 0 < bound <= encode_all(events, "driver", profile).bytes_per_update


# -- the re-listing term (premises: no pad in two selected velecs, none stopped early) -----


def _lone_walks(pads: list[int], n: int, rng: random.Random) -> list[list[frozenset]]:
    """One pad a change (bursts' kind): pads coming on one by one, then going off one by one
    in some order, and random walks of one toggle at a time."""
    out = []
    for _ in range(4):
        order = rng.sample(pads, len(pads))
        ons = [frozenset(order[: k + 1]) for k in range(len(pads))]
        release = rng.sample(pads, len(pads))
        offs = [frozenset(release[k + 1 :]) for k in range(len(pads))]
        out.append((ons + offs)[:n])
    return out + _walks(pads, n, rng)


@pytest.mark.parametrize(("pads", "slots", "n"), [([3, 7, 12], 1, 5), ([3, 7, 12], 2, 5)])
def test_the_relisting_term_never_takes_the_bound_above_the_premise_planners_optimum(
    pads: list[int], slots: int, n: int
) -> None:
    """Per-change bytes plus the re-listing term against the cheapest plan among those
    that keep the premises (found by exhaustive search), under the profile's rule and the
    facts it holds for; and the term says more than the per-change terms and the slot
    term where pads share a velec."""
    base = _model()
    rng = random.Random(len(pads) * 1000 + slots)
    tighter = 0
    for model in (base, variants(base, 10)["no_name"], replace(base, unlisted="dropped")):
        tiny = replace(_tiny(model, pads), slots=slots)
        for seq in _lone_walks(pads, n, rng):
            best = _optimum(tiny, pads, slots, seq, premise=True)
            per = sum(change_bounds(tiny, seq))
            extra = relist_extra(tiny, seq)
            assert per + extra <= best, (seq, per, extra, best)
            tighter += extra > slot_extra(tiny, seq)
    assert tighter >= (6 if slots == 1 else 3)  # it bites less with two velecs for 3 pads


def test_a_release_from_a_shared_velec_pays_its_other_pads_and_the_kept_box_none() -> None:
    model = replace(_tiny(_model(), [3, 5, 7]), slots=1)
    # one velec: of the three lone onsets one founds it, two join (re-listing a pad); of
    # the two lone releases, whose pads run together, at most one is its velec's last
    seq = [
        frozenset({3}),
        frozenset({3, 5}),
        frozenset({3, 5, 7}),
        frozenset({5, 7}),
        frozenset({7}),
    ]
    on, zero = min(model.on.values()), min(model.zero.values())
    paid = model.base + on + zero - min(model.deselect, model.cheapest_definition)
    assert relist_extra(model, seq) == 2 * on + paid
    assert _optimum(model, [3, 5, 7], 1, seq, premise=True) >= (
        sum(change_bounds(model, seq)) + 2 * on + paid
    )
    # three velecs: each pad may have its own
    assert relist_extra(replace(model, slots=3), seq) == 0
    assert relist_extra(replace(model, unlisted="kept"), seq) == 0  # nothing re-listed


def test_the_most_intervals_at_a_depth_is_the_brute_force_most() -> None:
    rng = random.Random(11)
    for _ in range(300):
        spans = []
        for _ in range(rng.randint(0, 7)):
            a = rng.randint(0, 8)
            spans.append((a, a + rng.randint(1, 5)))
        depth = rng.randint(1, 3)
        best = 0
        for r in range(len(spans) + 1):
            for pick in itertools.combinations(spans, r):
                deepest = max((sum(a <= i < b for a, b in pick) for i in range(14)), default=0)
                if deepest <= depth:
                    best = max(best, r)
        assert most_at_depth(spans, depth) == best, (spans, depth)


@pytest.mark.parametrize("workload", sorted(WORKLOADS))
def test_the_drivers_planner_keeps_the_relisting_terms_premises(workload: str) -> None:
    """The premises the re-listing term holds under are true of the driver's planner:
    after every command of the encoding pass no pad is in two selected slots and no pad
    wanted before and after a change has stopped."""
    from psychotact.stim.planner import DeviceView, Slot, clear_slot, next_step

    enc = Encoder(PROFILE, Caps(global_cap_ma=6.0))
    view = DeviceView(slots={v: Slot(selected=False) for v in PROFILE.encoding.velec_ids})
    for vid in PROFILE.encoding.velec_ids:
        view = clear_slot(enc, view, vid, ANODES).after
    view = replace(view, stim_on=True)
    before: dict[int, PadDrive] = {}
    since: dict[int, int] = {}
    commands = 0
    for k, (_, pads) in enumerate(WORKLOADS[workload](), start=1):
        wanted = {p: PadDrive(amplitude_of(p), PROFILE.defaults.width_us) for p in pads}
        since.update({p: k for p in set(before) | set(wanted) if before.get(p) != wanted.get(p)})
        stay = set(before) & set(wanted)
        while (step := next_step(enc, view, wanted, ANODES, since=since)) is not None:
            view, commands = step.after, commands + 1
            held = [set(s.drives) for s in view.slots.values() if s.selected]
            assert sum(map(len, held)) == len(set().union(*held)), "a pad in two slots"
            assert stay <= set(view.active()), "a wanted pad stopped"
        assert set(view.active()) == set(wanted)
        before = wanted
    assert commands > 0
