"""What exists for each subject and task, and the next sensible action.

Reads the data directory only (mappings, calibrations, session logs); the
home screen shows it as subjects down, tasks across.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

from psychotact.calibration.journal import journal_path
from psychotact.calibration.store import list_calibrations, usable_pads
from psychotact.errors import PsychotactError
from psychotact.files.mappings import load_mapping
from psychotact.files.protocols import protocol_for
from psychotact.files.reading import loads as read_json
from psychotact.files.subjects import SubjectStore
from psychotact.model.mapping import Mapping
from psychotact.model.protocol import PHASE_ORDER, TaskId
from psychotact.session.journal import read_journal
from psychotact.session.paths import (
    SessionPaths,
    read_status,
    session_numbers,
    unfinished_sessions,
)
from psychotact.session.readiness import uncalibrated_pads
from psychotact.session.schedule import Schedule
from psychotact.study.enrolment import Progress, progress


@dataclass(frozen=True)
class TaskStatus:
    task: TaskId
    sessions: tuple[int, ...] = ()
    # the one session that status, phases and accuracy are of: the unfinished one to
    # resume, else the latest (a cell never mixes two sessions)
    session: int | None = None
    status: str = "none"  # none | running | complete | aborted
    phases_done: tuple[str, ...] = ()
    validation_trials: int = 0
    validation_accuracy: float | None = None
    resumable: int | None = None  # session number with an unfinished run of this task

    planned_phases: int = 0

    @property
    def done(self) -> bool:
        return self.resumable is None and self.status == "complete"

    @property
    def summary(self) -> str:
        """A table cell: one session, its state, phases done, validation accuracy."""
        if not self.sessions:
            return "-"
        parts = [f"{self.session:02d}"]
        if self.resumable is not None:
            parts.append("unfinished")
        elif self.status == "complete":
            parts.append("done")
        elif not self.phases_done:
            parts.append("not started")
        if self.planned_phases and self.status != "complete" and self.phases_done:
            parts.append(f"{len(self.phases_done)}/{self.planned_phases}")
        if self.validation_accuracy is not None:
            parts.append(f"{100 * self.validation_accuracy:.0f}%")
        return " ".join(parts)


@dataclass(frozen=True)
class SubjectStatus:
    subject: str
    mapping: str  # ok | N warning(s) | error: ... | missing
    mapping_ok: bool
    calibration: Path | None
    calibration_count: int
    tasks: dict[TaskId, TaskStatus] = field(default_factory=dict)
    calibration_day: str = "?"  # today | yesterday | N days ago, in local calendar days
    calibration_age: str = ""  # 2 h ago, 3 days ago
    mapping_note: str = ""  # the warnings in words: "2 warnings: pads 62 and 63 are each ..."
    # The current calibration's usable pads (a working amplitude) of the mapping's cathode
    # pads, (usable, cathodes); None: no calibration, or it cannot be read
    calibration_pads: tuple[int, int] | None = None
    # task -> the pads its classes plan that have no working amplitude (none: left out)
    uncalibrated: dict[TaskId, tuple[int, ...]] = field(default_factory=dict)
    # the subject's place in each study that enrols them (psychotact.study.enrolment)
    studies: tuple[Progress, ...] = ()
    calibration_in_progress: bool = False  # a calibration's journal: begun, not saved

    @property
    def pads_text(self) -> str:
        """ "1 of 62 pads" when not every cathode pad is usable, else ""."""
        if self.calibration_pads is None or self.calibration_pads[0] == self.calibration_pads[1]:
            return ""
        return f"{self.calibration_pads[0]} of {self.calibration_pads[1]} pads"

    @property
    def calibration_summary(self) -> str:
        """A table cell: the local calendar day of the current calibration (and how many
        pads it covers, when not all)."""
        if self.calibration is None:
            return "in progress" if self.calibration_in_progress else "none"
        return ", ".join(t for t in (self.calibration_day, self.pads_text) if t)

    @property
    def calibration_detail(self) -> str:
        if self.calibration is None:
            return "in progress (c resumes it)" if self.calibration_in_progress else "none"
        n = self.calibration_count
        when, _, elapsed = self.calibration_age.rpartition(", ")
        if elapsed.endswith("days ago"):  # "7 days ago, 2026-12-14 16:55", not "7 days ago" twice
            text = f"{self.calibration_day}, {when} ({n} on file)"
        else:
            text = f"{self.calibration_day}, {self.calibration_age} ({n} on file)"
        text = f"{text}, {self.pads_text}" if self.pads_text else text
        return (
            f"{text}; another in progress (c resumes it)" if self.calibration_in_progress else text
        )

    def to_do(self, task: TaskId | None = None) -> ToDo:
        """The subject's next step, ``task``'s when it has one to take: a task that is done
        hands on to the subject's next one (an unfinished session first), never "see
        results" while tasks are left."""
        if not self.mapping_ok:
            return ToDo("fix the mapping", "mapping")
        if self.calibration is None:
            return ToDo(
                "resume calibration" if self.calibration_in_progress else "calibrate",
                "calibration",
            )
        for s in self.studies:  # an enrolled subject's next study session before any other
            if s.next is None:
                continue
            planned = self.tasks[s.next.task]
            if planned.task in self.uncalibrated:
                return ToDo("finish calibration", "calibration", planned.task)
            if planned.resumable is not None:
                return ToDo(
                    f"resume {planned.task.value} ses-{planned.resumable:02d}",
                    "session",
                    planned.task,
                )
            return ToDo(f"run {planned.task.value} of study {s.study}", "session", planned.task)
        left = [t for t in self.tasks.values() if not t.done]
        left.sort(key=lambda t: (t.task != task, t.resumable is None))
        if not left:
            return ToDo("see results", "results")
        first = left[0]
        if first.task in self.uncalibrated:  # the task plans pads it has no amplitude for
            return ToDo("finish calibration", "calibration", first.task)
        if first.resumable is not None:
            return ToDo(
                f"resume {first.task.value} ses-{first.resumable:02d}", "session", first.task
            )
        return ToDo(f"run {first.task.value}", "session", first.task)


class ToDo(NamedTuple):
    """What to do next, the screen that does it (a destination name), and for which task."""

    text: str
    destination: str
    task: TaskId | None = None


_COUNT_WORDS = {2: "two", 3: "three", 4: "four"}


def _and_list(items: list[str], most: int = 4) -> str:
    if len(items) > most:
        return f"{', '.join(items[: most - 1])} and {len(items) - most + 1} more"
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"


def warnings_in_words(mapping: Mapping) -> str:
    """The mapping's warnings in one short line for a clinician; the editor lists them all."""
    warnings = mapping.warnings()
    if not warnings:
        return ""
    n = len(warnings)
    head = f"{n} warning{'s' if n > 1 else ''}: "
    shared = mapping.shared_pads
    if len(shared) == n:  # the usual case: only pads that more than one sensor drives
        counts = {len(by) for by in shared.values()}
        k = counts.pop() if len(counts) == 1 else 0
        how_many = f"{_COUNT_WORDS.get(k, k)} sensors" if k else "more than one sensor"
        if n == 1:
            ((pad, by),) = shared.items()
            sensors = _and_list([str(s) for s in by])
            return f"{head}pad {pad} is driven by {how_many} ({sensors})"
        pads = _and_list([str(p) for p in shared])
        return f"{head}pads {pads} are each driven by {how_many}"
    first = warnings[0].message.split(": ")[0]  # the gist; the details are in the editor
    return head + first + (f", and {n - 1} more" if n > 1 else "")


def _mapping_state(store: SubjectStore, subject: str) -> tuple[str, Mapping | None, str]:
    path = store.mapping_path(subject)
    if not path.exists():
        return "missing", None, ""
    try:
        mapping = load_mapping(path)
    except PsychotactError as e:
        return f"error: {getattr(e, 'detail', e)}", None, ""
    warnings = mapping.warnings()
    state = "ok" if not warnings else f"ok, {len(warnings)} warning(s)"
    return state, mapping, warnings_in_words(mapping)


def _coverage(
    mapping: Mapping | None, calibration: Path | None
) -> tuple[tuple[int, int] | None, dict[TaskId, tuple[int, ...]]]:
    """How much of the mapping's cathodes the calibration covers, and which pads each task
    plans without a working amplitude (the check a session makes before it starts)."""
    if mapping is None or calibration is None:
        return None, {}
    try:
        working = usable_pads(calibration)
    except (PsychotactError, OSError):
        return None, {}
    cathodes = set(mapping.forearm.cathodes)
    missing: dict[TaskId, tuple[int, ...]] = {}
    for task in TaskId:
        try:
            by_class = uncalibrated_pads(protocol_for(task), mapping, working)
        except PsychotactError:  # an unreadable protocol: its own screens say so
            continue
        if by_class:
            missing[task] = tuple(sorted({p for pads in by_class.values() for p in pads}))
    return (len(cathodes & working), len(cathodes)), missing


def _read_rows(tsv: Path) -> list[dict[str, str]]:
    try:
        with tsv.open(newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f, delimiter="\t"))
    except (OSError, csv.Error, UnicodeDecodeError):
        return []


def has_begun(paths: SessionPaths) -> bool:
    """A stimulus was presented (a row, or a delivery in the journal): there is something to resume.

    A session left before its first stimulus has nothing to resume.
    """
    if _read_rows(paths.tsv):
        return True
    try:
        return any(e.get("event") == "deliver" for e in read_journal(paths.journal))
    except (OSError, PsychotactError, ValueError):
        return False


def resumable_sessions(subject_folder: Path, subject: str, task: TaskId) -> list[SessionPaths]:
    """Unfinished sessions of this task that got as far as a stimulus, newest first."""
    return [p for p in unfinished_sessions(subject_folder, subject, task) if has_begun(p)]


def _task_status(subject_folder: Path, subject: str, task: TaskId) -> TaskStatus:
    numbers = [
        n
        for n in session_numbers(subject_folder)
        if SessionPaths(subject_folder, subject, n, task).schedule.exists()
        or SessionPaths(subject_folder, subject, n, task).tsv.exists()
    ]
    if not numbers:
        return TaskStatus(task=task)
    found = resumable_sessions(subject_folder, subject, task)
    resumable = found[0].session if found else None
    shown = resumable if resumable is not None else numbers[-1]
    paths = SessionPaths(subject_folder, subject, shown, task)
    status = read_status(paths).get("Status", "running")
    rows = _read_rows(paths.tsv)
    valid_per_phase: dict[str, int] = {}
    for row in rows:
        if row.get("valid") == "1":
            valid_per_phase[row.get("phase", "")] = valid_per_phase.get(row.get("phase", ""), 0) + 1
    planned: dict[str, int] = {}
    try:
        schedule = Schedule.from_data(read_json(paths.schedule.read_text(encoding="utf-8")))
        planned = {p.phase.value: p.n_trials for p in schedule.phases}
    except (OSError, ValueError):
        pass
    done = tuple(
        ph.value
        for ph in PHASE_ORDER
        if ph.value in planned and valid_per_phase.get(ph.value, 0) >= planned[ph.value]
    )
    scored = [
        r
        for r in rows
        if r.get("phase") == "validation"
        and r.get("valid") == "1"
        and r.get("correct") in ("0", "1")
    ]
    accuracy = sum(r["correct"] == "1" for r in scored) / len(scored) if scored else None
    return TaskStatus(
        task=task,
        sessions=tuple(numbers),
        session=shown,
        status=status,
        phases_done=done,
        validation_trials=len(scored),
        validation_accuracy=accuracy,
        resumable=resumable,
        planned_phases=len(planned),
    )


def _created_from_name(path: Path) -> datetime | None:
    """Calibration files are named by their UTC creation time (``20261214T164000Z.toml``)."""
    try:
        return datetime.strptime(path.name[:16], "%Y%m%dT%H%M%SZ").replace(tzinfo=UTC)
    except ValueError:
        return None


def local_day(created: datetime, now: datetime) -> tuple[str, str]:
    """(the local calendar day, the age): electrodes are placed anew each day. Days are
    counted one way, in local calendar days, in both (24 h periods said "9 days ago" in
    ``subject list`` where the dashboard said "10 days ago"); under two days, hours."""
    days = (now.astimezone().date() - created.astimezone().date()).days
    day = "today" if days <= 0 else "yesterday" if days == 1 else f"{days} days ago"
    seconds = max(0.0, (now - created).total_seconds())
    if seconds < 3600:
        age = f"{int(seconds // 60)} min ago"
    elif seconds < 2 * 86400:
        age = f"{int(seconds // 3600)} h ago"
    else:
        age = day
    return day, f"{created.astimezone():%Y-%m-%d %H:%M}, {age}"


def subject_status(store: SubjectStore, subject: str, now: datetime | None = None) -> SubjectStatus:
    folder = store.folder(subject)
    mapping, loaded, mapping_note = _mapping_state(store, subject)
    try:
        calibrations = list_calibrations(folder)
    except PsychotactError:
        calibrations = []
    current = calibrations[-1] if calibrations else None
    created = _created_from_name(current) if current is not None else None
    now = now or datetime.now(UTC)
    day, age_text = local_day(created, now) if created else ("?", "")
    pads, uncalibrated = _coverage(loaded, current)
    return SubjectStatus(
        subject=subject,
        mapping=mapping,
        mapping_ok=loaded is not None,
        mapping_note=mapping_note,
        calibration_pads=pads,
        uncalibrated=uncalibrated,
        calibration=current,
        calibration_count=len(calibrations),
        calibration_day=day,
        calibration_age=age_text,
        tasks={t: _task_status(folder, subject, t) for t in TaskId},
        studies=tuple(progress(store, subject)),
        calibration_in_progress=journal_path(folder).exists(),
    )


def study_status(store: SubjectStore) -> list[SubjectStatus]:
    return [subject_status(store, sid) for sid in store.ids()]
