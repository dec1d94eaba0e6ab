"""The Flow view: loading flows, stepping time, the POD spectrum, bad input."""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow import DoubleGyre, save_npz
from dcs_gcs.tui.widgets.field_map import ARROWS


def test_double_gyre_loads_and_time_steps(tui):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        fmap = app.query_one("#flow-map")
        assert fmap.has_field and fmap.caption == "t = 0.00"
        rows = fmap.text_lines()
        # clockwise left gyre at t = 0: eastward along the top, westward along the bottom
        # (arrows on every other row)
        assert "→" in rows[1] and "←" in rows[-2] + rows[-1]
        assert sum(ch in ARROWS for row in rows for ch in row) >= 20
        assert "1250 locations" in str(app.query_one("#flow-info").render())
        spectrum = app.query_one("#flow-spectrum").data
        assert len(spectrum) == 10 and spectrum[0] > spectrum[1] > spectrum[3]
        energy = str(app.query_one("#flow-energy").render())
        assert "99 %: 2 modes" in energy
        before = fmap.text_lines()
        await pilot.press("right_square_bracket", "right_square_bracket")
        assert fmap.caption == "t = 1.00" and app.query_one("#flow-view").time == 1.0
        assert fmap.text_lines() != before  # the gyres moved
        await pilot.press("left_square_bracket")
        assert fmap.caption == "t = 0.50"
        assert "flow loaded: double-gyre" in tui.log_text(app)

    tui.run(tui.app(), scenario)


def test_bad_path_and_malformed_file_keep_the_app_working(tui, tmp_path):
    bad = tmp_path / "broken.npz"
    np.savez(bad, x=np.arange(3.0), y=np.arange(2.0), t=np.arange(4.0))  # no u, v
    garbage = tmp_path / "garbage.nc"
    garbage.write_bytes(b"this is not netcdf")

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        view = app.query_one("#flow-view")
        for source, expected in (
            (str(tmp_path / "missing.npz"), "no such file"),
            (str(bad), "missing array(s) u, v"),
            (str(garbage), "not a readable NetCDF file"),
        ):
            view.load(source)
            await tui.until(pilot, lambda e=expected: e in tui.log_text(app), what=expected)
            await tui.notified(pilot, expected)
            assert "load failed" in str(app.query_one("#flow-info").render())
        # the double gyre stays loaded and usable
        assert app.flow_data.source == "double-gyre"
        await pilot.press("right_square_bracket")
        assert app.query_one("#flow-map").caption == "t = 0.50"

    tui.run(tui.app(), scenario)


def test_file_picker_and_path_input_load_a_gridded_flow(tui, tmp_path):
    save_npz(tmp_path / "small.npz", DoubleGyre(nx=9, ny=5, t_end=2.0, dt=0.5))

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("o")
        picker = app.screen
        assert type(picker).__name__ == "FilePicker"
        await pilot.pause()
        tree = picker.query_one("#picker-tree")
        await tui.until(pilot, lambda: len(tree.root.children) > 0, what="the tree to fill")
        assert [str(c.label) for c in tree.root.children] == ["small.npz"]
        tree.select_node(tree.root.children[0])
        await tui.until(pilot, lambda: "small.npz" in app.flow_data.source, what="small.npz")
        assert app.flow_data.snapshots.n_locations == 45
        assert "45 locations" in str(app.query_one("#flow-info").render())
        # the same through the path input, back to the built-in flow
        app.query_one("#flow-path").focus()
        app.query_one("#flow-path").value = ""
        await pilot.press(*"double-gyre", "enter")
        await tui.until(pilot, lambda: app.flow_data.source == "double-gyre", what="gyre")
        # the plan form follows the loaded flow
        assert app.query_one("#spec-flow-source").value == "double-gyre"

    tui.run(tui.app(), scenario)
