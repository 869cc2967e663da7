"""Protocol files (``protocols/*.toml``): where they are and how they load."""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

from psychotact.errors import InputError
from psychotact.files.tomlfile import load_model
from psychotact.model.protocol import Protocol, TaskId

_REPO_PROTOCOLS = Path(__file__).resolve().parents[2] / "protocols"
FILE_NAMES: dict[TaskId, str] = {t: f"{t.value.lower()}.toml" for t in TaskId}


def protocols_dir() -> Path:
    env = os.environ.get("PSYCHOTACT_PROTOCOLS_DIR")
    if env:
        return Path(env)
    if _REPO_PROTOCOLS.is_dir():
        return _REPO_PROTOCOLS
    return Path.cwd() / "protocols"


def load_protocol(path: Path) -> Protocol:
    return load_model(Protocol, Path(path))


def task_id(name: str) -> TaskId:
    for t in TaskId:
        if t.value.lower() == name.lower():
            return t
    raise InputError(f"unknown task {name!r} (tasks are {', '.join(t.value for t in TaskId)})")


@cache
def _cached(path: str, mtime_ns: int) -> Protocol:
    return load_protocol(Path(path))


def protocol_for(task: TaskId | str, folder: Path | None = None) -> Protocol:
    """The protocol of a task from the protocols folder."""
    tid = task if isinstance(task, TaskId) else task_id(task)
    path = (folder or protocols_dir()) / FILE_NAMES[tid]
    if not path.exists():
        raise InputError(f"no protocol file for {tid.value}", where=str(path))
    protocol = _cached(str(path), path.stat().st_mtime_ns)
    if protocol.task != tid:
        raise InputError(
            f"task: file declares {protocol.task.value}, expected {tid.value}", where=str(path)
        )
    return protocol


def all_protocols(folder: Path | None = None) -> dict[TaskId, Protocol]:
    return {t: protocol_for(t, folder) for t in TaskId}
