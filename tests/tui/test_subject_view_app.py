"""The subject's screen follows the stream it is given and ends with one line."""

from __future__ import annotations

from collections.abc import Iterator

from psychotact.subjectview.app import WAITING, SubjectViewApp
from psychotact.subjectview.client import Closed, LostSession
from psychotact.subjectview.model import SubjectView
from psychotact.tui.widgets.live_view import LiveView
from tests.subjectview.scripted import views
from tests.waiting import until


def _stream(names: list[str], end: Exception) -> Iterator[dict]:
    yield {"type": "hello", "subject": "07"}
    for name in names:
        yield {"type": "view", "t": 1.0, **views()[name].to_data()}
    raise end


async def test_follows_the_stream_and_ends_on_goodbye() -> None:
    names = ["introduction", "familiarization", "supervised", "supervised-feedback"]
    shown: list[str] = []
    app = SubjectViewApp(lambda: _stream(names, Closed("the session closed")))
    original = app.show

    def record(view: SubjectView) -> None:
        original(view)
        shown.append(view.text)

    app.show = record  # type: ignore[method-assign]
    async with app.run_test(size=(80, 24)) as pilot:
        assert await until(pilot, lambda: len(shown) >= len(names) or not app.is_running)
    assert app.return_code == 0
    assert shown == [WAITING.text, *(views()[n].text for n in names)]
    assert app.view.feedback.startswith("You said")


async def test_a_lost_session_ends_the_view_non_zero() -> None:
    app = SubjectViewApp(lambda: _stream(["validation"], LostSession("lost the session (x)")))
    async with app.run_test(size=(80, 24)) as pilot:
        await until(pilot, lambda: not app.is_running)
    assert app.return_code == 1


async def test_the_live_drawing_shows_only_in_familiarization() -> None:
    v = views()
    app = SubjectViewApp(view=v["familiarization"])
    async with app.run_test(size=(160, 45)) as pilot:
        live = app.query_one(LiveView)
        assert live.display and live.lit_pads == frozenset({1, 2, 5, 6})
        assert live.lit_sensors == frozenset({15, 16, 17, 18, 19})
        for name in ("supervised", "validation", "introduction"):
            app.show(v[name])
            await pilot.pause()
            assert not live.display and live.lit_pads == frozenset()
        app.show(v["supervised"])
        await pilot.pause()
        assert app.query_one("#options").display and not app.query_one("#feedback").display


async def test_every_state_fits_80x24_without_scrolling() -> None:
    for name, view in views().items():
        app = SubjectViewApp(view=view)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            assert app.screen.max_scroll_y == 0, name
