"""Every parameter of the simulated subject, in one place, each with its source.

A source is a published figure (cited, approximately: the simulated subject is a
rehearsal tool, not a model of any one person) or ``guess``, with why the value is
plausible. ``guess (tuned)`` marks the few values set so that the default simulated
study lands near the thesis's Table 5.1 *as a whole* (no per-task value exists: every
task goes through the same skin and the same learner). ``psychotact bench coding``
and ``tests/session/test_rehearsal_predicts_the_paper.py`` show what they give.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields


def _p(default: float, source: str) -> float:
    return field(default=default, metadata={"source": source})


@dataclass(frozen=True)
class SubjectParameters:
    # --- where: the forearm's spatial acuity -------------------------------------------
    pad_pitch_mm: float = _p(
        10.0,
        "guess: centre-to-centre pad distance of the 4x4 matrix electrodes (the thesis "
        "gives no dimensions; ~1 cm is usual for forearm matrix electrodes)",
    )
    localization_sd_mm: float = _p(
        5.0,
        "order of the forearm's point-localization error for touch, about 1 cm "
        "(Weinstein 1968, 'Intensive and extensive aspects of tactile sensitivity'); an "
        "electrode's whole pattern is mislocated together. guess (tuned) within that order",
    )
    blur_sd_mm: float = _p(
        10.0,
        "guess: one pad's sensation spreads about one pitch (electrotactile sensations "
        "are diffuse; forearm two-point thresholds are ~3-4 cm, Weinstein 1968)",
    )
    # --- how strong: intensity relative to each pad's threshold --------------------------
    weber_intensity: float = _p(
        0.15,
        "Weber fraction for electrotactile current / charge: JNDs of roughly 10-30 % "
        "(Kaczmarek et al. 1991, IEEE Trans Biomed Eng 38:1, review)",
    )
    # --- when: limited temporal resolution -------------------------------------------------
    temporal_jitter_s: float = _p(
        0.02,
        "tactile temporal-order threshold ~20 ms (Hirsh & Sherrick 1961); on top, a pad's "
        "first pulse comes up to one pulse period (1/30 s) after it is switched on",
    )
    simultaneity_s: float = _p(
        0.04,
        "guess: times closer than this feel simultaneous (tactile simultaneity "
        "thresholds are tens of ms); the floor under every perceived duration",
    )
    weber_duration: float = _p(
        0.2,
        "Weber fraction for tactile durations and intervals of 0.1-2 s, ~0.15-0.25 "
        "(Grondin 2010, Atten Percept Psychophys 72:561, review)",
    )
    # --- how much: extent of the stimulated area ------------------------------------------
    weber_numerosity: float = _p(
        0.15,
        "guess (tuned): how much of the forearm is stimulated, as a Weber fraction of the "
        "number of pads; numerosity Weber fractions are ~0.15-0.3 in vision (Halberda & "
        "Feigenson 2008); the low end, as the patterns are well learned",
    )
    # --- learning across familiarization and supervised training ---------------------------
    prior_examples: float = _p(
        3.0,
        "guess: how many examples' worth the subject's own sense of their noise counts "
        "for, before the examples of a class say how much it varies",
    )
    novice_noise: float = _p(
        0.6,
        "guess: extra perceptual noise of a first-time subject (x 1.6 at the first "
        "stimulus), fading with practice (perceptual learning)",
    )
    practice_trials: float = _p(
        25.0,
        "guess: stimuli over which the novice noise falls by 1/e (a familiarization plus "
        "part of supervised training)",
    )
    attention_floor: float = _p(
        0.25,
        "guess: attention goes to features that tell the classes apart; a feature whose "
        "classes differ by this much (between-class over within-class variance) gets "
        "half weight",
    )
    # --- deciding ---------------------------------------------------------------------
    decision_noise: float = _p(
        1.0,
        "guess (tuned): memory and decision noise, in units of the squared-z distance "
        "to each class's remembered pattern (Thurstonian)",
    )
    lapse: float = _p(
        0.03,
        "lapse rate: 0-6 % in typical psychophysics (Wichmann & Hill 2001, Percept "
        "Psychophys 63:1293)",
    )


def sources() -> dict[str, str]:
    """Parameter name -> its source, for the README and the tests."""
    return {f.name: str(f.metadata["source"]) for f in fields(SubjectParameters)}
