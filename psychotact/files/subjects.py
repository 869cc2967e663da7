"""The data directory: one folder per pseudonymous subject, ``sub-<ID>/``."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from psychotact.errors import InputError
from psychotact.files.mappings import read_mapping, save_mapping
from psychotact.files.tomlfile import load_model, save_toml
from psychotact.model.default_mapping import default_mapping
from psychotact.model.mapping import Mapping
from psychotact.model.subject import SUBJECT_ID_MAX, SUBJECT_ID_PATTERN, Subject, subject_id

SUBJECT_FILE = "subject.toml"
MAPPING_FILE = "mapping.toml"


def _is_label(text: str) -> bool:
    return len(text) <= SUBJECT_ID_MAX and re.fullmatch(SUBJECT_ID_PATTERN, text) is not None


class SubjectStore:
    """Subjects under one data directory."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)

    def folder(self, subject_id_text: str) -> Path:
        """``sub-<ID>/``; an id that is no valid label is refused before it becomes a path."""
        try:
            sid = subject_id(subject_id_text)
        except ValueError as e:
            raise InputError(str(e), where="subject") from None
        return self.data_dir / f"sub-{sid}"

    def ids(self) -> list[str]:
        if not self.data_dir.is_dir():
            return []
        return sorted(
            p.name.removeprefix("sub-")
            for p in self.data_dir.iterdir()
            if p.is_dir() and _is_label(p.name.removeprefix("sub-")) and (p / SUBJECT_FILE).exists()
        )

    def exists(self, subject_id: str) -> bool:
        return (self.folder(subject_id) / SUBJECT_FILE).exists()

    def load(self, subject_id: str) -> Subject:
        subject_id = subject_id.removeprefix("sub-")
        path = self.folder(subject_id) / SUBJECT_FILE
        if not path.exists():
            known = ", ".join(self.ids()) or "none"
            raise InputError(f"no subject {subject_id!r} in {self.data_dir} (subjects: {known})")
        subject = load_model(Subject, path)
        if subject.id != subject_id:
            raise InputError(
                f"id: file says {subject.id!r}, folder says {subject_id!r}", where=str(path)
            )
        return subject

    def create(self, subject: Subject, mapping: Mapping | None = None) -> Path:
        if not re.match(SUBJECT_ID_PATTERN, subject.id):
            raise InputError(
                f"subject id {subject.id!r} must be letters and digits only (BIDS label)"
            )
        folder = self.folder(subject.id)
        if self.exists(subject.id):
            raise InputError(f"subject {subject.id!r} already exists in {self.data_dir}")
        made = not folder.exists()
        folder.mkdir(parents=True, exist_ok=True)
        try:  # the mapping first: subject.toml is what makes the folder a subject
            save_mapping(folder / MAPPING_FILE, mapping or default_mapping())
            save_toml(
                folder / SUBJECT_FILE,
                subject.model_dump(mode="json", exclude_none=True),
                header="psychotact subject (pseudonymous: never put a name here)",
            )
        except BaseException:
            # A full disk: no subject without its mapping is left (a retry starts afresh).
            if made:
                shutil.rmtree(folder, ignore_errors=True)
            raise
        return folder

    def mapping_path(self, subject_id: str) -> Path:
        return self.folder(subject_id) / MAPPING_FILE

    def mapping(self, subject_id: str, *, strict: bool = True) -> Mapping:
        return self.read_mapping(subject_id, strict=strict)[0]

    def read_mapping(self, subject_id: str, *, strict: bool = True) -> tuple[Mapping, str | None]:
        """The subject's mapping and the one-line note an old-format file gets."""
        self.load(subject_id)
        path = self.mapping_path(subject_id)
        if not path.exists():
            raise InputError("subject has no mapping file", where=str(path))
        return read_mapping(path, strict=strict)
