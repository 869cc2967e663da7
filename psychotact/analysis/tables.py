"""From the tidy trial table to the study's tables: per subject, per task, pooled matrices.

By default only the validation phase and valid, answered trials are scored (the thesis
scores validation only). A valid trial without an answer has no cell in a confusion
matrix; it is counted (``n_unanswered``) and left out of the scores.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from psychotact.analysis import metrics
from psychotact.analysis.neighbours import neighbour_matrix
from psychotact.model.protocol import CLASS_IDS, PHASE_ORDER, TaskId

DEFAULT_PHASE = "validation"
DEFAULT_PERMUTATIONS = 200


@dataclass
class Analysis:
    phase: str
    valid_only: bool
    summary: pd.DataFrame
    per_subject: pd.DataFrame
    per_class: pd.DataFrame
    learning: pd.DataFrame
    confusion: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # tasks run under more than one coding: rows per task and coding (else empty)
    by_coding: pd.DataFrame = field(default_factory=pd.DataFrame)
    per_subject_by_coding: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def tasks(self) -> list[str]:
        return list(self.summary["task"]) if len(self.summary) else []

    def confusion_frame(self, task: str, *, normalised: bool) -> pd.DataFrame:
        """Rows = presented class, columns = answered class, protocol order."""
        counts = self.confusion[task]
        ids = list(CLASS_IDS[TaskId(task)])
        values: np.ndarray = counts
        if normalised:
            rows = counts.sum(axis=1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                values = np.where(rows > 0, counts / np.where(rows > 0, rows, 1), np.nan)
        frame = pd.DataFrame(values, columns=ids)
        frame.insert(0, "stimulus", ids)
        return frame


def _scope(phase: str, valid_only: bool) -> str:
    return f"answered {phase} trials" + (" (valid only)" if valid_only else "")


def _task_tables(
    task: TaskId,
    rows: pd.DataFrame,
    phase: str,
    valid_only: bool,
    n_permutations: int,
    rng: np.random.Generator,
    notes: list[str],
) -> tuple[dict[str, object] | None, pd.DataFrame, pd.DataFrame, np.ndarray | None]:
    ids = CLASS_IDS[task]
    k = len(ids)
    chance = 1.0 / k
    in_phase = rows[rows["phase"] == phase]
    kept = in_phase[in_phase["valid"]] if valid_only else in_phase
    scored = kept[kept["answered"]]
    subjects_all = sorted(rows["subject"].astype(str).unique())
    subject_codes, subject_names = pd.factorize(scored["subject"].astype(str), sort=True)
    names = list(subject_names)
    for missing in sorted(set(subjects_all) - set(names)):
        notes.append(f"sub-{missing} {task.value}: no {_scope(phase, valid_only)}; left out")
    if not names:
        return None, pd.DataFrame(), pd.DataFrame(), None
    g = len(names)
    stim = scored["stim_code"].to_numpy(np.int64)
    resp = scored["resp_code"].to_numpy(np.int64)
    cm = metrics.confusion_counts(subject_codes, stim, resp, g, k)
    n = cm.sum(axis=(1, 2))
    hits = np.trace(cm, axis1=1, axis2=2)
    acc = metrics.accuracy(cm)
    bal = metrics.balanced_accuracy(cm)
    kappa = metrics.cohen_kappa(cm)
    low, high = metrics.wilson_interval(hits, n)
    p = metrics.binomial_p_above_chance(hits, n, chance)
    unanswered = (
        kept[~kept["answered"]]["subject"]
        .astype(str)
        .value_counts()
        .reindex(names, fill_value=0)
        .to_numpy()
    )
    invalid = (
        in_phase[~in_phase["valid"]]["subject"]
        .astype(str)
        .value_counts()
        .reindex(names, fill_value=0)
        .to_numpy()
    )
    sessions = (
        scored.groupby(scored["subject"].astype(str))["session"].nunique().reindex(names).to_numpy()
    )
    for name, count in zip(names, sessions, strict=True):
        if count > 1:
            notes.append(f"sub-{name} {task.value}: {count} sessions, pooled")
    per_subject = pd.DataFrame(
        {
            "task": task.value,
            "subject": names,
            "n_sessions": sessions,
            "n_trials": n,
            "n_correct": hits,
            "accuracy": acc,
            "balanced_accuracy": bal,
            "kappa": kappa,
            "ci_low": low,
            "ci_high": high,
            "p_vs_chance": p,
            "n_unanswered": unanswered,
            "n_invalid": invalid,
        }
    )
    rec = metrics.recalls(cm)
    per_class = pd.DataFrame(
        {
            "task": task.value,
            "subject": np.repeat(names, k),
            "class": np.tile(ids, g),
            "n_presented": cm.sum(axis=2).ravel(),
            "recall": rec.ravel(),
        }
    )
    pooled = cm.sum(axis=0)
    share, expected, n_errors = metrics.near_miss(pooled, neighbour_matrix(task))
    it = metrics.mutual_information_bits(pooled)
    bias = metrics.information_bias_bits(pooled)
    null = metrics.permutation_null_bits(pooled, n_permutations, rng)
    if g < 2:
        notes.append(
            f"{task.value}: only one subject, so the SD across subjects is undefined "
            "(written as n/a)"
        )
    summary: dict[str, object] = {
        "task": task.value,
        "n_subjects": g,
        "n_classes": k,
        "chance": chance,
        "n_trials": int(n.sum()),
        "accuracy_mean": float(np.mean(acc)),
        "accuracy_sd": metrics.sample_sd(acc),
        "balanced_accuracy_mean": float(np.mean(bal)),
        "balanced_accuracy_sd": metrics.sample_sd(bal),
        "kappa_mean": float(np.nanmean(kappa)) if np.isfinite(kappa).any() else math.nan,
        "pooled_accuracy": float(metrics.accuracy(pooled)),
        "n_errors": n_errors,
        "near_miss_share": share,
        "near_miss_expected": expected,
        "info_bits": it,
        "info_max_bits": math.log2(k),
        "info_bias_bits": bias,
        "info_corrected_bits": max(0.0, it - bias),
        "info_null_mean_bits": float(null.mean()) if null.size else math.nan,
        "info_null_p95_bits": float(np.quantile(null, 0.95)) if null.size else math.nan,
        "info_p_value": (
            float((1 + (null >= it).sum()) / (1 + null.size)) if null.size else math.nan
        ),
        "n_unanswered": int(unanswered.sum()),
    }
    return summary, per_subject, per_class, pooled


def learning_table(trials: pd.DataFrame, valid_only: bool = True) -> pd.DataFrame:
    """Accuracy per task, subject and phase (answered trials; valid only by default)."""
    mask = trials["answered"] & trials["valid"] if valid_only else trials["answered"]
    kept = trials[mask]
    if kept.empty:
        return pd.DataFrame(columns=["task", "subject", "phase", "n_trials", "accuracy"])
    grouped = kept.groupby(["task", "subject", "phase"], observed=True)["correct"]
    out = grouped.agg(n_trials="size", accuracy="mean").reset_index()
    out["task"] = pd.Categorical(out["task"].astype(str), categories=[t.value for t in TaskId])
    out["phase"] = pd.Categorical(
        out["phase"].astype(str), categories=[p.value for p in PHASE_ORDER]
    )
    out = out.sort_values(["task", "subject", "phase"])
    for col in ("task", "subject", "phase"):
        out[col] = out[col].astype(str)
    return out.reset_index(drop=True)


def analyze(
    trials: pd.DataFrame,
    *,
    phase: str = DEFAULT_PHASE,
    valid_only: bool = True,
    tasks: Sequence[TaskId | str] | None = None,
    subjects: Sequence[str] | None = None,
    n_permutations: int = DEFAULT_PERMUTATIONS,
    seed: int = 0,
) -> Analysis:
    """Every table of the study, for the chosen phase, tasks and subjects."""
    notes: list[str] = []
    wanted = [TaskId(t) for t in tasks] if tasks else list(TaskId)
    explicit = bool(tasks)
    if subjects is not None:
        trials = trials[trials["subject"].astype(str).isin(list(subjects))]
    rng = np.random.default_rng(seed)
    summaries: list[dict[str, object]] = []
    per_subject: list[pd.DataFrame] = []
    per_class: list[pd.DataFrame] = []
    confusion: dict[str, np.ndarray] = {}
    coded: list[dict[str, object]] = []
    coded_subjects: list[pd.DataFrame] = []
    present = set(trials["task"].astype(str).unique()) if len(trials) else set()
    for task in wanted:
        if task.value not in present:
            if explicit:
                notes.append(f"{task.value}: no trial logs")
            continue
        rows = trials[trials["task"] == task.value]
        summary, subj, cls, pooled = _task_tables(
            task, rows, phase, valid_only, n_permutations, rng, notes
        )
        if summary is None or pooled is None:
            notes.append(f"{task.value}: no {_scope(phase, valid_only)} at all; not scored")
            continue
        codings = _codings(rows)
        label = codings[0] if len(codings) == 1 else "all"
        summary = {"task": summary["task"], "coding": label, **summary}
        subj.insert(1, "coding", label)
        if len(codings) > 1:
            notes.append(
                f"{task.value}: {len(codings)} codings ({', '.join(codings)}); "
                "rows per coding in summary.tsv and per_subject.tsv, 'all' pools them"
            )
            for c in codings:
                part = rows[rows["coding"].astype(str) == c]
                s_c, subj_c, _, _ = _task_tables(
                    task, part, phase, valid_only, n_permutations, rng, []
                )
                if s_c is None:
                    continue
                coded.append({"task": s_c["task"], "coding": c, **s_c})
                subj_c.insert(1, "coding", c)
                coded_subjects.append(subj_c)
        summaries.append(summary)
        per_subject.append(subj)
        per_class.append(cls)
        confusion[task.value] = pooled
    scoped = trials[trials["task"].astype(str).isin([t.value for t in wanted])]
    return Analysis(
        phase=phase,
        valid_only=valid_only,
        summary=pd.DataFrame(summaries),
        per_subject=pd.concat(per_subject, ignore_index=True) if per_subject else pd.DataFrame(),
        per_class=pd.concat(per_class, ignore_index=True) if per_class else pd.DataFrame(),
        learning=learning_table(scoped, valid_only) if len(scoped) else pd.DataFrame(),
        confusion=confusion,
        notes=notes,
        by_coding=pd.DataFrame(coded),
        per_subject_by_coding=(
            pd.concat(coded_subjects, ignore_index=True) if coded_subjects else pd.DataFrame()
        ),
    )


def _codings(rows: pd.DataFrame) -> list[str]:
    if "coding" not in rows:
        return ["latched"]
    return sorted(rows["coding"].astype(str).unique()) or ["latched"]


@dataclass(frozen=True)
class PairedCodings:
    task: str
    first: str
    second: str
    subjects: tuple[str, ...]
    differences: tuple[float, ...]  # accuracy under second minus under first, per subject
    median_difference: float
    p_wilcoxon: float  # NaN when undefined (no subject, or every difference 0)


def paired_codings(analysis: Analysis) -> list[PairedCodings]:
    """For each task and pair of codings, the subjects who did both: per-subject accuracy
    differences (second minus first) and a Wilcoxon signed-rank test (exploratory)."""
    from scipy.stats import wilcoxon

    frame = analysis.per_subject_by_coding
    out: list[PairedCodings] = []
    if frame.empty:
        return out
    for task, rows in frame.groupby("task", sort=False):
        wide = rows.pivot_table(index="subject", columns="coding", values="accuracy")
        names = sorted(wide.columns)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                both = wide[[a, b]].dropna()
                diffs = (both[b] - both[a]).to_numpy(float)
                p = math.nan
                if len(diffs) and np.any(diffs != 0):
                    p = float(wilcoxon(diffs).pvalue)
                out.append(
                    PairedCodings(
                        str(task),
                        str(a),
                        str(b),
                        tuple(str(x) for x in both.index),
                        tuple(float(d) for d in diffs),
                        float(np.median(diffs)) if len(diffs) else math.nan,
                        p,
                    )
                )
    return out


def to_tsv(frame: pd.DataFrame) -> str:
    """Tab-separated, ``n/a`` for undefined values (never 0), 6 significant digits."""
    return frame.to_csv(
        sep="\t", index=False, na_rep="n/a", float_format="%.6g", lineterminator="\n"
    )
