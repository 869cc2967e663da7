"""A subject whose forearm has only a few cathodes, so a full calibration is quick."""

from __future__ import annotations

from pathlib import Path

from psychotact.files.subjects import SubjectStore
from psychotact.model.forearm import N_PADS, Forearm
from psychotact.model.mapping import Mapping
from psychotact.model.subject import Subject

CATHODES = (1, 2, 5, 6, 33)
ANODES = (47, 48)


def small_mapping() -> Mapping:
    unused = tuple(p for p in range(1, N_PADS + 1) if p not in CATHODES + ANODES)
    return Mapping(
        name="small",
        forearm=Forearm.build(anodes=ANODES, unused=unused),
        sensors={i + 1: (pad,) for i, pad in enumerate(CATHODES)},
    )


def make_subject(data_dir: Path, subject_id: str = "t1") -> SubjectStore:
    store = SubjectStore(data_dir)
    store.create(Subject(id=subject_id), small_mapping())
    return store
