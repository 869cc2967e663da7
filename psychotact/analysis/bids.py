"""Export trial logs as a BIDS dataset that the official validator accepts.

Layout::

    dataset_description.json  README  participants.tsv  participants.json
    task-<TASK>_beh.json                       shared task metadata (inherited)
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>_beh.tsv/.json
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>_events.tsv/.json   stimulation, contacts
    sub-<ID>/ses-<NN>/beh/sub-<ID>_ses-<NN>_task-<TASK>[_run-<N>]_recording-eskin_physio.tsv.gz/.json
    derivatives/psychotact-calibration/        per-pad thresholds and working amplitudes

Calibration is a derivative, not a task: it has no trials with stimulus and response, its
files are the *result* of a procedure (method of limits, intensity matching), and BIDS
has no raw datatype for it. It goes to ``derivatives/`` as a dataset of its own, one JSON
per calibration file, with the source file's name kept.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from psychotact import __version__
from psychotact.analysis.loading import Study, without_torn_tail
from psychotact.analysis.recordings import export_recordings
from psychotact.config import BidsSettings
from psychotact.errors import InputError
from psychotact.files.atomic import write_atomic
from psychotact.files.lock import lock_held
from psychotact.files.protocols import protocol_for
from psychotact.files.reading import loads as read_json
from psychotact.files.tomlfile import read_toml
from psychotact.model.trial_log import COLUMN_DESCRIPTIONS

BIDS_VERSION = "1.8.0"
NA = "n/a"
PARTICIPANT_COLUMNS = {
    "participant_id": {"Description": "Pseudonymous subject label"},
    "age": {"Description": "Age at the first session", "Units": "year"},
    "sex": {
        "Description": "Sex as reported",
        "Levels": {"M": "male", "F": "female", "O": "other", "n/a": "not given"},
    },
    "handedness": {
        "Description": "Handedness as reported",
        "Levels": {"R": "right", "L": "left", "A": "ambidextrous", "n/a": "not given"},
    },
}


@dataclass
class Export:
    out: Path
    logs: int = 0
    subjects: list[str] = field(default_factory=list)
    calibrations: int = 0
    recordings: int = 0  # e-skin physio runs and stimulation event files
    notes: list[str] = field(default_factory=list)
    size: int = 0  # bytes in the dataset
    physio_size: int = 0  # bytes of them in e-skin recordings (most of a sim-hand session)

    def summary(self) -> str:
        """What was written, where, and its size: a few rehearsed sessions made 364 MB and
        nothing said so (issue 31 item 8). The command's line and the results screen's."""
        from rich.filesize import decimal

        physio = (
            f", {decimal(self.physio_size)} of it e-skin recordings" if self.physio_size else ""
        )
        return (
            f"wrote {self.logs} trial log(s) of {len(self.subjects)} subject(s)"
            f" and {self.calibrations} calibration(s) to {self.out}: {decimal(self.size)}{physio}"
        )


def _dump(data: Any) -> str:
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError("--out is a file, not a folder", where=str(out))
    if out.is_dir() and any(out.iterdir()):
        desc = out / "dataset_description.json"
        try:
            ours = "psychotact" in read_json(desc.read_text(encoding="utf-8")).get(
                "GeneratedBy", [{}]
            )[0].get("Name", "")
        except (OSError, ValueError, IndexError, AttributeError):
            ours = False
        if not ours:
            raise InputError(
                "folder is not empty and not a psychotact BIDS export; "
                "choose an empty or new folder",
                where=str(out),
            )


def _source_sidecar(tsv: Path) -> dict[str, Any]:
    path = tsv.with_suffix(".json")
    try:
        data = read_json(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as e:
        raise InputError(f"sidecar is not valid JSON ({e})", where=str(path)) from e
    return data if isinstance(data, dict) else {}


def _running(tsv: Path, source: dict[str, Any]) -> bool:
    """Is this log's session being written now: running, and its subject folder locked?
    (Running but unlocked is an interrupted session: it is exported as it is.)"""
    prov = source.get("psychotact")
    if not isinstance(prov, dict) or prov.get("Status") != "running":
        return False
    return lock_held(tsv.parent.parent.parent)  # sub-<ID>/ses-<NN>/beh/<log>


def _lab_task_keys(lab: BidsSettings, task: str) -> dict[str, str]:
    """What BIDS recommends in every task sidecar (_beh.json, _events.json) that only the
    lab can say: where the study ran, and the ontology terms of its task."""
    keys = {
        "InstitutionName": lab.institution_name,
        "InstitutionAddress": lab.institution_address,
        "InstitutionalDepartmentName": lab.institutional_department_name,
        "CogAtlasID": lab.cog_atlas_id.get(task),
        "CogPOID": lab.cog_po_id.get(task),
    }
    return {k: v for k, v in keys.items() if v is not None}


def study_tasks(study: Study) -> list[str]:
    """The tasks of ``study``'s trial logs, in the protocol's order."""
    found = set(study.trials["task"].astype(str)) if not study.trials.empty else set()
    return [t for t in ("FD", "SiD", "PD", "SpD", "HD") if t in found]


def missing_lab_metadata(
    lab: BidsSettings, authors: Sequence[str], tasks: Sequence[str]
) -> list[str]:
    """The [bids] keys the lab left out, of those an export of ``tasks`` writes (each one
    a recommended key the validator warns of): ``export bids`` names them in one line."""
    missing = [k for k in ("license", "hed_version") if getattr(lab, k) is None]
    missing += [] if authors or lab.authors else ["authors"]
    missing += [] if lab.source_datasets else ["source_datasets"]
    missing += [
        k
        for k in ("institution_name", "institution_address", "institutional_department_name")
        if getattr(lab, k) is None
    ]
    for key in ("cog_atlas_id", "cog_po_id"):
        missing += [f"{key}.{t}" for t in tasks if t not in getattr(lab, key)]
    return missing


def _task_metadata(sidecar: dict[str, Any], source: dict[str, Any]) -> dict[str, Any]:
    """A trial log's task keys for its events sidecar (BIDS recommends them beside every
    task file of beh), and what presented the stimuli: the psychotact that ran it."""
    keys = (
        "TaskName",
        "TaskDescription",
        "Instructions",
        "InstitutionName",
        "InstitutionAddress",
        "InstitutionalDepartmentName",
        "CogAtlasID",
        "CogPOID",
    )
    out: dict[str, Any] = {k: sidecar[k] for k in keys if k in sidecar}
    prov = source.get("psychotact")
    version = prov.get("AppVersion") if isinstance(prov, dict) else None
    out["StimulusPresentation"] = {
        "SoftwareName": "psychotact",
        **({"SoftwareVersion": version} if isinstance(version, str) else {}),
    }
    return out


def _sidecar(
    task: str, columns: Sequence[str], source: dict[str, Any], lab: BidsSettings
) -> dict[str, Any]:
    """Every column described: the source sidecar's words first, then ours."""
    protocol = protocol_for(task)
    levels = {c.id: c.label for c in protocol.classes}
    out: dict[str, Any] = {
        "TaskName": protocol.task.value,
        "TaskDescription": source.get(
            "TaskDescription", f"{protocol.name}: {protocol.description}"
        ),
    }
    if "Instructions" in source:
        out["Instructions"] = source["Instructions"]
    out.update(_lab_task_keys(lab, task))
    for col in columns:
        desc = source.get(col)
        if not isinstance(desc, dict) or "Description" not in desc:
            desc = dict(
                COLUMN_DESCRIPTIONS.get(
                    col,
                    {
                        "Description": f"Column {col!r} of the psychotact trial log (not described "
                        "in the source sidecar)"
                    },
                )
            )
        if col in ("stimulus", "response"):
            desc = {**desc, "Levels": levels}
        out[col] = desc
    if isinstance(source.get("psychotact"), dict):
        out["psychotact"] = source["psychotact"]
    return out


def _description(
    name: str, authors: Sequence[str], designs: dict[str, str], lab: BidsSettings
) -> str:
    """dataset_description.json; the studies' designs (if any) in GeneratedBy's Description;
    the lab's licence, HED version and source datasets when its [bids] table gives them."""
    made: dict[str, Any] = {"Name": "psychotact", "Version": __version__}
    if designs:
        made["Description"] = " ".join(designs[n] for n in sorted(designs))
    authors = list(authors) or lab.authors
    sources = [s.model_dump(exclude_none=True) for s in lab.source_datasets]
    return _dump(
        {
            "Name": name,
            "BIDSVersion": BIDS_VERSION,
            **({"HEDVersion": lab.hed_version} if lab.hed_version else {}),
            "DatasetType": "raw",
            **({"License": lab.license} if lab.license else {}),
            **({"Authors": authors} if authors else {}),
            "GeneratedBy": [made],
            **({"SourceDatasets": sources} if sources else {}),
        }
    )


def _design(record: dict[str, Any]) -> str:
    """A study's design in words, from the study file a run's sidecar names (its
    psychotact.Study record); the record alone when the file is gone."""
    from psychotact.files.tomlfile import read_toml

    name = record["Name"]
    where = (
        "Each run's arm and period are in its _beh.json under psychotact.Study "
        "(the coding it ran under psychotact.Coding)."
    )
    try:
        study = read_toml(Path(str(record.get("File"))))["study"]
        arms = ", ".join(
            f"{a} ({c if isinstance(c, str) else c.get('scheme')})"
            for a, c in study["arms"].items()
        )
        return (
            f"Study {name}: a within-subject comparison of feedback codings, Williams "
            f"crossover design (first-order carry-over balanced) of {len(study['arms'])} "
            f"arms, one arm per period, each period holding one session of each task "
            f"({', '.join(study['tasks'])}); arms: {arms}; reference {study['reference']}. " + where
        )
    except (InputError, OSError, KeyError, TypeError, AttributeError):
        return f"Study {name}: a within-subject comparison of feedback codings. {where}"


def _bids_tsv(path: Path) -> tuple[str, list[str]]:
    """The log as BIDS wants it: every empty cell written as n/a; a torn last line left
    out, as the analysis leaves it out (the loader read the file already and said so)."""
    text = path.read_bytes().decode("utf-8").removeprefix("\ufeff")
    header, _, body = text.partition("\n")
    body, _ = without_torn_tail(body, header.count("\t"))
    frame = pd.read_csv(io.StringIO(header + "\n" + body), sep="\t", dtype=str, na_filter=False)
    frame = frame.replace("", NA)
    text = frame.to_csv(sep="\t", index=False, lineterminator="\n")
    return text, list(frame.columns)


def _participant_row(subject: str, data_dirs: Sequence[Path]) -> dict[str, str]:
    row = {"participant_id": f"sub-{subject}", "age": NA, "sex": NA, "handedness": NA}
    for base in data_dirs:
        path = base / f"sub-{subject}" / "subject.toml"
        if path.is_file():
            data = read_toml(path)
            for key in ("age", "sex", "handedness"):
                if data.get(key) is not None:
                    row[key] = str(data[key])
            break
    return row


def _export_calibrations(
    subjects: Sequence[str], data_dirs: Sequence[Path], out: Path, export: Export
) -> None:
    deriv = out / "derivatives" / "psychotact-calibration"
    for subject in subjects:
        for base in data_dirs:
            folder = base / f"sub-{subject}" / "calibration"
            if not folder.is_dir():
                continue
            for path in sorted(folder.glob("*.toml")):
                try:
                    data = read_toml(path)
                except InputError as e:
                    export.notes.append(f"{e}; calibration not exported")
                    continue
                target = deriv / f"sub-{subject}" / f"sub-{subject}_calibration-{path.stem}.json"
                write_atomic(target, _dump({"SourceFile": path.name, **data}))
                export.calibrations += 1
            break
    if export.calibrations:
        write_atomic(
            deriv / "dataset_description.json",
            _dump(
                {
                    "Name": "psychotact calibrations",
                    "BIDSVersion": BIDS_VERSION,
                    "DatasetType": "derivative",
                    "GeneratedBy": [
                        {
                            "Name": "psychotact",
                            "Version": __version__,
                            "Description": "method of limits per pad, then intensity "
                            "matching (thesis ch. 5)",
                        }
                    ],
                }
            ),
        )


def _readme(study: Study, tasks: Sequence[str]) -> str:
    lines = [
        "# psychotact electrotactile psychophysics",
        "",
        "Trial logs of electrotactile discrimination tasks for upper-limb prosthetics",
        "(thesis chapter 5 protocol): familiarization, supervised training and validation,",
        "every class presented the same number of times per phase. One row per presentation;",
        "stimulus and response are the protocol's class ids; n/a marks a missing value.",
        "",
        "Tasks:",
    ]
    for task in tasks:
        protocol = protocol_for(task)
        labels = "; ".join(c.label for c in protocol.classes)
        lines.append(f"- {task}: {protocol.name} ({len(protocol.classes)} classes: {labels})")
    lines += [
        "",
        "Calibration results (per-pad thresholds) are under",
        "derivatives/psychotact-calibration when the subjects had any.",
        "",
    ]
    return "\n".join(lines)


def export_bids(
    study: Study,
    out: Path,
    *,
    data_dirs: Sequence[Path],
    name: str = "psychotact study",
    authors: Sequence[str] = (),
    include_running: bool = False,
    lab: BidsSettings | None = None,
) -> Export:
    """Write the accepted trial logs of ``study`` (and calibrations) as BIDS under ``out``.

    A session still running (its sidecar says running and its subject is locked by a
    writer now) is left out, with a note; ``include_running`` exports it as it stands,
    its sidecar's ``psychotact.ExportedWhileRunning`` true. ``lab``: the settings' [bids]
    table (the lab's metadata); ``authors``, when given, replace its authors."""
    lab = lab or BidsSettings()
    out = Path(out)
    _check_out(out)
    if study.trials.empty:
        raise InputError("no usable trial logs to export")
    export = Export(out=out)
    files = (
        study.trials[["file", "subject", "session", "task"]]
        .drop_duplicates("file")
        .astype(str)
        .sort_values(["subject", "session", "task"])
    )
    tasks = study_tasks(study)
    # First: it marks the folder as psychotact's, so an export cut short (a full disk) is
    # redone into the same folder, not refused as someone else's.
    write_atomic(out / "dataset_description.json", _description(name, authors, {}, lab))
    exported: set[str] = set()
    designs: dict[str, str] = {}  # a study's name -> its design in words
    for row in files.itertuples(index=False):
        src = Path(str(row.file))
        stem = f"sub-{row.subject}_ses-{row.session}_task-{row.task}_beh"
        folder = out / f"sub-{row.subject}" / f"ses-{row.session}" / "beh"
        source = _source_sidecar(src)
        running = _running(src, source)
        label = f"sub-{row.subject} ses-{row.session} {row.task}"
        if running and not include_running:
            export.notes.append(
                f"{label} is still running (its subject is locked by a session): left out; "
                "--include-running exports it as it stands, marked so"
            )
            continue
        if running:
            export.notes.append(f"{label} is still running: exported as it stands, marked so")
            source = {
                **source,
                "psychotact": {**source["psychotact"], "ExportedWhileRunning": True},
            }
        text, columns = _bids_tsv(src)
        sidecar = _sidecar(str(row.task), columns, source, lab)
        write_atomic(folder / f"{stem}.tsv", text)
        write_atomic(folder / f"{stem}.json", _dump(sidecar))
        export.logs += 1
        export.recordings += export_recordings(
            src,
            folder,
            stem.removesuffix("_beh"),
            export.notes,
            running=running,
            task_metadata=_task_metadata(sidecar, source),
        )
        exported.add(str(row.subject))
        record = source.get("psychotact", {}).get("Study")
        if isinstance(record, dict) and record.get("Name"):
            designs.setdefault(str(record["Name"]), _design(record))
    if designs:  # the design in the description; each run's arm and period in its sidecar
        write_atomic(out / "dataset_description.json", _description(name, authors, designs, lab))
    if not export.logs:
        raise InputError(
            "every trial log is of a session still running; --include-running exports them"
        )
    export.subjects = sorted(exported)
    participants = pd.DataFrame([_participant_row(s, data_dirs) for s in export.subjects])
    write_atomic(
        out / "participants.tsv", participants.to_csv(sep="\t", index=False, lineterminator="\n")
    )
    write_atomic(out / "participants.json", _dump(PARTICIPANT_COLUMNS))
    write_atomic(out / "README", _readme(study, tasks))
    stale = out / "derivatives" / "psychotact-calibration"
    if stale.is_dir():
        shutil.rmtree(stale)
    _export_calibrations(export.subjects, data_dirs, out, export)
    for path in out.rglob("*"):
        if path.is_file():
            size = path.stat().st_size
            export.size += size
            export.physio_size += size if path.name.endswith("_physio.tsv.gz") else 0
    return export
