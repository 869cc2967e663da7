"""The study's figures: accuracy per task (Fig. 5.6) and pooled confusion maps (Fig. 5.7).

Matplotlib runs headless (Agg). Colours are Okabe-Ito (safe for the common colour-vision
deficiencies) and the heat maps use cividis, which stays ordered in grey-scale print.
"""

from __future__ import annotations

import io
import re
import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.typing import RcKeyType

from psychotact.analysis.tables import Analysis
from psychotact.files.atomic import write_atomic
from psychotact.files.protocols import protocol_for

FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
OKABE_ITO = {
    "blue": "#0072B2",
    "orange": "#E69F00",
    "vermillion": "#D55E00",
    "black": "#000000",
    "grey": "#999999",
}
STYLE: dict[RcKeyType, Any] = {
    "font.size": 10,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
}


def short_label(label: str, width: int = 15) -> str:
    """'Size 1: thumb + index (pinch)' -> 'Size 1', 'Soft (3 % infill)' -> 'Soft';
    long labels wrap."""
    head = re.sub(r"\s*\(.*\)$", "", label.split(":")[0]).strip() or label
    return "\n".join(textwrap.wrap(head, width)) or head


def accuracy_figure(analysis: Analysis) -> Figure:
    """Mean accuracy per task, +-1 SD across subjects, every subject as a dot, chance."""
    summary = analysis.summary
    tasks = list(summary["task"])
    x = np.arange(len(tasks))
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(tasks) + 1.5), 4.0), dpi=150)
        means = 100 * summary["accuracy_mean"].to_numpy(float)
        sds = 100 * summary["accuracy_sd"].to_numpy(float)
        ax.bar(
            x,
            means,
            width=0.6,
            color=OKABE_ITO["blue"],
            alpha=0.85,
            zorder=1,
            label="mean across subjects",
        )
        has_sd = ~np.isnan(sds)
        ax.errorbar(
            x[has_sd],
            means[has_sd],
            yerr=sds[has_sd],
            fmt="none",
            ecolor=OKABE_ITO["black"],
            elinewidth=1.2,
            capsize=5,
            zorder=3,
            label="± 1 SD",
        )
        rng = np.random.default_rng(0)
        per_subject = analysis.per_subject
        for i, task in enumerate(tasks):
            acc = 100 * per_subject.loc[per_subject["task"] == task, "accuracy"].to_numpy(float)
            jitter = rng.uniform(-0.13, 0.13, acc.size)
            ax.scatter(
                i + jitter,
                acc,
                s=16,
                color=OKABE_ITO["orange"],
                edgecolor=OKABE_ITO["black"],
                linewidth=0.5,
                zorder=4,
                label="subject" if i == 0 else None,
            )
            chance = 100 * float(summary["chance"].iloc[i])
            ax.hlines(
                chance,
                i - 0.38,
                i + 0.38,
                colors=OKABE_ITO["vermillion"],
                linestyles="--",
                linewidth=1.4,
                zorder=5,
                label="chance" if i == 0 else "_nolegend_",
            )
            if not has_sd[i]:
                ax.annotate(
                    "SD n/a\n(1 subject)",
                    (i, means[i]),
                    textcoords="offset points",
                    xytext=(0, 6),
                    ha="center",
                    fontsize=7,
                )
        ax.set_xticks(x, tasks)
        ax.set_ylim(0, 105)
        ax.set_ylabel("Accuracy (%)")
        ax.set_title(f"Accuracy per task ({analysis.phase} phase)")
        ax.yaxis.grid(True, color="#dddddd", linewidth=0.6, zorder=0)
        ax.set_axisbelow(True)
        ax.legend(
            loc="upper center",
            bbox_to_anchor=(0.5, -0.1),
            ncol=4 if len(tasks) >= 4 else 2,
            frameon=False,
            fontsize=8,
        )
        fig.tight_layout()
    return fig


def confusion_figure(analysis: Analysis, task: str) -> Figure:
    """Row-normalised pooled confusion matrix with the values printed in every cell."""
    frame = analysis.confusion_frame(task, normalised=True)
    counts = analysis.confusion[task]
    values = frame.drop(columns="stimulus").to_numpy(float)
    protocol = protocol_for(task)
    labels = [short_label(c.label) for c in protocol.classes]
    k = len(labels)
    cmap = plt.get_cmap("cividis")
    with plt.rc_context(STYLE):
        size = 1.8 + 0.75 * k
        fig, ax = plt.subplots(figsize=(size + 1.2, size), dpi=150)
        shown = np.ma.masked_invalid(values)
        image = ax.imshow(shown, cmap=cmap, vmin=0, vmax=1)
        for i in range(k):
            for j in range(k):
                v = values[i, j]
                text = "n/a" if np.isnan(v) else f"{v:.2f}"
                colour = "black" if (not np.isnan(v) and v > 0.55) else "white"
                if np.isnan(v):
                    colour = OKABE_ITO["black"]
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=9,
                    color=colour,
                    fontweight="bold" if i == j else "normal",
                )
        ax.set_xticks(
            range(k), labels, rotation=45 if k > 4 else 0, ha="right" if k > 4 else "center"
        )
        ax.set_yticks(range(k), labels)
        ax.set_xlabel("Answered class")
        ax.set_ylabel("Presented class")
        for spine in ax.spines.values():
            spine.set_visible(False)
        ax.set_title(f"{task}: pooled confusion ({int(counts.sum())} trials)")
        bar = fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
        bar.set_label("share of presentations")
        fig.tight_layout()
    return fig


TASK_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00")
TASK_MARKERS = ("o", "s", "^", "D", "v")


def learning_figure(analysis: Analysis) -> Figure | None:
    """Accuracy per phase (mean ± SD across subjects), one line per task."""
    learning = analysis.learning
    if learning.empty:
        return None
    phases = [
        p for p in ("familiarization", "supervised", "validation") if p in set(learning["phase"])
    ]
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=150)
        for i, (task, rows) in enumerate(learning.groupby("task", sort=False)):
            stats = rows.groupby("phase")["accuracy"].agg(["mean", "std"]).reindex(phases)
            x = np.arange(len(phases)) + (i - 2) * 0.04
            ax.errorbar(
                x,
                100 * stats["mean"],
                yerr=100 * stats["std"].fillna(0),
                color=TASK_COLOURS[i % 5],
                marker=TASK_MARKERS[i % 5],
                capsize=3,
                linewidth=1.4,
                markersize=5,
                label=task,
            )
        ax.set_xticks(range(len(phases)), phases)
        ax.set_ylim(0, 105)
        ax.set_ylabel("Accuracy (%)")
        ax.set_title("Learning across phases (mean ± SD across subjects)")
        ax.yaxis.grid(True, color="#dddddd", linewidth=0.6)
        ax.legend(frameon=False, fontsize=8, loc="lower right", ncol=5)
        fig.tight_layout()
    return fig


def save(fig: Figure, out_dir: Path, stem: str) -> list[Path]:
    """Each format rendered in memory, then written atomically (a full disk leaves the old
    figure, never half of a new one)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    try:
        for fmt in FORMATS:
            path = out_dir / f"{stem}.{fmt}"
            buffer = io.BytesIO()
            fig.savefig(buffer, format=fmt, bbox_inches="tight")
            write_atomic(path, buffer.getvalue())
            paths.append(path)
    finally:
        plt.close(fig)
    return paths


def write_figures(analysis: Analysis, out_dir: Path) -> dict[str, list[Path]]:
    """All figures in PNG, SVG and PDF; keys are the file stems."""
    written: dict[str, list[Path]] = {}
    if not analysis.tasks:
        return written
    written["accuracy"] = save(accuracy_figure(analysis), out_dir, "accuracy")
    learning = learning_figure(analysis)
    if learning is not None:
        written["learning"] = save(learning, out_dir, "learning")
    for task in analysis.tasks:
        stem = f"confusion_{task}"
        written[stem] = save(confusion_figure(analysis, task), out_dir, stem)
    return written
