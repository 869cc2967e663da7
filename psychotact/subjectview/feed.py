"""The session's side of the subject view: follow the runner, publish what the subject may see.

A session opens one :class:`SubjectFeed` (headless loop or session screen). The
recorder calls :meth:`SubjectFeed.follow` after each batch of effects is on
disk, so an answer's feedback is published only once its row is logged; the
publisher's thread polls the live pad and sensor activity (shown only where
:func:`~psychotact.subjectview.model.subject_view` allows it). Nothing here
may stop a session: a socket that cannot be served leaves the feed silent,
with a note for the experimenter.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from psychotact.model.protocol import Protocol
from psychotact.session.plan import Shown, StimulusPlan
from psychotact.session.runner import SessionRunner
from psychotact.session.sources import sensed
from psychotact.subjectview import wire
from psychotact.subjectview.model import (
    Live,
    Snapshot,
    SubjectView,
    is_blind,
    snapshot_of,
    subject_view,
)
from psychotact.subjectview.publisher import Publisher, Unavailable

if TYPE_CHECKING:
    from psychotact.session.devices import SessionDevices
    from psychotact.session.setup import Prepared

LiveFn = Callable[[], Live]
FAST_TICK_S = 0.04  # pad and sensor activity is sampled this often while it is shown
SLOW_TICK_S = 0.1  # otherwise only the stimulator's stopped flag is
Now = Callable[[], float]


class SubjectFeed:
    def __init__(
        self,
        protocol: Protocol,
        now: Now,
        live: LiveFn,
        publisher: Publisher | None,
        note: str = "",
    ) -> None:
        self.protocol = protocol
        self.now = now
        self.live = live
        self.publisher = publisher
        self.note = note
        self._snapshot: Snapshot | None = None
        self._shown: SubjectView | None = None
        self._lock = threading.Lock()
        self._unfollow: Callable[[], None] = lambda: None

    def follow(self, runner: SessionRunner) -> None:
        """Called on the session's thread after its state changed (never raises)."""
        try:
            snap = snapshot_of(runner)
            with self._lock:  # the poller must not publish an older state after this one
                self._snapshot = snap
            self.refresh()
        except Exception:  # the subject's screen must never stop a session
            return

    def refresh(self) -> None:
        if self.publisher is None:
            return
        with self._lock:
            snap = self._snapshot
            if snap is None:
                return
            view = subject_view(self.protocol, snap, self._activity())
            shows_activity = snap.phase is not None and not is_blind(self.protocol, snap.phase)
            self.publisher.tick_s = FAST_TICK_S if shows_activity else SLOW_TICK_S
            if view == self._shown:
                return
            self._shown = view
            self.publisher.publish({"type": "view", "t": round(self.now(), 3), **view.to_data()})

    def tick(self) -> None:
        """The publisher's poll: activity changes, only while a view is attached."""
        if self.publisher is not None and self.publisher.clients:
            self.refresh()

    def _activity(self) -> Live:
        try:
            return self.live()
        except Exception:  # a broken sensor or stimulator read: the state still goes out
            return Live()

    @property
    def attached(self) -> int:
        return self.publisher.clients if self.publisher else 0

    def status(self) -> str:
        if self.publisher is None:
            return f"subject view: unavailable ({self.note})" if self.note else ""
        n = self.attached
        return f"subject view: {n} attached" if n else "subject view: not attached"

    def close(self, reason: str = "the session closed") -> None:
        # The recorder outlives the session (the caller's outcome holds it): a listener
        # left on it would keep this feed, its activity source and so the session's
        # devices (the stimulator and its records, the hand, the detector) alive.
        self._unfollow()
        self._unfollow = lambda: None
        if self.publisher is not None:
            self.publisher.close(reason)


def open_feed(prepared: Prepared, data_dir: Path, now: Now, live: LiveFn) -> SubjectFeed:
    """Serve this session's subject view on ``<data_dir>/.subject-view-sub-<ID>.sock``."""
    p = prepared
    subject = p.request.subject
    path = wire.socket_path(data_dir, subject)
    feed = SubjectFeed(p.protocol, now, live, None)
    hello = wire.hello(subject, p.protocol.task.value, p.protocol.name, os.getpid())
    try:
        feed.publisher = Publisher(path, hello, tick=feed.tick, tick_s=SLOW_TICK_S).start()
    except (Unavailable, OSError) as e:
        feed.note = str(e)
    except Exception as e:  # never the reason a session cannot run
        feed.note = f"{type(e).__name__}: {e}"
    listeners = p.recorder.listeners

    def follow() -> None:
        feed.follow(p.runner)

    def unfollow() -> None:
        if follow in listeners:
            listeners.remove(follow)

    listeners.append(follow)
    feed._unfollow = unfollow
    follow()
    return feed


class PlanTap:
    """The ``on_plan`` hook that remembers the plan being played, so the view can light the
    hand's sensors (a source that senses contacts itself, the live one, says them instead)."""

    def __init__(self, now: Now) -> None:
        self.now = now
        self.shown: Shown | None = None

    def planned(self, plan: StimulusPlan) -> None:
        self.shown = Shown(plan, self.now())


def devices_feed(
    prepared: Prepared, data_dir: Path, now: Now, devices: SessionDevices
) -> tuple[SubjectFeed, Callable[[StimulusPlan], None]]:
    """The headless hook: a feed over the session's own devices, and the ``on_plan`` hook
    its presentations give."""
    tap = PlanTap(now)

    def live() -> Live:
        state = devices.stim.state
        return Live(
            frozenset(state.active), sensed(devices.source, tap.shown, now()), bool(state.stopped)
        )

    return open_feed(prepared, data_dir, now, live), tap.planned
