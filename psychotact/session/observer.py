"""A simulated subject who answers from the pad activity actually delivered.

The subject perceives a trial as a few features of the delivered pad
timeline: *where* (the pads, blurred over the forearm, so neighbouring pads
feel alike), *how many*, *how fast it spread* (first to last pad onset) and
*how soon it began*. It keeps one mental template per class: learned from the
familiarization trials (the class is shown) and from the supervised feedback
(the right answer is said), and, for a class never experienced, imagined from
the protocol (the class's expected pads and spread). An answer is drawn from
a softmax over the distances to the templates, so errors go to classes whose
patterns are alike (nested sizes, adjacent fingers under a topographic
mapping, adjacent speeds) and grow when pads were missing (the percept moves
away from its own template). On top, a little confusion with each class's
named neighbours and a small lapse rate. Deterministic for a seed.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from psychotact.model.forearm import N_PADS, pad_position
from psychotact.model.hand import REGION_NEIGHBOURS, Region
from psychotact.model.mapping import Mapping
from psychotact.model.protocol import Protocol, TaskId
from psychotact.session.plan import PadChange, expected_pads

# Electrode offsets on one strip of forearm: volar V1|V2, then, far away, dorsal D1|D2.
_ELECTRODE_X = {"V1": 0.0, "V2": 4.0, "D1": 14.0, "D2": 18.0}
_TIME_FLOOR_S = 0.05


@dataclass(frozen=True)
class ObserverSettings:
    acuity: float = 3.0  # separation of templates in units of decision noise
    neighbour_confusion: float = 0.05  # share of answers moved to a named neighbour
    lapse: float = 0.02  # share of answers that are pure guesses
    blur_pads: float = 1.0  # spatial blur of the percept (pad pitches)
    w_space: float = 1.0
    w_count: float = 0.6
    w_spread: float = 0.8
    w_latency: float = 0.3


@dataclass
class Percept:
    weights: np.ndarray  # per pad (index pad-1): 1 if driven (or the share of examples)
    count: float
    spread_s: float
    latency_s: float | None

    @classmethod
    def from_changes(cls, changes: Sequence[PadChange]) -> Percept:
        first_on: dict[int, float] = {}
        for c in sorted(changes, key=lambda c: c.t):
            for p in c.pads:
                first_on.setdefault(p, c.t)
        w = np.zeros(N_PADS)
        for p in first_on:
            w[p - 1] = 1.0
        onsets = list(first_on.values())
        return cls(
            weights=w,
            count=float(len(first_on)),
            spread_s=(max(onsets) - min(onsets)) if onsets else 0.0,
            latency_s=min(onsets) if onsets else None,
        )


@dataclass
class _Template:
    weights: np.ndarray
    count: float
    log_spread: float
    log_latency: float | None
    n: int = 0  # examples learned (0 = imagined from the protocol)

    def learn(self, p: Percept) -> None:
        k = self.n + 1
        if self.n == 0:  # the first real example replaces the imagined one
            self.weights, self.count = p.weights.copy(), p.count
            self.log_spread = _log_t(p.spread_s)
            self.log_latency = None if p.latency_s is None else _log_t(p.latency_s)
        else:
            self.weights += (p.weights - self.weights) / k
            self.count += (p.count - self.count) / k
            self.log_spread += (_log_t(p.spread_s) - self.log_spread) / k
            if p.latency_s is not None:
                lat = _log_t(p.latency_s)
                self.log_latency = (
                    lat
                    if self.log_latency is None
                    else self.log_latency + (lat - self.log_latency) / k
                )
        self.n = k


def _log_t(t: float) -> float:
    return math.log(max(t, 0.0) + _TIME_FLOOR_S)


def _blur_kernel(sigma: float) -> np.ndarray:
    xy = []
    for pad in range(1, N_PADS + 1):
        name, row, col = pad_position(pad)
        xy.append((_ELECTRODE_X[name] + col, float(row)))
    a = np.array(xy)
    d2 = ((a[:, None, :] - a[None, :, :]) ** 2).sum(-1)
    return np.exp(-d2 / (2 * sigma**2))


def neighbours(protocol: Protocol) -> dict[str, tuple[str, ...]]:
    """Named neighbours: anatomical for FD, adjacent levels for the ordinal tasks."""
    ids = protocol.class_ids
    if protocol.task == TaskId.FD:
        return {
            c: tuple(n.value for n in REGION_NEIGHBOURS[Region(c)] if n.value in ids) for c in ids
        }
    return {
        c: tuple(ids[j] for j in (i - 1, i + 1) if 0 <= j < len(ids)) for i, c in enumerate(ids)
    }


@dataclass
class Answer:
    class_id: str
    response_time_s: float
    probabilities: dict[str, float] = field(default_factory=dict)


class SimulatedObserver:
    def __init__(
        self,
        protocol: Protocol,
        mapping: Mapping,
        seed: int = 0,
        settings: ObserverSettings | None = None,
    ) -> None:
        self.protocol = protocol
        self.settings = settings or ObserverSettings()
        self.rng = random.Random(f"observer:{protocol.task.value}:{seed}")
        self._kernel = _blur_kernel(self.settings.blur_pads)
        self._neighbours = neighbours(protocol)
        self.templates: dict[str, _Template] = {}
        for c in protocol.classes:
            w = np.zeros(N_PADS)
            pads = expected_pads(c, mapping)
            for p in pads:
                w[p - 1] = 1.0
            self.templates[c.id] = _Template(w, float(len(pads)), _log_t(c.contact.spread_s), None)

    # --- perception ---------------------------------------------------------------------
    def _distance(self, p: Percept, t: _Template) -> float:
        s = self.settings
        a, b = self._kernel @ p.weights, self._kernel @ t.weights
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        space = 1.0 - (float(a @ b) / (na * nb) if na > 0 and nb > 0 else 0.0)
        count = abs(math.log((p.count + 1) / (t.count + 1)))
        spread = abs(_log_t(p.spread_s) - t.log_spread)
        d = s.w_space * space + s.w_count * count + s.w_spread * spread
        if p.latency_s is not None and t.log_latency is not None:
            d += s.w_latency * abs(_log_t(p.latency_s) - t.log_latency)
        return d

    def _template_percept(self, t: _Template) -> Percept:
        lat = None if t.log_latency is None else math.exp(t.log_latency) - _TIME_FLOOR_S
        return Percept(t.weights, t.count, math.exp(t.log_spread) - _TIME_FLOOR_S, lat)

    def _temperature(self) -> float:
        ids = list(self.templates)
        seps = []
        for i in ids:
            pi = self._template_percept(self.templates[i])
            seps.append(min(self._distance(pi, self.templates[j]) for j in ids if j != i))
        typical = float(np.median(seps))
        return typical / self.settings.acuity if typical > 1e-9 else 1.0

    def probabilities(self, changes: Sequence[PadChange]) -> dict[str, float]:
        """P(answer) for a delivered timeline."""
        s = self.settings
        percept = Percept.from_changes(changes)
        ids = list(self.templates)
        if percept.count == 0:
            return {c: 1.0 / len(ids) for c in ids}  # nothing felt: a guess
        d = np.array([self._distance(percept, self.templates[c]) for c in ids])
        z = np.exp(-(d - d.min()) / self._temperature())
        post = z / z.sum()
        smeared = (1 - s.neighbour_confusion) * post
        for k, c in enumerate(ids):
            nbrs = self._neighbours[c] or tuple(x for x in ids if x != c)
            for n in nbrs:
                smeared[ids.index(n)] += s.neighbour_confusion * post[k] / len(nbrs)
        final = (1 - s.lapse) * smeared + s.lapse / len(ids)
        return {c: float(v) for c, v in zip(ids, final, strict=True)}

    def answer(self, changes: Sequence[PadChange]) -> Answer:
        probs = self.probabilities(changes)
        ids = list(probs)
        choice = self.rng.choices(ids, weights=[probs[c] for c in ids])[0]
        entropy = -sum(p * math.log(p) for p in probs.values() if p > 0) / math.log(len(ids))
        rt = 0.45 + 0.9 * entropy + self.rng.lognormvariate(-1.5, 0.5)
        return Answer(choice, rt, probs)

    def learn(self, class_id: str, changes: Sequence[PadChange]) -> None:
        """Seen (familiarization) or told (supervised feedback): this was ``class_id``."""
        self.templates[class_id].learn(Percept.from_changes(changes))
