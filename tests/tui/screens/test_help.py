"""The help screen lists every key of every view."""

from __future__ import annotations

from dcs_gcs.tui.app import VIEWS, DcsApp
from dcs_gcs.tui.screens.help import HelpScreen


def test_help_lists_every_binding(tui):
    async def scenario(app, pilot):
        await pilot.press("f1")
        screen = app.screen
        assert isinstance(screen, HelpScreen)
        text = " ".join(str(s.render()) for s in screen.query(".help-group"))
        for bindings in [DcsApp.BINDINGS] + [view.BINDINGS for _, _, view in VIEWS]:
            for b in bindings:
                if b.description:
                    assert (b.tooltip or b.description) in text
        groups = [str(label.render()) for label in screen.query(".heading")]
        assert groups[1:] == ["Global"] + [title for _, title, _ in VIEWS]
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)

    tui.run(tui.app(), scenario)


def test_help_scrolls_with_the_arrow_keys(tui):
    async def scenario(app, pilot):
        await pilot.press("f1")
        screen = app.screen
        box = screen.query_one("#help")
        assert app.focused is box and "↑ ↓" in str(screen.query_one("#help-hint").render())
        assert box.max_scroll_y > 0  # at 80 x 24 the list is longer than the screen
        await pilot.press("down", "down", "down")
        await pilot.pause()
        assert box.scroll_y == 3
        await pilot.press("end")
        await pilot.pause()
        assert box.scroll_y == box.max_scroll_y
        last = screen.query(".help-group").last()
        assert last.region.bottom <= box.region.bottom  # the last group can be read
        await pilot.press("up")
        await pilot.pause()
        assert box.scroll_y == box.max_scroll_y - 1

    tui.run(tui.app(), scenario)
