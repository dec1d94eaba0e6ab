"""The Sweep view: run_sweep in a worker on the Plan form's spec, the Fig. 7 table and
curves, the files written, bad settings."""

from __future__ import annotations

import json

from dcs_gcs.sweep import run_sweep


def test_a_small_sweep_in_the_view(tui, tmp_path):
    """m = 1..2, one set, one shuffle, in the UI's process (one worker): the table shows
    run_sweep's summary of the same spec, and sweep.csv / .json / .png are written."""

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        form = app.query_one("#plan-form")
        form.field_widget("trajectory.nodes").value = "4"
        await pilot.press("5")
        view = app.query_one("#sweep-view")
        for wid, text in {"sweep-m-max": "x"}.items():
            app.query_one(f"#{wid}").value = text
        await pilot.press("escape", "s")
        assert not view.running and "sweep: m to must be an integer >= 1" in tui.log_text(app)
        settings = {
            "sweep-m-min": "1",
            "sweep-m-max": "2",
            "sweep-sets": "1",
            "sweep-shuffles": "1",
            "sweep-jobs": "1",
        }
        for wid, text in settings.items():
            app.query_one(f"#{wid}").value = text
        await pilot.press("escape", "s")
        assert view.running
        await tui.until(pilot, lambda: not view.running, timeout=120, what="the sweep")
        assert view.result is not None, tui.log_text(app)
        spec = form.spec
        expected = run_sweep(spec, range(1, 3), sets=1, shuffles=1, jobs=1).summary
        table = app.query_one("#sweep-table")
        assert table.row_count == 2
        for i, row in enumerate(expected):
            cells = [str(c) for c in table.get_row_at(i)]
            assert cells[:3] == [str(row["m"]), str(row["n"]), str(row["failed"])]
            assert cells[3].startswith(f"{row['E_mean']:.4g} ± ")
            assert cells[5].startswith(f"{row['D_mean']:.4g} ± ")
        assert len(app.query_one("#sweep-D").data) == 2
        out = tmp_path / "out" / "sweep"
        assert json.loads((out / "sweep.json").read_text())["summary"] == view.result.summary
        assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
        assert not (out / "sweep.partial.csv").exists()
        assert "sweep done" in tui.log_text(app)

    tui.run(tui.app(), scenario)
