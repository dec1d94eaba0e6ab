"""Snapshot tests of the main screens (pytest-textual-snapshot; update with --snapshot-update).

The app is built deterministically: fixed spec and seed, no timestamps in the log, and
paths shown relative to a fixed working directory name.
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


def test_plan_form_screen(snap_compare, tmp_path):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=["2"], terminal_size=(80, 24), run_before=_flow_loaded)


def test_help_screen(snap_compare, tmp_path):
    app = DcsApp(workdir=tmp_path, timestamps=False)
    assert snap_compare(app, press=["f1"], terminal_size=(80, 24), run_before=_flow_loaded)
