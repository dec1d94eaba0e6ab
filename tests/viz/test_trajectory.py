"""Plan and sweep figures: the artists show the plan's data, with units, land, keep-outs and
legends off the map; PNGs are written."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.viz.axes import KEEP_OUT_LABEL, LAND_LABEL, Units
from dcs_gcs.viz.trajectory import plot_sweep, plot_trajectory, plot_waypoints
from tests.viz.conftest import ISLAND
from tests.viz.figures import legend_texts, maps, window_extent


def test_trajectory_figure(plan, tmp_path):
    path = tmp_path / "trajectory.png"
    fig = plot_trajectory(DoubleGyre(), plan, path)
    assert path.read_bytes()[:4] == b"\x89PNG"
    (ax,) = maps(fig)
    line = next(li for li in ax.lines if li.get_label() == "trajectory")
    _, pos, _ = plan.trajectory.sample(0.01)
    np.testing.assert_allclose(line.get_xydata(), pos)
    markers = {li.get_label(): li.get_xydata()[0] for li in ax.lines if li.get_marker() in "s^"}
    np.testing.assert_allclose(markers["start"], [0.1, 0.1])
    np.testing.assert_allclose(markers["goal"], [1.9, 0.9])
    numbers = [t.get_text() for t in ax.texts]
    assert numbers == ["1", "2"]
    assert "J = 6.500" in ax.get_title() and "flow at t = 0 (0 s)" in ax.get_title()
    assert "D = 3 (30 s)" in ax.get_title()  # the duration in the plan's seconds too
    (box,) = [c for c in ax.collections if c.get_label() == KEEP_OUT_LABEL]
    np.testing.assert_allclose(
        box.get_paths()[0].vertices[:4], [[0.2, 0.6], [0.4, 0.6], [0.4, 0.9], [0.2, 0.9]]
    )
    # the margin the path keeps from it: the box grown by the spec's metres in domain units
    metres = plan.spec.keep_out_margin()
    (margin,) = [c for c in ax.collections if c.get_label() == f"keep-out margin ({metres:g} m)"]
    ring = np.concatenate(margin.get_segments())
    m = metres / 100.0
    np.testing.assert_allclose([ring[:, 0].min(), ring[:, 0].max()], [0.2 - m, 0.4 + m], atol=1e-9)
    np.testing.assert_allclose([ring[:, 1].min(), ring[:, 1].max()], [0.6 - m, 0.9 + m], atol=1e-9)
    # the plan's frame (100 m per domain unit, 10 s per flow-time unit) labels the axes
    assert ax.get_xlabel() == "x (domain units, 1 = 100 m)"
    (bar,) = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert bar.get_ylabel() == "speed (m/s)"


def test_trajectory_figure_draws_land_and_a_legend_off_the_map(plan, land_flow):
    fig = plot_trajectory(land_flow, plan)
    (ax,) = maps(fig)
    (land,) = [c for c in ax.collections if c.get_label() == LAND_LABEL]
    corners = np.concatenate([p.vertices for p in land.get_paths()])
    assert corners[:, 0].min() >= ISLAND[0] - 0.1 and corners[:, 0].max() <= ISLAND[1] + 0.1
    texts = legend_texts(fig)
    for label in ("trajectory", "start", "goal", KEEP_OUT_LABEL, LAND_LABEL):
        assert label in texts
    (legend,) = fig.legends
    box, area = window_extent(legend, fig), ax.get_window_extent()
    assert box.y1 <= area.y0  # below the map: it hides no part of the path


def test_waypoint_figure_shows_trials_and_the_time_of_the_field(plan, tmp_path, land_flow):
    fig = plot_waypoints(land_flow, plan, tmp_path / "w.png", t=1.5)
    assert len(maps(fig)) == 2  # trial errors beside the map
    assert (tmp_path / "w.png").stat().st_size > 1000
    title = maps(fig)[1].get_title()
    assert "flow at t = 1.5 (15 s)" in title and "all snapshots" in title
    assert LAND_LABEL in legend_texts(fig)


def test_waypoint_figure_numbers_in_visiting_order(plan):
    """As on the trajectory figure, with the selection order alongside."""
    fig = plot_waypoints(DoubleGyre(), plan)
    labels = {t.get_text(): t.xy for ax in fig.axes for t in ax.texts if hasattr(t, "xy")}
    assert set(labels) == {"2 (s1)", "1 (s2)"}
    np.testing.assert_allclose(labels["1 (s2)"], plan.ordered_waypoints[0])


def _summary():
    summary = []
    for m in (1, 2, 3):
        row = {"m": m, "n": 2 * m, "failed": 0}
        for key in "EFD":
            row[f"{key}_mean"], row[f"{key}_std"] = float(m), 0.1
        summary.append(row)
    return summary


def test_sweep_figure(tmp_path):
    fig = plot_sweep(_summary(), tmp_path / "s.png", units=Units(100.0, 10.0))
    axes = maps(fig)
    assert len(axes) == 3
    assert [ax.get_title()[:3] for ax in axes] == ["(a)", "(b)", "(c)"]
    np.testing.assert_allclose(axes[2].lines[0].get_ydata(), [1.0, 2.0, 3.0])
    assert (tmp_path / "s.png").stat().st_size > 1000
    assert axes[0].get_ylabel() == "E, relative error (no units)"
    assert axes[1].get_ylabel().startswith("F (domain units")
    assert axes[2].get_ylabel() == "D (flow-time units)"
    # the frame's SI values beside: F x L^2/T = 1000 m^2/s, D x T = 10 s per unit
    assert [a.get_ylabel() for a in axes[1].child_axes] == ["F (m\N{SUPERSCRIPT TWO}/s)"]
    assert [a.get_ylabel() for a in axes[2].child_axes] == ["D (s)"]
    # the band is one standard deviation, and says so
    band = axes[0].collections[0]
    lower = band.get_paths()[0].vertices[:, 1].min()
    assert lower == pytest.approx(0.9)  # mean 1 - std 0.1 at m = 1
    assert "\u00b11 std" in legend_texts(fig)
    assert "standard deviation" in fig.get_suptitle() and "n = 2, 4, 6 per m" in fig.get_suptitle()


def test_sweep_figure_in_metres_and_seconds():
    fig = plot_sweep(_summary(), units=Units(1.0, 1.0))
    axes = maps(fig)
    assert axes[1].get_ylabel() == "F (m\N{SUPERSCRIPT TWO}/s)" and axes[2].get_ylabel() == "D (s)"
    assert not axes[1].child_axes and not axes[2].child_axes
