"""The simulated population against the paper (issue 27, item 4), over 50 subjects.

Subjects 0-49 of the default population (``session/subject_model.py``), the thesis's
coding (latched) and set-up, grasps from one pool per task of the simulated hand (15 per
class, hand seed 0: ``session/fit.py``, as ``psychotact bench fit`` checks them and
``psychotact/session/fit_report.md`` reports them). Every recall and confusion sections
5.4-5.5 state must be within 0.15 of the paper's and every task mean within 10 points of
Table 5.1, except the misses listed here with the value they have, each with why it is
missed:

* FD middle (0.84, 0.74 while an electrode's pattern was mislocated as one; ring 0.69 ->
  0.83, within tolerance): a pattern's pads share only half of a pad's mislocation
  (``localization_shared``), so a finger's eight pads are placed better than one, but a
  finger between two neighbours still errs to both (index 0.11, ring 0.04); the paper's
  1.00 (23 of 23: its 95 % interval reaches down to 0.85) needs 0.85.
* SpD speed1 (0.97) and speed3 (0.47); speed2 (0.82) is within tolerance by 0.006 (0.84
  before 8f500cb's detector change, which moved it, not a change of the subject): not the
  slowest grasp's footprint (since the hand holds every contact from closure, every speed
  lights its whole footprint at once, about 60 pads, and speed1 still gets 0.97): the
  paper's recall rises with speed, but the grasps' times are 2.5 : 1.6 : 1.25 apart
  (0.04 s / frequency), so any timing percept with a Weber fraction makes the slowest the
  most distinct and the two fastest the least; the paper's speed1 errors go to speeds 3
  and 4 (0.16, 0.12), not to its neighbour, which no graded percept of time produces
  (speed1's spreads are 1.8-2.5 s, speed2's 0.7-0.9 s: 0.9 log units apart, so speed1 at
  0.64 would need a Weber fraction above 1). Speed 3 against 4 differ by 25 % in every
  time, the grasp's tempo by 10 % from grasp to grasp and timing by a Weber fraction of
  0.2: a practised observer (the fit report's) gets about 0.60 for speed 3, where item 4
  needs 0.57. A central tendency of magnitude judgements (each judged against the last
  ten stimuli, a Bayesian prior: tried on 30 subjects before the shared localization,
  not kept) does not change SpD and costs PD's full closure (0.89 -> 0.75, paper 0.92),
  the class the paper finds most stable.
* HD's mean (64.7) and hard -> medium (0.35): the medium and hard cubes feel alike, as
  the thesis says they do (hard -> medium 0.35, medium -> hard 0.45), and soft is told
  apart (0.86); the paper's subjects named medium 0.80 but hard 0.48, a bias towards
  medium that an observer of two near-identical stimuli does not have (the central
  tendency above raises hard -> medium 0.37 -> 0.45 but pulls soft and the mean down:
  63 -> 56), and without it the simulated subject's mean stays about 11 points under
  Table 5.1's, where a practised observer of the same grasps gets 74.9 (below:
  the subject's shortfall).

The last two tests are about what the box delivers (the fit report's last section prints
it, with a practised observer's figures beside every miss). A practised observer of the
same grasps at the typical subject's acuities (no novice noise, no lapse, no decision
noise, each class known as a Gaussian with its own covariance: ``practised_observer``) is
an observer with those acuities, so what it reaches is within reach at them; it bounds
nothing from above (its figures move with how much it learns from). It reaches
HD's mean and FD middle within item 4's tolerance: those two misses are the simulated
subject's (novice noise, the protocol's ten examples a class, lapses, decision noise),
not the box's, and nothing was tuned past a source to close them. Where the box is the
reason is SpD's order: on every time it delivers speed2 lies between speed1 and speeds
3-4, so no percept graded in time errs from speed1 past speed2 as the paper's subjects
did. Nothing here shows a figure of the paper out of reach at the sources' acuities.

A listed miss that moves by more than 0.05 (5 points for a mean), or that comes within
tolerance, fails too: the list says what is true.

Pure computation on no clock: the same numbers under any machine load (about 40 s of
CPU for the pools and the 250 subject-sessions, through the session's trial loop).
"""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from psychotact.files.protocols import protocol_for
from psychotact.session.fit import (
    CELL_TOLERANCE,
    CHECK_SUBJECTS,
    MEAN_TOLERANCE,
    PAPER_CELLS,
    TABLE_5_1,
    TASKS,
    Pools,
    cell_rows,
    delivered,
    mean_recall,
    means,
    paper_sized_groups,
    practised_observer,
    reaching,
    subject_counts,
    timing_by_class,
)
from psychotact.session.rehearsal import Study
from psychotact.session.skin import SCALARS
from psychotact.session.subject_model import Population, SubjectParameters, fitted

DRIFT = 0.05
# (task, shown, answered) -> the simulated share at landing, where it misses the paper's
KNOWN_MISSES = {
    ("FD", "middle", "middle"): 0.84,
    ("SpD", "speed1", "speed1"): 0.97,
    ("SpD", "speed3", "speed3"): 0.47,
    ("HD", "hard", "medium"): 0.35,
}
KNOWN_MEAN_MISSES = {"HD": 64.7}  # points, where more than 10 off Table 5.1


@pytest.fixture(scope="module")
def pools() -> Pools:
    assert all(protocol_for(t).coding.scheme == "latched" for t in TASKS)  # the thesis's
    return Pools.build(per_class=15, hand_seed=0)


@pytest.fixture(scope="module")
def studies(pools: Pools) -> dict[str, Study]:
    assert len(CHECK_SUBJECTS) == 50
    return pools.studies(Population(), CHECK_SUBJECTS)


def test_every_stated_recall_and_confusion_over_fifty_subjects(studies: dict[str, Study]) -> None:
    rows = cell_rows(studies)
    assert len(rows) == 22  # every cell sections 5.4-5.5 state
    report = {(t, a, b): (round(got, 3), want) for t, a, b, want, got, _ in rows}
    for t, a, b, want, got, ok in rows:
        key = (t, a, b)
        if key in KNOWN_MISSES:
            assert not ok, f"{key} now matches the paper ({got:.2f}): drop it from the misses"
            assert abs(got - KNOWN_MISSES[key]) <= DRIFT, (key, got, report)
        else:
            assert abs(got - want) <= CELL_TOLERANCE, (key, got, want, report)


def test_every_task_mean_over_fifty_subjects(studies: dict[str, Study]) -> None:
    got = means(studies)
    for t, m in got.items():
        want = TABLE_5_1[t][0]
        if t in KNOWN_MEAN_MISSES:
            assert abs(m - want) > MEAN_TOLERANCE, f"{t} now within 10 points ({m:.1f})"
            assert abs(m - KNOWN_MEAN_MISSES[t]) <= 100 * DRIFT, (t, m, got)
        else:
            assert abs(m - want) <= MEAN_TOLERANCE, (t, m, want, got)
    assert max(got, key=got.__getitem__) == "FD", got  # spatial localization is easiest


SWAPS = 2000  # the permutation test's random swaps (seeded)
LEVEL = 0.05  # one-sided


def _summed_variance_ratio(a: np.ndarray, b: np.ndarray) -> float:
    """Variances between subjects (rows: tasks, columns: subjects), summed over the
    tasks, of ``a`` over ``b``."""
    return float(a.var(axis=1, ddof=1).sum() / b.var(axis=1, ddof=1).sum())


def test_subjects_differ_by_more_than_the_same_subjects_undrawn(
    pools: Pools, studies: dict[str, Study]
) -> None:
    """The spread between subjects comes from the drawn parameters (issue 27, item 2),
    not only from each subject's own noise over 15-30 trials: the same 50 subjects with
    every parameter at the typical value (spread 0: the same seed, schedule and grasps,
    differing only by their seed) are less spread, tested at a stated level.

    The statistic: the between-subject variances summed over the five tasks, drawn over
    undrawn (at landing 1.33; SDs, drawn / undrawn: FD 5.9 / 5.0, SiD 7.9 / 6.8, PD 11.6 /
    9.4, SpD 9.7 / 9.0, HD 12.0 / 10.6). Its null: the drawn parameters add nothing, so a
    subject's drawn and undrawn accuracies (all five tasks together) are exchangeable. A
    paired permutation test swaps them per subject at random (2000 swaps, seeded) and asks
    that the seen ratio be beyond all but 5 % of the swapped (one-sided): at landing
    p = 0.008 (0.006 with 20 000 swaps; a paired bootstrap of the ratio puts its 5th percentile at 1.11). The
    pairing is what gives the test its power: a drawn subject's accuracy correlates with
    its undrawn self's (r 0.31-0.73 by task), so the ratio is known much better than two
    independent variance estimates of 49 degrees of freedom each (relative SE ~ 0.2 each)
    would know it. The former threshold (ratio >= 1.2 and 4 tasks of 5 wider) was the
    figure at landing less a margin, with no level behind it.

    Decided before measuring (notes of session 10): level, statistic, 50 subjects. Under
    a tried footprint variability scaled by each cube's stiffness (not landed) the ratio
    was 1.13, p = 0.078: HD's undrawn subjects spread more than its drawn (SD 13.3 vs
    12.2), its spread coming from which grasps a subject met, not from its parameters."""
    undrawn = pools.studies(Population(spread=0.0), CHECK_SUBJECTS)
    drawn = 100 * np.array([studies[t].accuracies() for t in TASKS])
    alike = 100 * np.array([undrawn[t].accuracies() for t in TASKS])
    seen = _summed_variance_ratio(drawn, alike)
    swap = np.random.default_rng([0x5D, 27]).random((SWAPS, drawn.shape[1])) < 0.5
    null = np.array(
        [_summed_variance_ratio(np.where(s, alike, drawn), np.where(s, drawn, alike)) for s in swap]
    )
    p = (1 + int(np.sum(null >= seen))) / (1 + SWAPS)
    assert p < LEVEL, (seen, p)


def test_the_spread_between_subjects_is_the_size_of_table_5_1s(
    studies: dict[str, Study],
) -> None:
    """Table 5.1's SDs are over the paper's five subjects, each with 5 validation trials
    a class (5.4), as each simulated subject has: an SD from five subjects is known only
    to within x0.60-x2.87 (95 %, chi-square with 4 degrees of freedom). So each is
    checked against what five-subject studies of the simulated population show: random
    groups of five of the 50 (20 000, seeded), the paper's SD within the central 99 % of
    the groups' SDs in every task (the five at a family level of 5 %, Bonferroni).
    Decided before measuring (notes of session 10). At landing the share of groups at
    the paper's SD or above: FD (6.5) 0.30, SiD (5.7) 0.81, PD (10.1) 0.60, SpD (15.2)
    0.03, HD (7.6) 0.79: the paper's SpD, its widest, is in the simulated groups' top 3 %
    (simulated SD over the 50: 9.7)."""
    rng = np.random.default_rng([0x5D, 51])
    pick = np.argsort(rng.random((20_000, len(CHECK_SUBJECTS))), axis=1)[:, :5]
    for t in TASKS:
        acc = 100 * np.array(studies[t].accuracies())
        sds = acc[pick].std(axis=1, ddof=1)
        above = float(np.mean(sds >= TABLE_5_1[t][1]))
        assert 0.005 <= above <= 0.995, (t, above, np.percentile(sds, [0.5, 99.5]))


def test_the_fitted_value_is_the_fit_reports() -> None:
    from pathlib import Path

    import psychotact.session as session

    text = (Path(session.__file__).parent / "fit_report.md").read_text()
    assert fitted() == ("decision_noise",)
    best = next(line for line in text.splitlines() if "(best)" in line)
    assert best.startswith(f"| {SubjectParameters().decision_noise:g} (best)"), best


TIMES = [
    i
    for i, n in enumerate(SCALARS)
    if n.endswith(("_on", "_off")) or n in ("log_spread", "log_total", "log_duration")
]


def test_what_the_box_delivers_puts_speed2_between_speed1_and_the_fast_speeds(
    pools: Pools,
) -> None:
    """The proof behind speed1's miss: the four speeds light the same pads at the same
    level and differ only in time, and on every time the box delivers (when each place
    began and stopped, the spread, the total, how long a pad is held) speed2 lies
    between speed1 and each of speeds 3 and 4. So a percept graded in any of those times
    that errs from speed1 errs to speed2 first; the paper's speed1 errors go to speeds 3
    and 4 (0.16, 0.12) and barely to speed2 (0.08)."""
    d = {c: np.nanmean(rows, axis=0) for c, rows in delivered(pools.pools["SpD"]).items()}
    times = [
        i for i in TIMES if not np.isnan(d["speed1"][i]) and np.ptp([d[c][i] for c in d]) > 1e-6
    ]
    assert len(times) >= 8, times
    for i in times:
        for fast in ("speed3", "speed4"):
            assert d["speed1"][i] > d["speed2"][i] > d[fast][i], (SCALARS[i], d)
    for name in ("log_count", "level", *(n for n in SCALARS if n.endswith("_extent"))):
        i = SCALARS.index(name)
        assert np.ptp([d[c][i] for c in d]) < 0.05, (name, d)  # not where, nor how strong


def test_a_practised_observer_at_the_sources_acuities_reaches_hd_s_mean_and_fd_middle(
    pools: Pools,
) -> None:
    """HD's mean and FD middle miss item 4, but not for want of what the box delivers: a
    practised observer of the same grasps at the typical subject's acuities, learning
    from only 20 percepts a grasp (from 80, the fit report's, it does better still: HD
    74.9), reaches both within tolerance (HD 70.0 against 66 needed, FD middle 0.90
    against 0.85). So the two misses are the simulated subject's, not the stimuli's."""
    hd = practised_observer(pools.pools["HD"], percepts=40)
    need = TABLE_5_1["HD"][0] - MEAN_TOLERANCE
    assert mean_recall(hd) >= need > KNOWN_MEAN_MISSES["HD"], hd
    fd = practised_observer(pools.pools["FD"], percepts=40)
    need = PAPER_CELLS["FD"][("middle", "middle")] - CELL_TOLERANCE
    assert fd[("middle", "middle")] >= need > KNOWN_MISSES[("FD", "middle", "middle")], fd


def test_the_hands_timing_varies_most_at_the_slowest_grasp_in_seconds_not_in_proportion(
    pools: Pools,
) -> None:
    """A grasp meets the object a little differently each time (where it sits, how fast
    the hand closes), so each contact comes earlier or later by an offset over the
    closing speed: most at the slowest grasp in seconds, and the simulated hand does so
    (the spread's SD at landing: speed1 0.191 s, speed2 0.058, speed3 0.062, speed4
    0.025). But an offset over the same closing path is the same share of every speed's
    spread, and so is the hand's (log-SDs 0.087, 0.070, 0.111, 0.055: speed1's not the
    largest). Timing is judged in proportion (a Weber fraction), so no such jitter makes
    the slowest grasp the confused one, as the paper's recall rising with speed would
    ask: more of it confuses speeds 2-4 first (the fit report)."""
    t = timing_by_class(pools.pools["SpD"])
    secs = {c: sd for c, (_, sd, _) in t.items()}
    logs = {c: lsd for c, (_, _, lsd) in t.items()}
    assert secs["speed1"] > 3 * max(secs[c] for c in ("speed2", "speed3", "speed4")), t
    assert logs["speed1"] < max(logs.values()) and max(logs.values()) < 2.5 * min(logs.values()), t


def test_the_medium_and_hard_cubes_footprints_overlap_from_grasp_to_grasp(pools: Pools) -> None:
    """The thesis's account of HD (5.5: the 7 and 12 % cubes 'generate similar contact
    footprints and event patterns at full closure') is possible in the simulated
    physics: the two cubes' pad counts overlap from grasp to grasp, not a fixed count
    per cube as before the hand varied (62 / 55 / 40 pads). The property: most hard
    grasps' pad counts lie inside medium's range, and the two means are closer than
    either's SD. At landing medium 55 +- 4, hard 53 +- 4, 14 of 15 hard grasps inside
    medium's range (11 of 15 under a tried stiffness-scaled footprint, not landed: still
    overlapping; the former floor of 0.8 was the landing figure less a margin)."""
    i = SCALARS.index("log_count")
    d = delivered(pools.pools["HD"])
    medium, hard = np.exp(d["medium"][:, i]), np.exp(d["hard"][:, i])
    inside = np.mean((hard >= medium.min()) & (hard <= medium.max()))
    assert inside > 0.5, (sorted(medium), sorted(hard))
    assert abs(medium.mean() - hard.mean()) < min(medium.std(), hard.std()), (medium, hard)


def test_paper_sized_groups_of_the_fifty_show_how_rare_each_miss_is(
    studies: dict[str, Study],
) -> None:
    """The fit report's last table: random groups of five of the 50 subjects, each a
    study the size of the paper's (25 trials a class), and the share of them reaching the
    paper's figure. Each group pools five subjects' validation trials (so its shares
    average to the 50 subjects'); at landing SpD speed1's 0.64 is reached by none of
    20 000 groups (5-95 %: 0.92-1.00), FD middle's 1.00 by 0.7 %, HD hard -> medium's
    0.52 by 7 %: the paper's speed1 is out of this population's reach, and its HD
    hard -> medium is a five-subject study's figure that about one in fourteen such
    studies of the simulated population would show."""
    fd = subject_counts(studies["FD"])
    assert fd.shape == (50, 6, 6) and (fd.sum(axis=2) == 5).all()  # 5 trials a class each
    shares, accuracy = paper_sized_groups(studies["SpD"], groups=4000)
    pooled = studies["SpD"].confusion()
    ids = studies["SpD"].class_ids
    for i, a in enumerate(ids):
        for j, b in enumerate(ids):
            assert abs(shares[:, i, j].mean() - pooled[(a, b)]) < 0.01, (a, b)
    assert abs(accuracy.mean() - statistics.fmean(studies["SpD"].accuracies())) < 0.01
    speed1 = shares[:, 0, 0]
    assert reaching(speed1, 0.64, pooled[("speed1", "speed1")]) == 0.0, np.percentile(speed1, 5)
    hd, _ = paper_sized_groups(studies["HD"])
    hard_medium = hd[:, 2, 1]
    assert studies["HD"].class_ids == ("soft", "medium", "hard")
    assert 0.02 < reaching(hard_medium, 0.52, 0.35) < 0.15
    fd_groups, _ = paper_sized_groups(studies["FD"])
    assert 0.0 < reaching(fd_groups[:, 2, 2], 1.0, 0.84) < 0.03
