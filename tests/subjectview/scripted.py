"""A scripted stream of what a subject sees, one state per phase (from the pure model)."""

from __future__ import annotations

from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId
from psychotact.session.runner import SessionRunner, Stage
from psychotact.session.schedule import make_schedule
from psychotact.subjectview.model import Live, SubjectView, snapshot_of, subject_view

FD = protocol_for("FD")


def _to_phase(r: SessionRunner, phase: PhaseId) -> None:
    while r.phase != phase:
        if r.stage == Stage.PHASE_DONE:
            r.begin()
            continue
        r.deliver()
        r.delivered(0.0, 1.0)
        if r.phase != PhaseId.FAMILIARIZATION:
            r.respond(r.stimulus or "", 1.5)
        r.next()


def views() -> dict[str, SubjectView]:
    """introduction, familiarization, supervised (prompt, feedback), validation, pause, end."""
    r = SessionRunner(FD, make_schedule(FD, seed=4, repetitions=5), source="pads")
    out = {"introduction": subject_view(FD, snapshot_of(r))}
    r.begin()
    r.deliver()
    touch = Live(frozenset({1, 2, 5, 6}), frozenset({15, 16, 17, 18, 19}))
    out["familiarization"] = subject_view(FD, snapshot_of(r), touch)
    stopped = Live(touch.pads, touch.sensors, stopped=True)
    out["familiarization-stopped"] = subject_view(FD, snapshot_of(r), stopped)
    _to_phase(r, PhaseId.SUPERVISED)
    r.deliver()
    r.delivered(0.0, 1.0)
    out["supervised"] = subject_view(FD, snapshot_of(r))
    wrong = next(c for c in FD.class_ids if c != r.stimulus)
    r.respond(wrong, 2.0)
    out["supervised-feedback"] = subject_view(FD, snapshot_of(r))
    _to_phase(r, PhaseId.VALIDATION)
    out["validation"] = subject_view(FD, snapshot_of(r))
    r.pause()
    out["paused"] = subject_view(FD, snapshot_of(r))
    r.abort()
    out["ended"] = subject_view(FD, snapshot_of(r))
    return out
