"""The app frame: tabs by digit keys, escape out of fields, log panel, terminal sizes."""

from __future__ import annotations

import pytest

from dcs_gcs.tui.app import VIEWS
from dcs_gcs.tui.widgets.field_map import FieldMap


@pytest.mark.parametrize("size", [(80, 24), (132, 43)])
def test_every_view_fits_the_terminal(tui, size):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        for i, (tab, _, _) in enumerate(VIEWS):
            await pilot.press(str(i + 1))
            await pilot.pause()
            view = app.query_one(f"#{tab}-view")
            assert app.query_one("#tabs").active == tab
            assert app.focused is not None and view in app.focused.ancestors_with_self
            region = view.region
            assert region.width == size[0] and region.bottom <= size[1] - 1  # footer below
            for fmap in view.query(FieldMap):
                assert fmap.region.width >= 24 and fmap.region.height >= 7, (tab, fmap.id)
                assert fmap.region.right <= size[0]
                if fmap.has_field:
                    width, height, _ = fmap.map_size()
                    assert width >= 20 and height >= 5, (tab, fmap.id, width, height)
        footer = app.query_one("Footer")
        assert footer.region.y == size[1] - 1 and footer.region.height == 1

    tui.run(tui.app(), scenario, size=size)


def test_escape_leaves_a_field_and_log_toggles(tui):
    async def scenario(app, pilot):
        app.query_one("#flow-path").focus()
        await pilot.press("1", "escape")  # "1" is typed into the field, not a tab switch
        assert app.query_one("#flow-path").value.endswith("1")
        assert app.focused is app.query_one("#flow-map")
        await pilot.press("ctrl+l")
        assert not app.query_one("#log").display
        await pilot.press("ctrl+l")
        assert app.query_one("#log").display

    tui.run(tui.app(), scenario)
