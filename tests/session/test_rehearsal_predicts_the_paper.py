"""The rehearsal predicts the paper (issue 14, point 5).

With the thesis's coding (latched) and set-up (the default mapping) and the default
simulated subject, a simulated study of five subjects (seeds 0-4) lands within 10 points of
every task's mean validation accuracy in Table 5.1, FD highest and SpD lowest. Nothing
here is per task: the accuracy comes out of the chain the bench runs, contact physics ->
piezo signals -> chapter-5 detector -> coding -> what reaches the skin -> a subject who
learns in familiarization and supervised training. Pure computation (no clock, no
threads): the same numbers under any machine load.
"""

from __future__ import annotations

from psychotact.bench.coding import run_task
from psychotact.files.protocols import protocol_for

TABLE_5_1 = {"FD": 94.7, "SiD": 82.0, "PD": 82.7, "SpD": 71.0, "HD": 76.0}


def test_five_simulated_subjects_land_within_ten_points_of_table_5_1() -> None:
    got = {}
    for task in TABLE_5_1:
        assert protocol_for(task).coding.scheme == "latched"  # the thesis's coding
        got[task] = (
            100 * run_task(task, ["latched"], 5, None, link=False)["latched"]["accuracy_mean"]
        )
    off = {t: round(got[t] - want, 1) for t, want in TABLE_5_1.items()}
    assert all(abs(d) <= 10 for d in off.values()), (got, off)
    assert max(got, key=got.__getitem__) == "FD", got
    assert min(got, key=got.__getitem__) == "SpD", got
