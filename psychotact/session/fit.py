"""The fit of the simulated population to the thesis, and what it is checked against.

What is fitted: only the parameters :func:`~psychotact.session.subject_model.fitted`
names (today one: the typical subject's ``decision_noise``), shared by all five tasks,
to the five task means of Table 5.1 (least squares over a grid, ``psychotact bench fit``),
on subjects :data:`FIT_SUBJECTS` of the population. What is not fitted, and only checked,
on other subjects (:data:`CHECK_SUBJECTS`): every per-class recall and confusion that
sections 5.4-5.5 state (:data:`PAPER_CELLS`), the task means, the spread of accuracies
between subjects (Table 5.1's SDs), and everything else in
:mod:`~psychotact.session.subject_model` and the hand's
:class:`~psychotact.eskin.simulator.GraspVariability` (sources or guesses).

The grasps come from a :class:`~psychotact.session.rehearsal.GraspPool` per task (one
hand, seed ``hand_seed``), so that one evaluation costs seconds. Subjects share a pool's
grasps, so what a pool happened to draw moves the pooled figures too: the report says by
how much, the same check on the pools of other hands beside the main one's.
Deterministic: the same arguments, the same report.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId
from psychotact.session.rehearsal import Bench, GraspPool, Study, pooled_study
from psychotact.session.skin import POSITIONS, SCALARS, perceive
from psychotact.session.subject_model import Population, SubjectParameters

TASKS = ("FD", "SiD", "PD", "SpD", "HD")
# Table 5.1: validation accuracy, mean and SD across the five subjects (%)
TABLE_5_1 = {
    "FD": (94.7, 6.5),
    "SiD": (82.0, 5.7),
    "PD": (82.7, 10.1),
    "SpD": (71.0, 15.2),
    "HD": (76.0, 7.6),
}
# Sections 5.4-5.5 (Fig. 5.7, pooled over subjects): (shown, answered) -> share of shown
PAPER_CELLS: dict[str, dict[tuple[str, str], float]] = {
    "FD": {
        ("thumb", "thumb"): 1.00,
        ("index", "index"): 0.913,
        ("middle", "middle"): 1.00,
        ("ring", "ring"): 0.957,
        ("little", "little"): 0.913,
        ("palm", "palm"): 0.957,
    },
    "SiD": {
        ("size4", "size4"): 0.92,
        ("size3", "size2"): 0.16,
        ("size2", "size1"): 0.12,
        ("size2", "size3"): 0.12,
    },
    "PD": {
        ("close100", "close100"): 0.92,
        ("close85", "close85"): 0.72,
        ("close85", "close70"): 0.12,
        ("close85", "close100"): 0.16,
        ("close70", "close85"): 0.16,
    },
    "SpD": {
        ("speed1", "speed1"): 0.64,
        ("speed2", "speed2"): 0.68,
        ("speed3", "speed3"): 0.72,
        ("speed4", "speed4"): 0.80,
    },
    "HD": {
        ("soft", "soft"): 1.00,
        ("hard", "hard"): 0.48,
        ("hard", "medium"): 0.52,
    },
}
CELL_TOLERANCE = 0.15  # issue 27, item 4
MEAN_TOLERANCE = 10.0  # points
FIT_GRID = (0.0, 0.25, 0.5, 1.0, 2.0)  # decision_noise values tried
CHECK_SUBJECTS = range(0, 50)  # the 50-subject test's, and the report's
FIT_SUBJECTS = range(50, 100)  # others: the check is not on the subjects fitted


@dataclass(frozen=True)
class Pools:
    """One grasp pool per task (the slow part, made once for every evaluation)."""

    pools: dict[str, GraspPool]

    @classmethod
    def build(cls, per_class: int = 15, hand_seed: int = 0, tasks: Sequence[str] = TASKS) -> Pools:
        return cls(
            {t: GraspPool(Bench.build(protocol_for(t)), per_class, seed=hand_seed) for t in tasks}
        )

    def studies(self, population: Population, subjects: Sequence[int]) -> dict[str, Study]:
        return {t: pooled_study(p, subjects, population) for t, p in self.pools.items()}


def means(studies: dict[str, Study]) -> dict[str, float]:
    return {t: 100 * statistics.fmean(s.accuracies()) for t, s in studies.items()}


def loss(studies: dict[str, Study]) -> float:
    """Sum of squared deviations of the task means from Table 5.1 (points squared)."""
    return sum((m - TABLE_5_1[t][0]) ** 2 for t, m in means(studies).items())


@dataclass(frozen=True)
class FitResult:
    grid: tuple[tuple[float, dict[str, float], float], ...]  # (value, task means, loss)
    best: float
    subjects: Sequence[int]
    per_class: int
    hand_seed: int


def fit(
    pools: Pools,
    subjects: Sequence[int] = FIT_SUBJECTS,
    grid: Sequence[float] = FIT_GRID,
    typical: SubjectParameters | None = None,
) -> FitResult:
    """The typical ``decision_noise`` that brings the task means closest to Table 5.1."""
    base = typical or SubjectParameters()
    rows = []
    for value in grid:
        pop = Population(typical=replace(base, decision_noise=value))
        st = pools.studies(pop, subjects)
        rows.append((value, means(st), loss(st)))
    best = min(rows, key=lambda r: r[2])[0]
    first = next(iter(pools.pools.values()))
    return FitResult(tuple(rows), best, subjects, first.per_class, first.seed)


# --- what the box delivers, and what a practised observer makes of it ---------------------
# the delivered features shown per class (the noiseless percept's, in natural units)
DELIVERED = ("log_spread", "log_total", "log_duration", "log_count", "level")
# noisy percepts per grasp (half to learn the classes, half to test): the practised
# observer's figures move with it (HD's mean, hand seed 0: 70.0 at 40, 74.9 at 160),
# so they are what this observer reaches, not the most that any observer could
PRACTISED_PERCEPTS = 160
MAP_COMPONENTS = 8  # where: the map's leading principal components


def delivered(pool: GraspPool, params: SubjectParameters | None = None) -> dict[str, np.ndarray]:
    """Class -> the noiseless percept's scalar features (``SCALARS``) of every grasp of the
    pool (rows: grasps; NaN: a place not felt): what the box delivered, before any noise."""
    p = params or SubjectParameters()
    skin = pool.bench.skin  # the rehearsal's observers'
    rng = np.random.default_rng(0)  # unused at noise 0
    return {
        c: np.array([perceive(g["latched"].changes, skin, p, rng, noise=0.0).scalars for g in gs])
        for c, gs in pool.grasps.items()
    }


def natural(name: str, values: np.ndarray, params: SubjectParameters) -> np.ndarray:
    """A delivered feature in natural units: seconds for times, pads for counts."""
    if name == "level":
        return values
    out = np.exp(values)
    return out if name == "log_count" else out - params.simultaneity_s


def practised_observer(
    pool: GraspPool,
    params: SubjectParameters | None = None,
    percepts: int = PRACTISED_PERCEPTS,
    seed: int = 0,
    map_components: int = MAP_COMPONENTS,
) -> dict[tuple[str, str], float]:
    """The confusion (shown, answered) -> share of a practised observer of ``pool``'s
    grasps with ``params``'s acuities: no novice noise, no lapse, no decision noise, no
    memory limit. It knows each class's percepts as a Gaussian with its own full
    covariance, learned from ``percepts / 2`` noisy percepts of every grasp (every scalar
    felt in every class, and the map's ``map_components`` leading principal components),
    and names the likeliest class of each of the other half.

    It is an observer with these acuities, tested on fresh percepts of the grasps the
    rehearsal's subjects meet, so what it reaches is within reach at these acuities on
    these grasps: a figure the simulated subject misses but it reaches is the subject's
    miss, not the box's. It is not the best observer there is, and bounds nothing from
    above: a Gaussian fitted to finite percepts is not the classes' true distribution
    (its figures move with ``percepts`` and fall with needless ``map_components``), so a
    figure it does not reach may still be within reach. Nor does any single recall of it
    bound a subject's: a bias towards a class buys that class's recall with the others'."""
    p = params or SubjectParameters()
    skin = pool.bench.skin  # the rehearsal's observers'
    rng = np.random.default_rng([seed, 0x1DEA])
    ids = list(pool.grasps)
    scalars: dict[str, np.ndarray] = {}
    maps: dict[str, np.ndarray] = {}
    for c in ids:
        seen = [
            perceive(g["latched"].changes, skin, p, rng)
            for g in pool.grasps[c]
            for _ in range(percepts)
        ]
        scalars[c] = np.array([q.scalars for q in seen])
        maps[c] = np.array([q.map for q in seen])
    every = np.concatenate(list(scalars.values()))
    keep = ~np.isnan(every).any(axis=0)  # felt in every class
    keep[keep] = every[:, keep].var(axis=0) > 1e-12  # and not the same in all
    allmaps = np.concatenate(list(maps.values()))
    centre = allmaps.mean(axis=0)
    _, _, vt = np.linalg.svd(allmaps - centre, full_matrices=False)
    axes = vt[:map_components].T
    x = {c: np.hstack((scalars[c][:, keep], (maps[c] - centre) @ axes)) for c in ids}
    learned: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
    for c in ids:
        a = x[c][::2]
        cov = np.cov(a.T) + 1e-9 * np.eye(a.shape[1])
        learned[c] = (a.mean(axis=0), np.linalg.inv(cov), float(np.linalg.slogdet(cov)[1]))
    out: dict[tuple[str, str], float] = {}
    for c in ids:
        test = x[c][1::2]
        ll = []
        for k in ids:
            m, inv, logdet = learned[k]
            d = test - m
            ll.append(-0.5 * np.einsum("ni,ij,nj->n", d, inv, d) - 0.5 * logdet)
        named = np.bincount(np.argmax(ll, axis=0), minlength=len(ids)) / len(test)
        out.update({(c, k): float(v) for k, v in zip(ids, named, strict=True)})
    return out


def mean_recall(confusion: dict[tuple[str, str], float]) -> float:
    """Mean recall (points) of a confusion with equal classes."""
    ids = {a for a, _ in confusion}
    return 100 * statistics.fmean(confusion[(c, c)] for c in ids)


def cell_rows(studies: dict[str, Study]) -> list[tuple[str, str, str, float, float, bool]]:
    """(task, shown, answered, paper, simulated, within tolerance) for every stated cell."""
    out = []
    for t, cells in PAPER_CELLS.items():
        if t not in studies:
            continue
        conf = studies[t].confusion()
        for (a, b), want in cells.items():
            got = conf[(a, b)]
            out.append((t, a, b, want, got, abs(got - want) <= CELL_TOLERANCE + 1e-9))
    return out


def _span(r: Sequence[int]) -> str:
    return f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0])


def report(
    result: FitResult,
    check: dict[str, Study],
    check_subjects: Sequence[int],
    others: dict[int, dict[str, Study]] | None = None,
    pools: Pools | None = None,
) -> str:
    """The fit report (Markdown): what was fitted and to what, what was only checked.
    ``others``: hand seed -> the same check on that hand's pools (the range columns)."""
    others = others or {}
    seeds = [result.hand_seed, *others]
    every = [check, *others.values()]
    lines = [
        "# Fit of the simulated population (`psychotact bench fit`)",
        "",
        f"Grasps: one pool per task, {result.per_class} grasps per class, hand seed "
        f"{result.hand_seed}. Fit on subjects {_span(result.subjects)} of the default "
        f"population; checked on subjects {_span(check_subjects)} (others: the check is "
        "not on the subjects fitted)"
        + (
            f", and the same check on the pools of hand seeds "
            f"{', '.join(map(str, others))} (the range columns: how much what a pool "
            "happened to draw moves a figure)."
            if others
            else "."
        ),
        "",
        "## Fitted",
        "",
        "One parameter, shared by all five tasks: the typical subject's `decision_noise`, "
        "to the five means of Table 5.1 (least squares over the grid). Nothing else was "
        "fitted: every other parameter is at its source's value or a stated guess "
        "(`psychotact/session/subject_model.py`, `psychotact/eskin/simulator.py` "
        "GraspVariability).",
        "",
        "| decision_noise | " + " | ".join(TASKS) + " | loss |",
        "|---|" + "---|" * len(TASKS) + "---|",
    ]
    for value, m, lo in result.grid:
        mark = " (best)" if value == result.best else ""
        lines.append(
            f"| {value:g}{mark} | "
            + " | ".join(f"{m[t]:.1f}" for t in TASKS if t in m)
            + f" | {lo:.0f} |"
        )
    rng = " | range (hand seeds " + ", ".join(map(str, seeds)) + ")" if others else ""
    lines += [
        "",
        f"## Checked at the fitted value ({len(check_subjects)} subjects; not fitted)",
        "",
        "| task | mean (paper) | mean (simulated) | SD between subjects (paper) | "
        f"SD (simulated){rng} |",
        "|---|---|---|---|---|" + ("---|" if others else ""),
    ]
    for t in TASKS:
        if t not in check:
            continue
        acc = [100 * a for a in check[t].accuracies()]
        got, sd = statistics.fmean(acc), statistics.stdev(acc) if len(acc) > 1 else math.nan
        want, want_sd = TABLE_5_1[t]
        off = "" if abs(got - want) <= MEAN_TOLERANCE else " (off by more than 10)"
        span = ""
        if others:
            ms = [100 * statistics.fmean(st[t].accuracies()) for st in every]
            span = f" | {min(ms):.1f}-{max(ms):.1f}"
        lines.append(f"| {t} | {want} | {got:.1f}{off} | {want_sd} | {sd:.1f}{span} |")
    lines += [
        "",
        "Every recall and confusion sections 5.4-5.5 state (pooled over subjects):",
        "",
        f"| task | shown -> answered | paper | simulated | within 0.15{rng} |",
        "|---|---|---|---|---|" + ("---|" if others else ""),
    ]
    spans = {
        (t, a, b): [st[t].confusion()[(a, b)] for st in every] for t, a, b, *_ in cell_rows(check)
    }
    for t, a, b, paper, share, within in cell_rows(check):
        span = ""
        if others:
            v = spans[(t, a, b)]
            span = f" | {min(v):.2f}-{max(v):.2f}"
        lines.append(
            f"| {t} | {a} -> {b} | {paper:.3f} | {share:.2f} | {'yes' if within else 'NO'}{span} |"
        )
    lines += ["", "Every class of every task (rows: shown; columns: answered):", ""]
    for t in TASKS:
        if t not in check:
            continue
        ids = check[t].class_ids
        conf = check[t].confusion()
        lines += [f"{t}:", "", "| | " + " | ".join(ids) + " |", "|---|" + "---|" * len(ids)]
        for a in ids:
            lines.append(f"| {a} | " + " | ".join(f"{conf[(a, b)]:.2f}" for b in ids) + " |")
        lines.append("")
    if pools is not None:
        lines += box_section(pools, check)
        lines += miss_section(pools, check)
    return "\n".join(lines).rstrip() + "\n"


def box_section(
    pools: Pools, check: dict[str, Study] | None = None, params: SubjectParameters | None = None
) -> list[str]:
    """The report's last part: what the box delivers per class (the noiseless percept), a
    practised observer's confusion at the typical subject's acuities
    (:func:`practised_observer`), and, for every figure of ``check`` that misses the
    paper's, what the practised observer gets there."""
    p = params or SubjectParameters()
    lines = [
        "## What the box delivers, and what a practised observer makes of it",
        "",
        "Per class, over the pool's grasps (mean and SD, the noiseless percept of the "
        "latched coding's delivery): spread = first to last felt onset (s), total = first "
        "onset to last offset (s), held = how long a pad is felt on average (s), pads = "
        "pads felt, level = intensity (0 at threshold, 1 at the working amplitude).",
        "",
        "| task | class | spread | total | held | pads | level |",
        "|---|---|---|---|---|---|---|",
    ]
    ix = [SCALARS.index(n) for n in DELIVERED]
    for t, pool in pools.pools.items():
        for c, rows in delivered(pool, p).items():
            cells = []
            for n, i in zip(DELIVERED, ix, strict=True):
                v = natural(n, rows[:, i], p)
                f = ".0f" if n == "log_count" else ".2f"
                cells.append(f"{np.mean(v):{f}} ± {np.std(v):{f}}")
            lines.append(f"| {t} | {c} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "A practised observer at the typical subject's acuities (`session/fit.py` "
        "`practised_observer`: no novice noise, no lapse, no decision noise; each class's "
        "percepts known as a Gaussian with its own covariance, over every scalar felt in "
        f"every class and the map's {MAP_COMPONENTS} leading components, learned from "
        f"{PRACTISED_PERCEPTS // 2} noisy percepts of every grasp and tested on as many "
        "fresh ones of the same grasps, the grasps the rehearsal's subjects meet). What it "
        "reaches is within reach at these acuities. It is not the best observer there is "
        "and bounds nothing from above: its figures move with what it learns from "
        f"(the means learned from {PRACTISED_PERCEPTS // 8} and from "
        f"{PRACTISED_PERCEPTS // 2} percepts a grasp), so a figure it misses may "
        "still be within reach. Recall per class, practised (paper where sections 5.4-5.5 "
        "state it):",
        "",
        f"| task | mean: practised, from {PRACTISED_PERCEPTS // 8} / "
        f"{PRACTISED_PERCEPTS // 2} (paper) | recall per class: practised (paper) |",
        "|---|---|---|",
    ]
    practised: dict[str, dict[tuple[str, str], float]] = {}
    for t, pool in pools.pools.items():
        conf = practised[t] = practised_observer(pool, p)
        paper = PAPER_CELLS.get(t, {})
        per = ", ".join(
            f"{c} {conf[(c, c)]:.2f}" + (f" ({paper[(c, c)]:.2f})" if (c, c) in paper else "")
            for c in pool.grasps
        )
        few = mean_recall(practised_observer(pool, p, percepts=PRACTISED_PERCEPTS // 4))
        lines.append(f"| {t} | {few:.1f} / {mean_recall(conf):.1f} ({TABLE_5_1[t][0]}) | {per} |")
    if check is None:
        return lines
    lines += [
        "",
        "Every figure the check misses, beside the practised observer's. Where the "
        "simulated subject falls short of the paper and the practised observer does not, "
        "the miss is the simulated subject's (less practised: novice noise, the "
        "protocol's few examples, lapses, decision noise), not the box's; where both "
        "are better than the paper, the box delivers more than the paper's subjects "
        "made of it at these acuities.",
        "",
        "| task | figure | paper | within tolerance | simulated | practised |",
        "|---|---|---|---|---|---|",
    ]
    for t, a, b, want, got, ok in cell_rows(check):
        if ok or t not in practised:
            continue
        lo, hi = max(want - CELL_TOLERANCE, 0.0), min(want + CELL_TOLERANCE, 1.0)
        lines.append(
            f"| {t} | {a} -> {b} | {want:.3f} | {lo:.2f}-{hi:.2f} | {got:.2f} "
            f"| {practised[t][(a, b)]:.2f} |"
        )
    for t, got in means(check).items():
        want = TABLE_5_1[t][0]
        if abs(got - want) <= MEAN_TOLERANCE or t not in practised:
            continue
        lines.append(
            f"| {t} | mean | {want} | {want - MEAN_TOLERANCE:.1f}-{want + MEAN_TOLERANCE:.1f} "
            f"| {got:.1f} | {mean_recall(practised[t]):.1f} |"
        )
    return lines


# --- why the misses are missed ---------------------------------------------------------
GROUP_SIZE = 5  # the paper's subjects (Table 5.1: n = 5)
GROUPS = 20_000  # random paper-sized groups drawn from the checked subjects


def subject_counts(study: Study) -> np.ndarray:
    """(subjects, shown, answered): each subject's validation confusion counts."""
    ix = {c: i for i, c in enumerate(study.class_ids)}
    out = np.zeros((len(study.responses), len(ix), len(ix)))
    for k, rs in enumerate(study.responses):
        for r in rs:
            if r.phase == PhaseId.VALIDATION:
                out[k, ix[r.shown], ix[r.answered]] += 1
    return out


def paper_sized_groups(
    study: Study, size: int = GROUP_SIZE, groups: int = GROUPS, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``groups`` random sets of ``size`` distinct subjects of ``study`` (each a study the
    size of the paper's, of this population): (each group's pooled confusion as row
    shares: groups x shown x answered, each group's accuracy)."""
    counts = subject_counts(study)
    rng = np.random.default_rng([seed, 0x5A5])
    pick = np.argsort(rng.random((groups, len(counts))), axis=1)[:, :size]
    sums = counts[pick].sum(axis=1)
    rows = sums.sum(axis=2, keepdims=True)
    shares = np.divide(sums, rows, out=np.zeros_like(sums), where=rows > 0)
    accuracy = np.trace(sums, axis1=1, axis2=2) / sums.sum(axis=(1, 2))
    return shares, accuracy


def reaching(values: np.ndarray, paper: float, pooled: float) -> float:
    """The share of ``values`` at the paper's figure or beyond it, seen from ``pooled``."""
    if paper >= pooled:
        return float(np.mean(values >= paper - 1e-9))
    return float(np.mean(values <= paper + 1e-9))


def timing_by_class(
    pool: GraspPool, params: SubjectParameters | None = None
) -> dict[str, tuple[float, float, float]]:
    """Class -> (mean, SD in seconds, SD in log units) of the spread the box delivers
    (first to last felt onset, the noiseless percept), over the pool's grasps."""
    p = params or SubjectParameters()
    i = SCALARS.index("log_spread")
    out = {}
    for c, rows in delivered(pool, p).items():
        secs = natural("log_spread", rows[:, i], p)
        out[c] = (float(np.mean(secs)), float(np.std(secs)), float(np.std(rows[:, i])))
    return out


def region_centres_mm(
    pool: GraspPool, params: SubjectParameters | None = None
) -> dict[str, np.ndarray]:
    """FD class (a hand region) -> the centre of its pads on the forearm (mm)."""
    from psychotact.model.hand import region_sensors

    p = params or SubjectParameters()
    mapping = pool.bench.mapping
    out = {}
    for c in pool.grasps:
        pads = sorted({pad for s in region_sensors(c) for pad in mapping.sensors.get(s, ())})
        out[c] = POSITIONS[np.array(pads) - 1].mean(axis=0) * p.pad_pitch_mm
    return out


def miss_section(pools: Pools, check: dict[str, Study]) -> list[str]:
    """For every figure ``check`` misses: what five-subject studies of these subjects show
    (the paper pooled five), and the numbers behind why the figure is missed."""
    p = SubjectParameters()
    misses = [(t, a, b, want, got) for t, a, b, want, got, ok in cell_rows(check) if not ok]
    mean_misses = [
        (t, TABLE_5_1[t][0], got)
        for t, got in means(check).items()
        if abs(got - TABLE_5_1[t][0]) > MEAN_TOLERANCE
    ]
    if not misses and not mean_misses:
        return []
    lines = [
        "",
        "## Why the misses are missed",
        "",
        f"The paper pooled {GROUP_SIZE} subjects (25 trials a class). {GROUPS} random groups "
        f"of {GROUP_SIZE} of the checked subjects are as many studies of this size of the "
        "simulated population: how far one such study's figure strays from the 50 "
        "subjects', and how many of them reach the paper's figure (at it or beyond, seen "
        "from the simulated one).",
        "",
        f"| task | figure | paper | simulated (50) | groups of {GROUP_SIZE}: 5-95 % "
        "| groups reaching the paper's |",
        "|---|---|---|---|---|---|",
    ]
    groups = {t: paper_sized_groups(check[t]) for t in {m[0] for m in misses + mean_misses}}
    for t, a, b, want, got in misses:
        ix = {c: i for i, c in enumerate(check[t].class_ids)}
        v = groups[t][0][:, ix[a], ix[b]]
        lo, hi = np.percentile(v, [5, 95])
        lines.append(
            f"| {t} | {a} -> {b} | {want:.3f} | {got:.2f} | {lo:.2f}-{hi:.2f} "
            f"| {reaching(v, want, got):.4f} |"
        )
    for t, want, got in mean_misses:
        v = 100 * groups[t][1]
        lo, hi = np.percentile(v, [5, 95])
        lines.append(
            f"| {t} | mean | {want} | {got:.1f} | {lo:.1f}-{hi:.1f} "
            f"| {reaching(v, want, got):.4f} |"
        )
    missed = {m[0] for m in misses + mean_misses}
    if "SpD" in missed and "SpD" in pools.pools:
        timing = timing_by_class(pools.pools["SpD"], p)
        ids = list(timing)
        apart = [
            abs(
                math.log(timing[x][0] + p.simultaneity_s)
                - math.log(timing[y][0] + p.simultaneity_s)
            )
            / p.weber_duration
            for x, y in itertools.pairwise(ids)
        ]
        lines += [
            "",
            "SpD. The spread the box delivers (first to last felt onset), per speed: "
            + ", ".join(
                f"{c} {m:.2f} s, SD {sd:.3f} s (log-SD {lsd:.3f})"
                for c, (m, sd, lsd) in timing.items()
            )
            + ". From grasp to grasp the hand's times vary most at the slowest grasp in "
            "seconds, as an object a few millimetres off would make them (a contact "
            "moves by the offset over the closing speed), but alike in proportion: the "
            "same offset over the same closing path is the same share of every speed's "
            "spread, and timing is judged in proportion (a Weber fraction, "
            f"{p.weber_duration:g}). So the hand's variability cannot make the slowest "
            "grasp the most confused; the thesis's SpD cube is besides fixed on the bench "
            "'to ensure a consistent grasp' (5.3.1.3-5.3.1.4). Neighbouring speeds lie "
            + ", ".join(
                f"{x}-{y} {d:.1f}" for (x, y), d in zip(itertools.pairwise(ids), apart, strict=True)
            )
            + " Weber fractions apart in spread: speed1 is the most distinct and speeds 3 "
            "and 4 the least, whatever the hand does; and the paper's speed1 errors go past "
            "speed2 to speeds 3 and 4, which no percept graded in time produces (the test "
            "of speed2 between speed1 and the fast speeds).",
        ]
    if "HD" in missed and "HD" in pools.pools:
        d = delivered(pools.pools["HD"], p)
        ic = SCALARS.index("log_count")
        pads = {c: np.exp(rows[:, ic]) for c, rows in d.items()}
        med, hard = pads["medium"], pads["hard"]
        inside = float(np.mean((hard >= med.min()) & (hard <= med.max())))
        ratios = []
        for n in ("log_spread", "log_total", "log_duration"):
            i = SCALARS.index(n)
            sd_hard, sd_medium = float(np.std(d["hard"][:, i])), float(np.std(d["medium"][:, i]))
            ratios.append(f"{n[4:]} " + (f"{sd_hard / sd_medium:.2f}" if sd_medium > 0 else "-"))
        conf = check["HD"].confusion()
        lines += [
            "",
            f"HD. The medium and hard cubes' footprints overlap from grasp to grasp: "
            f"medium {np.mean(med):.0f} ± {np.std(med):.0f} pads, hard {np.mean(hard):.0f} "
            f"± {np.std(hard):.0f}, {inside:.0%} of hard grasps inside medium's range (the "
            "thesis's account, 5.5, holds in the physics); what tells them apart is time, "
            "the hard cube's pressure building faster (its SD over medium's: "
            + ", ".join(ratios)
            + "). The simulated subject errs both ways (medium -> hard "
            f"{conf[('medium', 'hard')]:.2f}, hard -> medium {conf[('hard', 'medium')]:.2f}); "
            "the paper's subjects erred one way (medium recall 0.80, hard -> medium 0.52), "
            "a bias towards medium that no source here gives. A study of five simulated "
            "subjects shows the paper's hard -> medium now and then (the table above), 50 "
            "pooled do not.",
        ]
    if "FD" in missed and "FD" in pools.pools:
        centre = region_centres_mm(pools.pools["FD"], p)
        fingers = ("index", "middle", "ring", "little")
        gaps = ", ".join(
            f"{x}-{y} {np.linalg.norm(centre[x] - centre[y]):.0f} mm"
            for x, y in itertools.pairwise(fingers)
        )
        conf = check["FD"].confusion()
        lines += [
            "",
            f"FD. The fingers' pads on the forearm, centre to centre: {gaps} (a pad's "
            f"localization error {p.localization_sd_mm:g} mm per axis, Weinstein's 10 mm "
            "mean distance). Middle and ring lie between two neighbours, index and little "
            "beside one, so an unbiased localization confuses the inner fingers most "
            f"(simulated middle {conf[('middle', 'middle')]:.2f}: -> index "
            f"{conf[('middle', 'index')]:.2f}, -> ring {conf[('middle', 'ring')]:.2f}; "
            f"ring {conf[('ring', 'ring')]:.2f}); the paper's inner fingers are its best "
            "(middle 1.00, ring 0.957) and its errors go from the outer fingers inwards "
            "(index -> middle 0.087, little -> ring 0.087), a bias towards the inner "
            "fingers that no source here gives.",
        ]
    return lines
