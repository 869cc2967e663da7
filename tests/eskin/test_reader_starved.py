"""A reader that waits for a CPU is not a silent e-skin (#25: under 4 burners the LSL live
test's session stopped on "the e-skin sent no frame for 1.7 s (its link open, nothing on
it)" while the simulated hand, in process, only waited to be scheduled). Silence is what
reads prove (they found nothing); how far behind its frames the reader ran is measured
instead, so a live trial read late is judged held up (tests/session/test_settle.py)."""

from __future__ import annotations

import threading
import time

import pytest

from psychotact.eskin.pipeline import Pipeline
from psychotact.eskin.samples import BLOCK_S, Block
from tests.waiting import wait_for


def test_a_descheduled_reader_is_late_not_silent_and_empty_reads_are_silence(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    live = Pipeline.simulated(seed=1)
    samples = live.samples
    real = samples.read
    mode = {"now": "real"}
    entered, release = threading.Event(), threading.Event()

    def read() -> Block | None:
        if mode["now"] == "descheduled":
            mode["now"] = "real"
            entered.set()
            release.wait(30)  # the reader's thread waits for a CPU meanwhile ...
            samples._t0 -= 2.0  # type: ignore[attr-defined,operator]  # ... 2 s of frames due
        if mode["now"] == "silent":
            time.sleep(BLOCK_S)  # a port's read timing out: nothing came
            return None
        return real()

    monkeypatch.setattr(samples, "read", read)
    live.start()
    try:
        assert wait_for(lambda: live.reading() and live.detector.sample > 0)
        mode["now"] = "descheduled"
        assert wait_for(entered.is_set)
        # no read has found the e-skin silent: however long this thread waits, 0
        assert live.silent_s() == 0.0
        live.reset_lag()
        release.set()
        # the frames queued meanwhile come in one block: the reader ran 2 s behind them
        assert wait_for(lambda: live.worst_lag_s() >= 1.9)
        assert live.silent_s() == 0.0

        def caught_up() -> bool:  # the worst since the last look, counted afresh each look
            lag = live.worst_lag_s()
            live.reset_lag()
            return 0.0 < lag < 0.5

        assert wait_for(caught_up)
        # reads that find nothing prove the silence, and it grows with them
        mode["now"] = "silent"
        assert wait_for(lambda: live.silent_s() > 5 * BLOCK_S)
    finally:
        release.set()
        live.stop()
