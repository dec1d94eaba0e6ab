"""Flow figures: the reusable background, waypoints, per-trial errors, the PNG."""

from dataclasses import replace

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, GriddedFlow, sample
from dcs_gcs.sensing import select_waypoints
from dcs_gcs.viz.axes import KEEP_OUT_LABEL, LAND_LABEL, Units
from dcs_gcs.viz.flow import draw_flow, field_at, new_figure, plot_selection
from tests.viz.figures import legend_texts

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def gyre():
    flow = DoubleGyre(nx=20, ny=10, dt=0.1)
    return flow, sample(flow)


def test_field_at_from_a_flow_and_from_snapshots(gyre):
    flow, snaps = gyre
    _, _, u, _, t = field_at(flow, 0.0)
    assert u.shape == (10, 20) and t == 0.0
    np.testing.assert_allclose(u, snaps.u[0])
    *_, t_snap = field_at(snaps, 0.26)
    assert t_snap == pytest.approx(0.3)  # the nearest snapshot


def test_field_at_masks_invalid_cells():
    x, y, t = np.linspace(0, 1, 5), np.linspace(0, 1, 4), np.linspace(0, 1, 3)
    u = np.ones((3, 4, 5))
    u[:, 0, 0] = np.nan
    _, _, uu, _, _ = field_at(GriddedFlow(x, y, t, u, u), 0.5)
    assert np.isnan(uu[0, 0]) and np.isfinite(uu[1:, 1:]).all()


@pytest.mark.parametrize("style", ["quiver", "streamlines"])
def test_draw_flow_on_an_axes(gyre, style):
    flow, snaps = gyre
    fig = new_figure(6, 3)
    ax = fig.subplots()
    artist = draw_flow(ax, snaps, 0.0, style=style, keep_out=[[0.2, 0.6, 0.1, 0.4]])
    assert artist is not None
    assert ax.get_xlim() == (0.0, 2.0) and ax.get_ylim() == (0.0, 1.0)
    dots = [line for line in ax.lines if line.get_marker() == "."]
    assert len(dots) == 1 and dots[0].get_xdata().size == snaps.n_locations
    (box,) = [c for c in ax.collections if c.get_label() == KEEP_OUT_LABEL]
    np.testing.assert_allclose(box.get_paths()[0].vertices[0], (0.2, 0.1))  # its corner
    assert ax.get_title() == "flow at t = 0" and ax.get_xlabel() == "x (domain units)"
    with pytest.raises(ValueError, match="style"):
        draw_flow(ax, flow, style="arrows")


def test_draw_flow_in_the_frame_units_with_land(land_flow):
    """Speed in m/s through the frame's scales, metres on top, the island grey."""
    fig = new_figure(6, 3)
    ax = fig.subplots()
    arrows = draw_flow(ax, land_flow, 1.0, units=Units(100.0, 10.0))
    _, _, u, v, _ = field_at(land_flow, 1.0)  # 21 x 11: every cell has an arrow
    shown = np.ma.filled(np.ma.asarray(arrows.get_array(), dtype=float), np.nan)
    np.testing.assert_allclose(shown, 10.0 * np.hypot(u, v).ravel())  # m/s, NaN on land
    (bar,) = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert bar.get_ylabel() == "speed (m/s)"
    assert ax.get_title() == "flow at t = 1 (10 s)"
    assert ax.get_xlabel() == "x (domain units, 1 = 100 m)"
    assert [c.get_label() for c in ax.collections if c.get_label() == LAND_LABEL]


def test_plot_selection_with_trials_writes_a_png(gyre, tmp_path):
    _, snaps = gyre
    sel = select_waypoints(snaps, 3, "random", trials=6)
    path = tmp_path / "sel.png"
    fig = plot_selection(snaps, sel, path)
    assert path.read_bytes()[:8] == PNG
    err_ax = fig.axes[0]
    assert err_ax.get_yscale() == "log" and err_ax.lines[0].get_ydata().size == 6
    red = [line for line in fig.axes[1].lines if line.get_marker() == "o"]
    np.testing.assert_allclose(red[0].get_xydata(), sel.points)
    assert err_ax.get_ylabel() == "expected relative error (no units)"
    assert "flow at t = 0" in fig.axes[1].get_title()  # which time the field is
    assert {"waypoints", "candidate cells"} <= set(legend_texts(fig))


def test_plot_selection_without_trials_has_one_map(gyre):
    flow, snaps = gyre
    sel = select_waypoints(snaps, 2, "qr", certify=False)
    assert sel.trial_errors.size == 2  # the pivoted set and its guard: drawn as trials
    fig = plot_selection(flow, replace(sel, trial_errors=None))
    maps = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(maps) == 1 and "qr: m = 2" in maps[0].get_title()
