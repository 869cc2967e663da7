"""How the subject's screen looks in each phase, small (80x24) and large (160x45)."""

from __future__ import annotations

import pytest

from psychotact.subjectview.app import SubjectViewApp
from tests.subjectview.scripted import views

STATES = [
    "introduction",
    "familiarization",
    "familiarization-stopped",  # the tallest: it must still fit 80x24
    "supervised-feedback",
    "validation",
    "paused",
]


@pytest.mark.parametrize("size", [(80, 24), (160, 45)], ids=["80x24", "160x45"])
@pytest.mark.parametrize("state", STATES)
def test_subject_view_snapshot(snap_compare, state: str, size: tuple[int, int]) -> None:
    app = SubjectViewApp(view=views()[state])
    assert snap_compare(app, terminal_size=size)
