"""Contact onset to the box's acknowledgement: the whole closed loop, per event mode and scheme.

The simulated hand plays scripted contacts (every class of every protocol, in turn)
through the chapter-5 detector in each event mode (``peak``: the thesis, at the
transient's peak; ``onset``: as soon as the sensor turns active), each coding scheme
(default parameters) codes the detections, and the coded pad states are played in real
time through the driver over ``sim://`` (the simulated box at the profile's 115 200 baud)
with the default mapping. Per contact: from its first sensor's scripted onset to the
box's ``ok`` that says it runs every pad of the first coded state. The detection and
coding delay is sample-exact (the hand runs ahead of the clock; nothing is played before
the first detection); the driver and the wire run in real time.

Only each contact's start is replayed (its first coded state, then all off once the box
runs it): the box is idle before a contact, as between trials.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from typing import Literal

from psychotact.stim.clock import VirtualClock

WORKING_MA = 3.0  # every pad's working amplitude (as bench coding's simulated calibration)
THRESHOLD_MA = 1.5
CAP_MA = 6.0
MODES: tuple[Literal["onset", "peak"], ...] = ("onset", "peak")
INTER_TRIAL_S = 0.2  # real sessions leave seconds between trials


@dataclass
class Tally:
    latencies_ms: list[float] = field(default_factory=list)
    detect_ms: list[float] = field(default_factory=list)  # onset -> first coded state
    missed: int = 0  # contacts the scheme coded no pad for (not detected)

    def summary(self) -> dict[str, float | int | None]:
        lat = self.latencies_ms
        link = [a - d for a, d in zip(lat, self.detect_ms, strict=True)]
        return {
            "p50": _percentile(lat, 50),
            "p99": _percentile(lat, 99),
            "max": max(lat) if lat else None,
            # where the time goes: detection and coding, then driver, wire and reply
            "detect_p50": _percentile(self.detect_ms, 50),
            "detect_p99": _percentile(self.detect_ms, 99),
            "link_p50": _percentile(link, 50),
            "link_p99": _percentile(link, 99),
            "contacts": len(lat),
            "missed": self.missed,
        }


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def _first_coded(plan):
    """The plan's first change that drives a pad."""
    return next((c for c in plan.changes if c.pads), None)


def _detected_s(act) -> float | None:
    """When the detector first reported a press (trial time): nothing can be played before
    (a scheme may date a pad from the transient's onset, known only at the detection)."""
    presses = act.events[act.events["contact"]]
    return float(presses["sample"].min()) / act.rate_hz if len(presses) else None


def _drives(change, width_us: int):
    from psychotact.stim.commands import PadDrive

    if change.levels:
        return {p: PadDrive(a, w) for p, a, w in change.levels}
    return {p: PadDrive(WORKING_MA, width_us) for p in change.pads}


def working_coders(schemes: tuple[str, ...], mapping, profile) -> dict:
    """Each scheme's coder, every cathode at the benchmarks' working amplitude."""
    from psychotact.model.coding import parse_coding
    from psychotact.model.forearm import Role
    from psychotact.session.coding import Coder

    amplitudes = {p: WORKING_MA for p in mapping.forearm.ids_with_role(Role.CATHODE)}
    return {
        s: Coder.build(
            parse_coding(s),
            mapping,
            amplitudes,
            thresholds={p: THRESHOLD_MA for p in amplitudes},
            pad_caps={},
            global_cap_ma=CAP_MA,
            width_us=profile.defaults.width_us,
            limits=profile.limits,
        )
        for s in schemes
    }


def contact_to_box(
    contacts: int,
    seed: int,
    schemes: tuple[str, ...],
    modes: tuple[Literal["onset", "peak"], ...] = MODES,
    simulated: bool = False,
) -> dict[str, dict]:
    """``{mode: {"p50", "p99", ..., "schemes": {scheme: {...}}}}``, milliseconds.

    ``simulated``: the driver on simulated time (stepped by a virtual clock, the wire and
    the box on it): the same figures on any machine; else real time, threads and all."""
    from psychotact.eskin.trial import HandTrialRunner
    from psychotact.files.protocols import all_protocols
    from psychotact.model.default_mapping import default_mapping
    from psychotact.model.detector import DetectorSettings
    from psychotact.model.forearm import Role
    from psychotact.session.plan import restrict
    from psychotact.session.stimulus import hand_plan
    from psychotact.stim.claims import setup_caps
    from psychotact.stim.driver import open_stimulator
    from psychotact.stim.profile_files import load_profile
    from psychotact.stim.safety import Caps

    mapping = default_mapping()
    profile = load_profile("tactility64")
    width = profile.defaults.width_us
    drivable = frozenset(mapping.forearm.ids_with_role(Role.CATHODE))
    coders = working_coders(schemes, mapping, profile)
    classes = [(c.id, c.contact) for p in all_protocols().values() for c in p.classes]
    out: dict[str, dict] = {}
    for mode in modes:
        hand = HandTrialRunner(mapping, seed=seed, settings=DetectorSettings(event=mode))
        hand.calibrate()
        trials = []
        for k in range(contacts):
            label, contact = classes[k % len(classes)]
            act = hand.run_trial(contact, label=label)
            onset = min(t.onset_s for t in act.touches)
            trials.append((act, label, onset))
        tallies = {s: Tally() for s in schemes}
        with open_stimulator(
            "sim://?heartbeat_s=0",
            profile,
            setup_caps(mapping.forearm, Caps(CAP_MA)),  # no anode or unconnected channel
            anodes=mapping.forearm.anodes,
            clock=VirtualClock() if simulated else None,
        ) as stim:
            acked: list[tuple[float, frozenset[int]]] = []
            stim.on_acknowledged = _recorder(acked)
            stim.pulse(1, 0.1, ms=20)  # warm up: the first stimulus also pays `stim on`
            stim.wait_idle(10)
            for act, label, onset in trials:
                for s in schemes:
                    plan = restrict(hand_plan(act, label, coders[s]), drivable)
                    first, detected = _first_coded(plan), _detected_s(act)
                    if first is None or detected is None:
                        tallies[s].missed += 1
                        continue
                    delay = max(first.t, detected) - onset  # detection and coding: exact
                    ms = delay * 1000.0 + _play_start(stim, acked, _drives(first, width))
                    tallies[s].latencies_ms.append(ms)
                    tallies[s].detect_ms.append(delay * 1000.0)
        out[mode] = _pooled(tallies)
    return out


def _recorder(into: list):
    return lambda e: into.append((e.t, frozenset(e.pads)))


def _play_start(stim, acked: list, drives) -> float:
    """Set one contact's first coded state; ms until the box's ok says it runs all of it.
    Then all off, and a pause as between trials (the driver tidies free slots in it)."""
    n = len(acked)
    t_set = stim.clock.now()
    stim.set_active(drives)
    if not stim.wait_idle(10):
        raise RuntimeError("the driver did not settle")
    pads = frozenset(drives)
    t_ok = next((t for t, on in acked[n:] if pads <= on), None)
    stim.all_off()
    if not stim.wait_idle(10):
        raise RuntimeError("the driver did not settle")
    stim.clock.sleep(INTER_TRIAL_S)  # simulated time: the writer is pumped meanwhile
    if t_ok is None:
        raise RuntimeError("the box never ran the coded pads")
    return (t_ok - t_set) * 1000.0


def _pooled(tallies: dict[str, Tally]) -> dict:
    every = [x for t in tallies.values() for x in t.latencies_ms]
    detect = [x for t in tallies.values() for x in t.detect_ms]
    missed = sum(t.missed for t in tallies.values())
    pooled: dict[str, object] = dict(Tally(every, detect, missed).summary())
    pooled["mean"] = statistics.fmean(every) if every else None
    pooled["schemes"] = {s: t.summary() for s, t in tallies.items()}
    return pooled
