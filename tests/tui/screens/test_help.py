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
