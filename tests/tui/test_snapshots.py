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


@pytest.mark.parametrize("tab", ["3", "4", "5"])
def test_vehicle_reconstruct_and_sweep_screens(snap_compare, tmp_path, tab):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=[tab], terminal_size=(80, 24), run_before=_flow_loaded)


def test_help_screen(snap_compare, tmp_path):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=["f1"], terminal_size=(80, 24), run_before=_flow_loaded)


def test_confirmation_dialog(snap_compare, tmp_path):
    from dcs_gcs.tui.screens.confirm import ConfirmScreen

    async def run_before(pilot) -> None:
        await _flow_loaded(pilot)
        await pilot.press("3")
        pilot.app.push_screen(
            ConfirmScreen(
                "Arm and start?",
                "PX4 boat 1:1 at udpin:127.0.0.1:14540 (disarmed): ARM it and start the "
                "uploaded mission (47 items, 40 s planned); it is put in HOLD at the end",
                ["a leg passes 3 m from keep-out 1 (acceptance radius 5 m)"],
                yes="Arm and start",
            )
        )
        await pilot.pause()

    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, terminal_size=(80, 24), run_before=run_before)


def test_file_dialog(snap_compare, tmp_path):
    (tmp_path / "flows").mkdir()
    (tmp_path / "flows" / "gyre.nc").write_bytes(b"")
    (tmp_path / "flow.npz").write_bytes(b"")

    async def run_before(pilot) -> None:
        await _flow_loaded(pilot)
        await pilot.press("o")
        tree = pilot.app.screen.query_one("#picker-tree")
        listed: set[str] = set()
        while listed != {"flows", "flow.npz"}:  # the tree lists the folder in a worker
            await pilot.pause(0.05)
            listed = {node.data.path.name for node in tree.root.children if node.data}
        path = pilot.app.screen.query_one("#picker-path")
        path.cursor_blink = False  # the cursor shown, whenever the picture is taken
        await pilot.pause()

    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, terminal_size=(80, 24), run_before=run_before)
