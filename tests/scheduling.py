"""The whole suite's order on its pytest-xdist workers: the long tests first.

xdist's worksteal deals the collection out in contiguous blocks (a quarter each on 4
workers, in file order) and lets an idle worker take the second half of the longest queue.
A long test dealt late in its block starts late, and the last long test to start sets the
suite's wall time. This scheduler deals the long tests out first instead, longest first,
each to the worker with the least work dealt so far (largest processing time first), and
puts them at the front of that worker's queue, the rest after them in file order. Stealing
is xdist's own, from the end of a queue (so the short tests), except that it never splits
a module listed in ``TOGETHER``: one whose module-scoped fixture is the long part, which a
worker that stole half of it would compute again.

The seconds are what a run measured (``--durations``, 4 workers, a loaded 2-core machine):
they only order the deal, so a stale figure costs time, never a test. A test not listed
counts ``UNLISTED_S``.
"""

from __future__ import annotations

from collections.abc import Sequence

from xdist.scheduler.worksteal import MIN_PENDING, WorkStealingScheduling
from xdist.workermanage import WorkerController

UNLISTED_S = 0.5

# a test's nodeid (without its parameters: each parameter's) or a TOGETHER module -> seconds
# (the start-to-start time of each test's tmp_path, 4 workers, load 15-20, 2026-12-25)
LONG: dict[str, float] = {
    "tests/study/test_coverage.py": 900,
    "tests/session/test_rehearsal_predicts_the_paper.py": 46,
    "tests/coding/test_live_sessions.py": 221,
    "tests/coding/test_pty_sessions.py": 67,
    "tests/test_wheel.py": 243,
    "tests/session/test_crash.py::test_kill_9_at_random_points_then_resume": 217,
    "tests/stim/test_serial_transport.py::test_cli_pulse_against_the_pty_and_a_refused_value_sends_nothing": 171,
    "tests/session/test_recordings.py::test_kill_9_leaves_a_readable_recording_and_resume_continues_it": 163,
    "tests/session/test_rehearsal_is_the_session.py::test_the_rehearsal_answers_as_the_headless_session_on_what_the_box_acknowledged": 157,
    "tests/session/test_end_to_end.py::test_all_tasks_all_phases_through_the_pty_stimulator": 118,
    "tests/stim/test_serial_transport.py::test_cli_info_and_off": 103,
    "tests/stim/test_serial_transport.py::test_cli_terminated_mid_pulse_stops_the_stimulator": 77,
    "tests/eskin/test_bench_pipeline.py::test_bench_pipeline_json": 72,
    "tests/session/test_file_size_limit.py::test_a_file_size_limit_mid_session_stops_the_box": 69,
    "tests/test_signals.py::test_headless_session_stops_on_sighup_and_sigquit": 65,
    "tests/lsl/test_markers.py::test_the_streams_are_described": 64,
    "tests/test_signals.py::test_headless_calibration_stops_on_sighup_and_sigquit": 63,
    "tests/test_signals.py::test_stim_pulse_stops_on_a_stop_signal": 61,
    "tests/analysis/test_bids_validator.py::test_official_validator_accepts_the_export": 56,
    "tests/session/test_population.py::test_changing_only_the_hands_seed_changes_the_answers_by_the_documented_amount": 56,
    "tests/test_signals.py::test_the_app_stops_stimulation_when_its_terminal_goes": 54,
    "tests/analysis/test_commands.py::test_export_leaves_out_a_session_still_running": 48,
    "tests/session/test_population.py::test_an_injected_effect_turns_only_wrong_answers_right_at_its_rate": 46,
    "tests/test_full_disk_files.py::test_analysis_output_on_a_full_disk_is_one_line": 40,
    "tests/calibration/test_fault_property.py::test_one_fault_anywhere_in_a_calibration_ends_off": 38,
    "tests/calibration/test_calibrate_command.py::test_a_calibration_writes_nothing_more_once_its_subject_folder_was_replaced": 36,
    "tests/session/test_fault_property.py::test_one_fault_anywhere_ends_off_and_loses_no_acknowledged_stimulus": 34,
    "tests/analysis/test_commands.py::test_analyze_and_export_a_headless_session": 32,
    "tests/coding/test_scale.py::test_the_scale_is_fitted_over_the_e_skin_reader_from_a_pty_hand": 31,
    "tests/stim/test_serial_transport.py::test_cli_unreachable_port_is_a_device_error": 31,
    "tests/analysis/test_commands.py::test_analyze_writes_every_output": 30,
    "tests/session/test_observer.py::test_missing_pads_cost_accuracy": 30,
    "tests/stim/test_serial_transport.py::test_spy_url_logs_the_raw_bytes": 30,
    "tests/stim/test_serial_transport.py::test_closing_a_serial_link_logs_no_warning": 30,
    "tests/calibration/test_calibrate_command.py::test_sigterm_stops_cleanly_and_keeps_the_journal": 29,
    "tests/stim/test_serial_transport.py::test_driver_over_a_pty": 28,
    "tests/stim/test_serial_transport.py::test_driver_over_loopback_tcp_and_the_device_stops_when_the_client_goes": 27,
    "tests/stim/test_profile_injection.py::test_the_issues_injection_is_refused_at_load_naming_file_and_field": 25,
    "tests/stim/test_profile_injection.py::test_the_gate_refuses_what_the_box_must_never_see": 25,
    "tests/stim/test_serve.py::test_a_client_that_resets_its_connection_does_not_end_the_server": 25,
    "tests/calibration/test_working_range.py::test_a_usable_pad_is_saved_between_its_threshold_and_its_cap": 24,
    "tests/stim/test_probe.py::test_the_probe_never_drives_current_whatever_the_box": 24,
    "tests/stim/test_profile.py::test_unknown_profile_name": 23,
    "tests/stim/test_serve.py::test_an_endless_line_is_refused_and_starves_nobody": 22,
    "tests/session/test_observer.py::test_errors_go_mostly_to_neighbouring_classes": 21,
    "tests/session/test_resume_checks.py::test_resume_refuses_what_does_not_add_up": 21,
    "tests/coding/test_fast_paths.py::test_latched_codes_alike_past_its_memory": 20,
    "tests/session/test_observer.py::test_the_acuity_probe_is_what_whole_percepts_give_draw_for_draw": 20,
    "tests/session/test_recordings.py::test_a_sim_hand_session_records_physio_and_stimulation": 20,
    "tests/test_full_disk_files.py::test_analysis_figures_are_written_atomically": 20,
    "tests/lsl/test_side_channel.py::test_failing_or_hanging_outlets_lose_no_row": 19,
    "tests/test_config.py::test_any_key_of_a_table_loads_or_is_one_line": 19,
    "tests/tui/test_calibration_screen.py::test_a_whole_calibration_by_keys_writes_the_file": 19,
    "tests/analysis/test_with_recordings.py::test_analyze_with_recordings_writes_per_trial": 18,
    "tests/analysis/test_with_recordings.py::test_a_bids_export_aligns_as_the_data_directory_does": 17,
    "tests/test_waits.py::test_the_checker_finds_both_shapes_and_passes_a_condition": 17,
    "tests/coding/test_causality.py::test_offline_encode_is_the_online_coder_fed_in_real_time_frame_for_frame": 16,
    "tests/coding/test_protocol_coding.py::test_an_unknown_coding_is_refused_in_one_line": 16,
    "tests/tui/test_app_shell.py::test_two_screens_can_swap_keys": 16,
    "tests/coding/test_causality.py::test_the_drive_at_t_depends_only_on_the_events_before_t": 15,
    "tests/eskin/test_reader.py::test_serial_reader_against_sim_hand_on_a_pty": 15,
    "tests/lsl/test_side_channel.py::test_the_live_eskin_streams_as_it_is_read": 15,
}

# modules whose tests stay on one worker (their module-scoped fixtures are the long part:
# the rehearsed population's pools, the live and pty sessions' runs, the built wheel)
TOGETHER: frozenset[str] = frozenset(
    {
        "tests/session/test_rehearsal_predicts_the_paper.py",
        "tests/coding/test_live_sessions.py",
        "tests/coding/test_pty_sessions.py",
        "tests/test_wheel.py",
    }
)


def module_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def seconds(unit: Sequence[str]) -> float:
    """A unit's estimate: its module's figure, or the sum of its tests' (a parametrized
    test's figure is each parameter's)."""
    module = module_of(unit[0])
    if module in LONG:
        return LONG[module]
    return sum(LONG.get(nodeid, LONG.get(nodeid.split("[", 1)[0], UNLISTED_S)) for nodeid in unit)


def groups(collection: Sequence[str]) -> list[list[int]]:
    """The collection's indices in units dealt whole: a ``TOGETHER`` module, or one test."""
    units: list[list[int]] = []
    open_module: dict[str, list[int]] = {}
    for i, nodeid in enumerate(collection):
        module = module_of(nodeid)
        if module in TOGETHER:
            if module not in open_module:
                open_module[module] = []
                units.append(open_module[module])
            open_module[module].append(i)
        else:
            units.append([i])
    return units


def deal(collection: Sequence[str], workers: int) -> list[list[int]]:
    """Each worker's queue: its long units first (longest first), then its short ones in
    collection order. Every index exactly once."""
    units = groups(collection)
    cost = [seconds([collection[i] for i in unit]) for unit in units]
    order = sorted(range(len(units)), key=lambda u: (-cost[u], units[u][0]))
    load = [0.0] * workers
    dealt: list[list[int]] = [[] for _ in range(workers)]
    for u in order:
        w = min(range(workers), key=lambda k: (load[k], k))
        load[w] += cost[u]
        dealt[w].append(u)
    queues: list[list[int]] = []
    for mine in dealt:
        long = [u for u in mine if cost[u] > UNLISTED_S * len(units[u])]
        short = sorted(set(mine) - set(long), key=lambda u: units[u][0])
        queues.append([i for u in (*long, *short) for i in units[u]])
    return queues


class LongFirstScheduling(WorkStealingScheduling):
    """worksteal, with the first deal made by ``deal``, and neither a later deal nor a
    steal splitting a ``TOGETHER`` module."""

    def schedule(self) -> None:
        assert self.collection_is_completed
        if self.collection is not None:
            self.check_schedule()
            return
        if not self._check_nodes_have_same_collection():
            self.log("**Different tests collected, aborting run**")
            return
        self.collection = next(iter(self.node2collection.values()))
        nodes = [n for n in self.node2pending if not n.shutting_down]
        if not nodes:
            self.pending[:] = range(len(self.collection))
            return
        for node, queue in zip(nodes, deal(self.collection, len(nodes)), strict=True):
            if queue:
                self.node2pending[node].extend(queue)
                node.send_runtest_some(queue)
        self.check_schedule()

    def check_schedule(self) -> None:
        """xdist's worksteal step, with every cut moved to a ``TOGETHER`` module's end."""
        nodes_up = {n: p for n, p in self.node2pending.items() if not n.shutting_down}

        def idle_nodes() -> list[WorkerController]:
            return [n for n, p in nodes_up.items() if len(p) < MIN_PENDING]

        idle = idle_nodes()
        if not idle:
            return
        if self.pending:  # evenly among the idle nodes, by count, each cut at a unit's end
            for k, node in enumerate(idle):
                num = self._cut(self.pending, len(self.pending) // (len(idle) - k))
                if num:
                    queue = self.pending[:num]
                    del self.pending[:num]
                    self.node2pending[node].extend(queue)
                    node.send_runtest_some(queue)
            idle = idle_nodes()
            if not idle:
                return
        if self.steal_requested_from_node is not None:
            return
        victim = max(nodes_up, key=lambda n: len(nodes_up[n]), default=None)
        queue = nodes_up[victim] if victim is not None else []
        num = min(len(queue) // 2, max(0, len(queue) - MIN_PENDING))
        start = self._cut(queue, len(queue) - num) if num else len(queue)
        if victim is None or start >= len(queue):
            for node in idle:  # nothing to take: they run what they have, then stop
                node.shutdown()
            return
        victim.send_steal(queue[start:])
        self.steal_requested_from_node = victim

    def _cut(self, queue: Sequence[int], at: int) -> int:
        """``at``, or the first index after it where no ``TOGETHER`` module is split."""
        assert self.collection is not None
        while 0 < at < len(queue):
            before, after = self.collection[queue[at - 1]], self.collection[queue[at]]
            if module_of(before) not in TOGETHER or module_of(before) != module_of(after):
                break
            at += 1
        return at
