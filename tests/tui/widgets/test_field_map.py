"""The half-block field map: geometry, colours, arrows and overlays."""

from __future__ import annotations

import asyncio

import numpy as np
from textual.app import App

from dcs_gcs.tui.widgets.field_map import ARROWS, FieldMap, Marker, Polyline


class _One(App):
    def compose(self):
        yield FieldMap(id="m")


def _run(scenario, size=(42, 11)):
    async def main():
        app = _One()
        async with app.run_test(size=size) as pilot:
            await pilot.pause()
            await scenario(app.query_one(FieldMap), pilot)

    asyncio.run(main())


def test_geometry_arrows_overlays_and_nan_cells():
    x = np.linspace(0, 2, 21)
    y = np.linspace(0, 1, 11)
    u = np.ones((11, 21))  # uniform eastward flow
    v = np.zeros((11, 21))
    speed = np.tile(x, (11, 1))
    speed[0, 0] = np.nan  # an invalid cell at the south-west corner

    async def scenario(fmap, pilot):
        assert not fmap.has_field and fmap.text_lines() == []
        fmap.set_field(x, y, speed, u, v, label="s")
        # 42 x 11 cells, one row for the legend: a 2:1 domain fits 40 x 10 (20 px high)
        assert fmap.map_size() == (40, 10, 1)
        assert fmap.cell_of(0, 1) == (0, 0) and fmap.cell_of(2, 0) == (39, 9)
        assert fmap.cell_of(2.5, 0.5) is None
        rows = fmap.text_lines()
        arrows = {ch for row in rows for ch in row if ch in ARROWS}
        assert arrows == {"→"}
        fmap.set_overlays(
            [Marker(1.0, 0.5, "12"), Marker(1.95, 0.95, "G")],
            [Polyline(np.array([[0.0, 0.75], [2.0, 0.75]]), glyph="*")],
        )
        rows = fmap.text_lines()
        col, row = fmap.cell_of(1.0, 0.5)
        assert rows[row][col : col + 2] == "12"
        assert rows[0][39] == "G"
        assert rows[2].count("*") == 40  # the path crosses the whole row
        # colours: low speed dark (viridis), high speed bright; NaN cells grey
        strip = fmap.render_line(5)
        styles = [seg.style for seg in strip if seg.text == "▀"]
        first, last = styles[0].color.triplet, styles[-1].color.triplet
        assert sum(first) < sum(last)
        corner = list(fmap.render_line(9))[1].style  # south-west cell (after the pad)
        assert corner.bgcolor.triplet == (58, 58, 58)
        assert all(st.bgcolor.triplet != (58, 58, 58) for st in styles)
        on_path = [seg.style for seg in fmap.render_line(2) if seg.text == "*"]
        assert len({s.bgcolor.triplet for s in on_path}) > 1  # the map shows under the path
        assert fmap.scalar_range == (0.0, 2.0)
        fmap.clear()
        assert not fmap.has_field and fmap.markers == []

    _run(scenario)


def test_tall_widget_keeps_the_aspect_ratio():
    async def scenario(fmap, pilot):
        fmap.set_field(np.linspace(0, 2, 3), np.linspace(0, 1, 2), np.zeros((2, 3)))
        width, height, pad = fmap.map_size()
        assert (width, height) == (20, 5) and pad == 0  # 20 px wide, 10 px high

    _run(scenario, size=(20, 30))
