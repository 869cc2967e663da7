"""Where a session's files live, and how sessions are numbered per subject.

    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>_beh.tsv    the trial log
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>_beh.json   its sidecar
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>_events.tsv  acknowledged stimulation
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>[_run-<N>]_recording-eskin_physio.tsv.gz
    sub-<ID>/ses-<NN>/psychotact/task-<TASK>_contacts.tsv          e-skin contact events
    sub-<ID>/ses-<NN>/psychotact/task-<TASK>_schedule.json         the whole schedule
    sub-<ID>/ses-<NN>/psychotact/task-<TASK>_journal.jsonl         every event, for audits
    sub-<ID>/ses-<NN>/psychotact/task-<TASK>_stim-traffic.log      stimulator commands

``beh/`` holds only BIDS files; what only psychotact reads sits beside it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import date, datetime
from pathlib import Path

from psychotact.errors import InputError
from psychotact.files.reading import loads as read_json
from psychotact.model.protocol import TaskId

_SES = re.compile(r"^ses-(\d{2,})$")


@dataclass(frozen=True)
class SessionPaths:
    subject_folder: Path
    subject: str
    session: int
    task: TaskId

    @property
    def label(self) -> str:
        return f"ses-{self.session:02d}"

    @property
    def folder(self) -> Path:
        return self.subject_folder / self.label

    @property
    def stem(self) -> str:
        return f"sub-{self.subject}_{self.label}_task-{self.task.value}"

    @property
    def tsv(self) -> Path:
        return self.folder / "beh" / f"{self.stem}_beh.tsv"

    @property
    def sidecar(self) -> Path:
        return self.folder / "beh" / f"{self.stem}_beh.json"

    @property
    def events(self) -> Path:
        """The box's acknowledged stimulation (BIDS events), continued across runs."""
        return self.folder / "beh" / f"{self.stem}_events.tsv"

    def physio(self, run: int = 1) -> Path:
        """The e-skin recording of one run: the first without a run label, then run-2, ..."""
        label = "" if run == 1 else f"_run-{run}"
        return self.folder / "beh" / f"{self.stem}{label}_recording-eskin_physio.tsv.gz"

    def physio_runs(self) -> list[Path]:
        found = sorted((self.folder / "beh").glob(f"{self.stem}*_recording-eskin_physio.tsv.gz"))
        return sorted(found, key=lambda p: (len(p.name), p.name))

    @property
    def contacts(self) -> Path:
        """The e-skin's contact events (session clock), for aligning recordings to trials."""
        return self.private / f"task-{self.task.value}_contacts.tsv"

    @property
    def private(self) -> Path:
        return self.folder / "psychotact"

    @property
    def schedule(self) -> Path:
        return self.private / f"task-{self.task.value}_schedule.json"

    @property
    def journal(self) -> Path:
        return self.private / f"task-{self.task.value}_journal.jsonl"

    @property
    def traffic_log(self) -> Path:
        return self.private / f"task-{self.task.value}_stim-traffic.log"


def session_numbers(subject_folder: Path) -> list[int]:
    if not subject_folder.is_dir():
        return []
    out = []
    for p in subject_folder.iterdir():
        m = _SES.match(p.name)
        if m and p.is_dir():
            out.append(int(m.group(1)))
    return sorted(out)


def read_status(paths: SessionPaths) -> dict:
    """The sidecar's psychotact block ({} when there is none or it is unreadable)."""
    try:
        data = read_json(paths.sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    block = data.get("psychotact", {})
    return block if isinstance(block, dict) else {}


def _started_on(paths: SessionPaths) -> date | None:
    """The day the session started, on the local calendar that ``date.today()`` keeps
    (StartTime is UTC: its own date put a sitting west of Greenwich that began after 16:00
    on the next day, so the next task of the sitting opened a session of its own)."""
    start = read_status(paths).get("StartTime")
    try:
        return datetime.fromisoformat(start).astimezone().date() if start else None
    except ValueError:
        return None


def session_for_new_run(
    subject_folder: Path, subject: str, task: TaskId, today: date
) -> SessionPaths:
    """The session a new run of ``task`` belongs to.

    The newest session, if it has no log of this task yet and everything in it
    was started today (one sitting, several tasks); otherwise a new session.
    """
    numbers = session_numbers(subject_folder)
    if numbers:
        latest = numbers[-1]
        candidate = SessionPaths(subject_folder, subject, latest, task)
        if not candidate.tsv.exists() and not candidate.schedule.exists():
            others = [SessionPaths(subject_folder, subject, latest, t) for t in TaskId if t != task]
            days = {_started_on(o) for o in others if o.sidecar.exists()}
            if days <= {today}:
                return candidate
        return SessionPaths(subject_folder, subject, latest + 1, task)
    return SessionPaths(subject_folder, subject, 1, task)


def explicit_session(subject_folder: Path, subject: str, task: TaskId, number: int) -> SessionPaths:
    if not 1 <= number <= 99:
        raise InputError(f"session number must be 1-99, got {number}")
    return SessionPaths(subject_folder, subject, number, task)


def unfinished_sessions(subject_folder: Path, subject: str, task: TaskId) -> list[SessionPaths]:
    """Sessions of this task that were started and not completed, newest first."""
    out = []
    for n in reversed(session_numbers(subject_folder)):
        paths = SessionPaths(subject_folder, subject, n, task)
        if paths.schedule.exists() and read_status(paths).get("Status") != "complete":
            out.append(paths)
    return out
