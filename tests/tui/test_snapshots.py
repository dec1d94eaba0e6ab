"""Snapshot tests of the main screens (pytest-textual-snapshot; update with --snapshot-update).

Deterministic: no timestamps in the log, paths shown relative to the working directory,
a hand-made plan (not the solver's), no link or SITL (their live numbers change).
"""

from __future__ import annotations

import pytest

from dcs_gcs.tui.app import DcsApp


async def _flow_loaded(pilot) -> None:
    app = pilot.app
    while app.flow_data is None:
        await pilot.pause(0.05)
    await pilot.pause()


@pytest.mark.parametrize("size", [(80, 24), (120, 36)])
def test_flow_screen(snap_compare, tmp_path, size):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, terminal_size=size, run_before=_flow_loaded)


@pytest.mark.parametrize("size", [(80, 24), (120, 36)])
def test_plan_screen(snap_compare, tui, tmp_path, size):
    tui.hand_made_plan(tmp_path / "plan.json")

    async def run_before(pilot) -> None:
        await _flow_loaded(pilot)
        await pilot.press("2")
        assert pilot.app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
        table = pilot.app.query_one("#plan-table")
        while table._require_update_dimensions:  # the table sizes its columns when idle
            await pilot.pause(0.05)
        await pilot.pause()

    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, terminal_size=size, run_before=run_before)


@pytest.mark.parametrize("tab", ["3", "4"])
def test_vehicle_and_reconstruct_screens(snap_compare, tmp_path, tab):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=[tab], terminal_size=(80, 24), run_before=_flow_loaded)


def test_help_screen(snap_compare, tmp_path):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=["f1"], terminal_size=(80, 24), run_before=_flow_loaded)
