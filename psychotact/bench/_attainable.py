"""What any planner must pay: a proven lower bound on the bytes of each pad-state change,
and on its time to the wire. Pure.

The model. The box holds velec slots; slot ``v`` has a selected flag and a stored
definition. A pad runs when stimulation is on and some selected slot's stored definition
drives it (amplitude > 0). Commands: a *definition* of ``v`` (lists pads at an amplitude,
``*selected 0|1``), a *deselect* of ``v``, ``stim on``, ``stim off``. The profile's rules
(``unlisted_pads = "unknown"``, ``reselect_restarts = false``): a pad left out of a
redefinition may keep its old value or lose it, so a correct planner leaves the box in the
wanted state under *both* readings; ``*selected 1`` alone does not restart a slot, so a
slot is selected only by a definition. Costs are the encoder's own bytes
(:func:`cost_model`): a definition listing the non-empty set ``L`` costs exactly
``base + sum(item(p))`` (``on`` at the pad's amplitude, ``zero`` at 0 mA); a deselect
``deselect`` bytes; ``stim on`` / ``stim off`` theirs. The states ``S_0 = {}`` (stimulation
on, every slot clean and deselected: how the bench starts), ``S_1 .. S_K`` are realised one
after another; ``A_k = S_k - S_{k-1}`` come on, ``R_k = S_{k-1} - S_k`` go off.

The bound, per change (:func:`change_bounds`); the commands each term counts are disjoint
from those of every other term, so the sum bounds the total.

1. ``A_k`` non-empty and stimulation on when change ``k`` starts (always so when
   ``S_{k-1}`` is not empty). A pad ``p`` of ``A_k`` runs in no selected slot under either
   reading, so it is in no selected slot's possibly-stored pads; deselects, ``stim on`` and
   ``stim off`` change no stored pad and select nothing, so some definition in change
   ``k`` lists ``p`` above 0 mA. Definitions cost ``base`` each plus their items, so
   change ``k`` pays ``>= base + sum(on[p] for p in A_k)``. Each ``p`` of ``R_k`` runs
   from a selected slot whose possibly-stored pads hold it: that slot is deselected
   (``>= deselect``) or a definition of it lists ``p`` at 0 mA (leaving ``p`` out keeps it
   under the "kept" reading): ``>= min(deselect, sum(zero[p] for p in R_k))`` more, the
   zeros in a definition counted above or in one of their own.
   ``stim off`` cannot help: stimulation is on at the end, and ``stim on`` restarts every
   selected slot.
2. ``S_{k-1}`` empty and stimulation off when change ``k`` starts: change ``k`` sends
   ``stim on``. Pads of ``S_{k-2}`` may still be selected and restart with it; a pad of
   ``N = S_k - S_{k-2}`` was in no selected slot at the start of change ``k-1``
   (stimulation was on then, ``S_{k-2}`` ran), so a definition in change ``k-1`` or ``k``
   lists it: ``>= stim_on + [N] (base + sum(on[p] for p in N))``. Change ``k-1`` ended
   with stimulation off, so it sent ``stim off``, the only command its own term (3)
   counts: these definitions are counted once. Change ``k`` pays the smaller of (1), (2).
3. ``A_k`` empty, ``R_k`` not: a deselect, a definition (``>= base + min zero``) or, if
   ``S_k`` is empty, ``stim off``: the least of them.

A profile fact changes the rules (:func:`variants`): with ``unlisted_pads = "kept"`` a
definition that lists nothing new may restart pads its slot stored, so (1) and (2) fall to
one shortest definition (``empty``); with ``"dropped"`` a redefinition that leaves a pad
out stops it, so (1) counts no zeros; without ``*name`` every definition is that many
bytes shorter. The per-change terms do not depend on how many slots there are (so they are loose where
slots fill up: SpD, SiD, bursts); the slot term below adds what the number of velec ids
forces.

The slot term (:func:`slot_extra`). Call a slot *live* while it is selected and its stored
definition drives a pad under the reading that the planner must also be right under
(the box that drops unlisted pads when the profile does not know; the kept reading under
``"kept"``). At most ``K = len(velec_ids)`` slots are live, and while any pad runs at
least one is. A slot becomes live only through a definition (``*selected 1`` alone does
not restart one: the profile's ``reselect_restarts = false``; with it true the term is
0). A *pure release* (``R_k`` non-empty, ``A_k`` empty, ``S_k`` not empty) that sends no
definition is *cheap*: stimulation is on before and after it, so each pad of ``R_k``
stops only because a slot that drove it is deselected, and that slot is no longer live:
a cheap release ends at least one live slot and starts none. Term (3) counted a pure
release at ``deselect``; one that sends a definition pays at least
``cheapest_definition``, the difference more. A change that adds pads pays one
definition in (1) or (2) (it may start one live slot at no more than counted); each
further definition in any change is at least ``min(base, empty)`` bytes that no term
counts. A change to the empty state may start any number (its definitions may be the next
change's term (2): counted there, so free here). So over the changes a dynamic programme
on the number of live slots ``L`` (0..K; a pure release either cheap, ``L`` down by at
least 1, or paying the difference and starting one; each extra start paid) gives the
least extra any planner pays: what the K slots force once more pads go off one by one
than slots can be emptied (a grasp let go, a contact receding). It adds to the bytes
bound; the to-wire bounds do not use it.

The re-listing term (:func:`relist_extra`), on two more premises, both true of the
driver's planner (a pad goes into one slot, a slot's redefinition lists every wanted pad
it holds, and it is deselected only once none is wanted): (P1) no pad is in two selected
velecs, (P2) no pad stops before the change that releases it. Only where the planner must
be right on a box that drops unlisted pads (``"unknown"``, ``"dropped"``). Then a running
pad never moves (a command touches one velec: moving ``r`` from ``v`` to ``w`` either
lists it in ``w`` while ``v`` drives it, against P1, or stops it first, against P2), and
every definition of a velec lists the pads it runs that stay on (left out, they drop, and
no other velec drives them). Call a velec's *incarnation* a maximal stretch of states in
which it runs a pad. A *lone onset* adds one pad and releases none: it *founds* an
incarnation (its velec ran nothing) or *joins* one, and then its definition re-lists at
least one running pad (``>= min(on)`` that term (1) did not count). A *lone release*
releases one pad and adds none: it is its incarnation's *final* change, or it leaves a pad
of its velec running and pays a definition listing that pad at its amplitude (and, under
``"unknown"``, the released one at 0 mA): ``base + min(on) [+ min(zero)]`` against the
``min(deselect, cheapest definition)`` term (3) counted. Founders of distinct
incarnations, and the pads of finals, run in distinct velecs, so no state has more than
``K`` founders (or final pads) running: at most as many lone onsets found, and lone
releases are final, as the largest family of their pads' intervals no state holds more
than ``K`` of (:func:`most_at_depth`). The rest pay the above. The term counts bytes of
pure releases beyond their own term, as the slot term does, so the bound adds the larger
of the two, not both.

To the wire (:func:`to_wire_p99_floor`). A planner that sends nothing for a change before
the change comes (it cannot know it; its one head start is what a ``stim off`` left
selected, counted in (2)) sends change ``k``'s counted bytes after the change comes,
when it starts from ``S_{k-1}``, i.e. whenever change ``k-1`` reached the wire before
change ``k`` came. So for each
``k``: its own time to the wire is at least its bytes' wire time ``b_k``, or change
``k-1``'s exceeds the gap ``g_k`` between them. For a level ``x``, each ``k`` with
``b_k >= x`` and ``g_k >= x`` forces a change at or above ``x`` in ``{k-1, k}``; the least
number of changes hitting all those pairs (greedy, exact for such intervals) is how many
must reach ``x``: if that is enough to put the p99 at ``x``, no such planner's p99 is
below ``x``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from psychotact.stim.commands import Encoder, PadDrive
from psychotact.stim.gate import RefusedLine


@dataclass(frozen=True)
class CostModel:
    """Bytes of each command the planners may send, as the encoder frames them."""

    base: int  # a definition listing >= 1 pad, its pad items aside (the shortest velec id)
    empty: int  # the shortest definition the gate lets through (no pad, or one)
    on: Mapping[int, int]  # bytes pad p adds to a definition at its amplitude
    zero: Mapping[int, int]  # ... at 0 mA
    deselect: int
    stim_on: int
    stim_off: int
    # Pads left out of a redefinition: "unknown" (the profile's rule: right either way),
    # "kept" or "dropped" (profile facts)
    unlisted: str = "unknown"
    # How many velecs may be live at once (the profile's velec ids); 0: no slot term
    # (a profile where ``*selected 1`` alone restarts a velec)
    slots: int = 0

    @property
    def cheapest_definition(self) -> int:
        items = [*self.on.values(), *self.zero.values()]
        return min(self.empty, self.base + min(items, default=0))

    def definition(self, on: frozenset[int], zero: frozenset[int] = frozenset()) -> int:
        if not on and not zero:
            return self.empty
        return self.base + sum(self.on[p] for p in on) + sum(self.zero[p] for p in zero)

    def naive(self, state: frozenset[int]) -> int:
        """The naive encoding's change: one definition of every pad (off ones at 0 mA)."""
        return self.definition(state, frozenset(self.zero) - state)


def cost_model(enc: Encoder, amps: Mapping[int, float], anodes: Sequence[int]) -> CostModel:
    """The costs of ``enc`` (its profile, its framing) for pads at ``amps`` (all the
    non-anode pads; the workload's amplitude per pad). Items are measured as what a pad
    adds to a definition that already lists another pad, so ``definition`` is exact."""
    prof = enc.profile
    width = prof.defaults.width_us
    pads = sorted(amps)
    vids = prof.encoding.velec_ids

    def size(vid: int, drives: Mapping[int, PadDrive]) -> int:
        cmd = enc.velec(vid, drives, selected=True, anodes=anodes)
        return len(enc.frame(cmd))

    def drive(p: int, amp: float) -> dict[int, PadDrive]:
        return {p: PadDrive(amp, width)}

    ref = pads[0]
    other = pads[1]

    def item(p: int, amp: float) -> int:
        q = other if p == ref else ref
        one = drive(q, amps[q])
        return size(vids[0], {**one, **drive(p, amp)}) - size(vids[0], one)

    on = {p: item(p, amps[p]) for p in pads}
    zero = {p: item(p, 0.0) for p in pads}
    base = min(size(v, drive(ref, amps[ref])) for v in vids) - on[ref]
    try:
        empty = min(size(v, {}) for v in vids)
    except RefusedLine:  # the gate sends no definition without a pad
        empty = base + min([*on.values(), *zero.values()])
    return CostModel(
        base=base,
        empty=empty,
        on=on,
        zero=zero,
        deselect=min(len(enc.frame(enc.deselect(v))) for v in vids),
        stim_on=len(enc.frame(enc.stim_on())),
        stim_off=len(enc.frame(enc.stim_off())),
        unlisted=prof.encoding.unlisted_pads,
        slots=0 if prof.encoding.reselect_restarts else len(vids),
    )


def name_bytes(enc: Encoder) -> int:
    """What ``*name <token>`` adds to a definition (the shortest velec id)."""
    return min(len(f" *name {enc.velec_name(v)}") for v in enc.profile.encoding.velec_ids)


def variants(model: CostModel, name_len: int) -> dict[str, CostModel]:
    """The model under each profile fact a lab could establish."""
    return {
        "unlisted_pads_kept": replace(model, unlisted="kept"),
        "no_name": replace(model, base=model.base - name_len, empty=model.empty - name_len),
    }


def change_bounds(model: CostModel, states: Sequence[frozenset[int]]) -> list[int]:
    """Per change ``S_{k-1} -> S_k`` (``S_0`` empty), the bytes the argument above counts
    for it: their sum is at most what any planner sends for the whole sequence."""
    out: list[int] = []
    before2: frozenset[int] | None = None  # S_{k-2}; None before the first change
    before: frozenset[int] = frozenset()
    for state in states:
        added, released = state - before, before - state
        if added:
            kept = model.unlisted == "kept"
            listing = model.cheapest_definition if kept else model.definition(added)
            cost = listing
            if released and model.unlisted != "dropped":
                cost += min(model.deselect, sum(model.zero[p] for p in released))
            if not before and before2 is not None:  # (2): stimulation may be off
                staged = state - before2
                stage = model.cheapest_definition if kept else model.definition(staged)
                cost = min(cost, model.stim_on + (stage if staged else 0))
        elif released:
            cost = min(model.deselect, model.cheapest_definition)
            if not state:
                cost = min(cost, model.stim_off)
        else:
            cost = 0  # not a change
        out.append(cost)
        before2, before = before, state
    return out


SLOT_PREMISE = (
    "the per-change bytes above, plus: a release that sends no definition deselects a velec "
    "that ran, a velec runs again only after a definition, and at most len(velec_ids) run "
    "at once, so releases beyond what the running velecs can absorb each pay a definition"
)


def slot_extra(model: CostModel, states: Sequence[frozenset[int]]) -> int:
    """The bytes no per-change term counts that the slot count forces on every planner
    (the module's slot term): a dynamic programme over the number of live slots."""
    k = model.slots
    if k <= 0:
        return 0
    cheapest = model.cheapest_definition
    paid = max(0, cheapest - min(model.deselect, cheapest))  # a pure release's definition
    start = min(model.base, model.empty)  # each further definition
    never = 1 << 60
    best = [0] + [never] * k  # live slots -> least extra so far (none live at S_0)
    before: frozenset[int] = frozenset()
    for state in states:
        added, released = state - before, before - state
        lowest = 1 if state else 0  # a running pad runs from a live slot
        new = [never] * (k + 1)
        for live, cost in enumerate(best):
            if cost >= never:
                continue
            # (extra, live slots it may end with at no further cost, may it start more)
            ways: list[tuple[int, int, bool]]
            if not state:  # to the empty state: may stage the next change's definitions
                ways = [(0, k, False)]
            elif added:  # its counted definition may start one slot
                ways = [(0, live + 1, True)]
            elif released:  # cheap (no definition: ends one, starts none), or paid
                ways = [(0, live - 1, False), (paid, live + 1, True)]
            else:  # not a change
                ways = [(0, live, True)]
            for extra, free, more in ways:
                for after in range(lowest, (k if more else min(k, free)) + 1):
                    total = cost + extra + start * max(0, after - free)
                    new[after] = min(new[after], total)
        best, before = new, state
    return min(best)


RELIST_PREMISE = (
    "or, if larger, on two more premises true of the driver's planner (no pad in two "
    "selected velecs, none stopped before its release): a velec's redefinition re-lists "
    "the pads it runs (the box may drop unlisted pads), so a lone onset that joins a "
    "running velec, and a lone release that leaves one running, pay them; at most "
    "len(velec_ids) velecs run, so lone onsets found one, and lone releases end one, no "
    "more often than the most of their pads' intervals no state holds more than that "
    "many of"
)


def most_at_depth(spans: Sequence[tuple[int, int]], depth: int) -> int:
    """The most of ``spans`` (``[start, end)`` in state indices) one can pick with no index
    inside more than ``depth`` picked ones: greedy by end, exact for intervals (the pick
    with the earliest end blocks no more of what follows than any other would)."""
    if depth <= 0:
        return 0
    cover: dict[int, int] = {}
    picked = 0
    for start, end in sorted(spans, key=lambda s: (s[1], s[0])):
        if all(cover.get(i, 0) < depth for i in range(start, end)):
            for i in range(start, end):
                cover[i] = cover.get(i, 0) + 1
            picked += 1
    return picked


def relist_extra(model: CostModel, states: Sequence[frozenset[int]]) -> int:
    """The bytes that re-listing a velec's running pads forces beyond the per-change terms
    (the module's re-listing term, on its premises P1 and P2). 0 where the box keeps
    unlisted pads, or where no velec count applies."""
    k = model.slots
    if k <= 0 or model.unlisted not in ("unknown", "dropped") or not model.on:
        return 0
    on_min = min(model.on.values())
    zero_min = min(model.zero.values()) if model.unlisted == "unknown" else 0
    counted = min(model.deselect, model.cheapest_definition)  # term (3): a pure release
    paid = max(0, model.base + on_min + zero_min - counted)
    end = len(states)
    came: dict[int, tuple[int, bool]] = {}  # running pad -> (state it came on in, lone?)
    brought: list[tuple[int, int]] = []  # intervals of the pads lone onsets brought
    ended: list[tuple[int, int]] = []  # ... of the pads lone releases ended
    before: frozenset[int] = frozenset()
    for i, state in enumerate(states):
        added, released = state - before, before - state
        for p in released:
            start, lone = came.pop(p)
            if lone:
                brought.append((start, i))
            if len(released) == 1 and not added:
                ended.append((start, i))
        for p in added:
            came[p] = (i, len(added) == 1 and not released)
        before = state
    brought += [(start, end) for start, lone in came.values() if lone]
    # at most most_at_depth(...) of them found a velec / are a velec's final release
    joins = len(brought) - most_at_depth(brought, k)
    leave_running = len(ended) - most_at_depth(ended, k)
    return joins * on_min + leave_running * paid


def percentile_rank(n: int, q: float) -> int:
    """The index the benches' percentile picks in ``n`` sorted values."""
    return min(n - 1, max(0, round(q / 100 * (n - 1))))


def to_wire_p99_floor(times: Sequence[float], wire_s: Sequence[float], q: float = 99) -> float:
    """The least p``q`` of change -> last byte on the wire that a planner as above reaches,
    changes at ``times`` needing at least ``wire_s`` on the wire each (seconds)."""
    n = len(times)
    if n != len(wire_s):
        raise ValueError("one wire time per change")
    if n == 0:
        return 0.0
    need = n - percentile_rank(n, q)  # values at or above the p-th for it to be >= x
    gaps = [float("inf")] + [times[k] - times[k - 1] for k in range(1, n)]
    for x in sorted({min(b, g) for b, g in zip(wire_s, gaps, strict=True)}, reverse=True):
        if x <= 0:
            break
        forced = [k for k in range(n) if wire_s[k] >= x and gaps[k] >= x]
        hit, last = 0, -2  # greedy hitting set of the pairs {k-1, k}: take k itself
        for k in forced:
            if k - 1 > last and k > last:
                hit, last = hit + 1, k
        if hit >= need:
            return x
    return 0.0


def workload_bounds(
    model: CostModel, states: Sequence[frozenset[int]]
) -> tuple[float, float, list[int]]:
    """(bound bytes per change, naive bytes per change, the bound per change). The bytes
    bound adds the larger of the slot term (:func:`slot_extra`) and the re-listing term
    (:func:`relist_extra`); the per-change list does neither."""
    per = change_bounds(model, states)
    naive = sum(model.naive(s) for s in states)
    extra = max(slot_extra(model, states), relist_extra(model, states))
    return (sum(per) + extra) / len(states), naive / len(states), per


__all__ = [
    "RELIST_PREMISE",
    "SLOT_PREMISE",
    "CostModel",
    "change_bounds",
    "cost_model",
    "most_at_depth",
    "name_bytes",
    "relist_extra",
    "slot_extra",
    "to_wire_p99_floor",
    "variants",
    "workload_bounds",
]
