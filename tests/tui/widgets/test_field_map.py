"""The half-block field map: geometry, colours, arrows and overlays."""

from __future__ import annotations

import asyncio

import numpy as np
from textual.app import App

from dcs_gcs.tui.widgets.field_map import ARROWS, FieldMap, Marker, Polyline


class _One(App):
    def __init__(self, axes: bool):
        super().__init__()
        self.axes = axes

    def compose(self):
        yield FieldMap(id="m", axes=self.axes)


def _run(scenario, size=(42, 11), axes=False):
    async def main():
        app = _One(axes)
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


def _text(strip) -> str:
    return "".join(seg.text for seg in strip)


def test_axis_ticks_in_domain_units_and_metres():
    x, y = np.linspace(0, 2, 21), np.linspace(0, 1, 11)

    async def scenario(fmap, pilot):
        fmap.set_field(x, y, np.zeros((11, 21)), length_scale=100.0)
        width, height, left = fmap.map_size()
        # a gutter for the y labels ("0.5", "1"), the map 2:1 in the cells left of 42,
        # over 13 rows less the x ticks, the metres and the legend
        assert height == 9 and left in (4, 5) and width == 42 - left
        lines = [_text(fmap.render_line(k)) for k in range(13)]
        assert lines[0][:left].split() == ["1"] and lines[height - 1][:left].split() == ["0"]
        domain, metres = lines[height], lines[height + 1]
        for value, text in ((0.0, "0"), (1.0, "1"), (2.0, "2")):
            col = left + min(int(value / 2 * width), width - 1)
            assert domain[col - len(text) // 2 :].startswith(text), (value, domain)
        col = left + width // 2
        assert metres[col - 2 : col + 3] == "100 m" and "200 m" in metres
        assert "1 = 100 m" not in lines[-1]  # the metres have a row of their own
        # a domain in metres: one row, in m / km
        fmap.set_field(x * 25_000, y * 25_000, np.zeros((11, 21)), length_scale=1.0)
        lines = [_text(fmap.render_line(k)) for k in range(13)]
        width, height, left = fmap.map_size()
        assert lines[height].split() == ["0", "m", "20", "km", "40", "km"]
        assert any(line[:left].strip().endswith(" km") for line in lines[:height])
        assert "km" not in lines[height + 1]  # the legend: no second tick row

    _run(scenario, size=(42, 13), axes=True)


def test_a_map_without_a_spare_row_gives_the_scale_in_its_legend():
    async def scenario(fmap, pilot):
        fmap.set_field(
            np.linspace(0, 2, 3), np.linspace(0, 1, 2), np.zeros((2, 3)), length_scale=100.0
        )
        fmap.set_caption("t = 0.00")
        assert fmap.map_size()[1] == 8  # 10 rows: 8 of map, the x ticks, the legend
        legend = _text(fmap.render_line(9))
        assert legend.rstrip().endswith("t = 0.00  1 = 100 m")
        assert _text(fmap.render_line(8)).split() == ["0", "1", "2"]

    _run(scenario, size=(80, 10), axes=True)
