"""Plan and sweep figures: the artists show the plan's data, PNGs are written."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.spec import MissionSpec
from dcs_gcs.viz.trajectory import plot_sweep, plot_trajectory, plot_waypoints


@pytest.fixture
def plan():
    t = np.linspace(0.0, 3.0, 7)
    xy = np.column_stack([np.linspace(0.1, 1.9, 7), np.linspace(0.1, 0.9, 7)])
    vel = np.tile([0.6, 0.8 / 3], (7, 1))
    traj = Trajectory(t, xy, vel, [0, 2, 4, 6])
    spec = MissionSpec()
    spec.planner.keep_out = [[0.2, 0.4, 0.6, 0.9]]
    return Plan(
        spec=spec,
        waypoints=xy[[4, 2]],
        indices=[7, 3],
        order=[1, 0],
        trajectory=traj,
        costs={"D": 3.0, "E": 0.002, "F": 1.5, "J": 6.5},
        selection={"method": "cs", "error": 0.1, "pod_floor": 0.01, "trial_errors": [0.3, 0.1]},
    )


def test_trajectory_figure(plan, tmp_path):
    path = tmp_path / "trajectory.png"
    fig = plot_trajectory(DoubleGyre(), plan, path)
    assert path.read_bytes()[:4] == b"\x89PNG"
    ax = fig.axes[0]
    line = next(li for li in ax.lines if li.get_label() == "trajectory")
    _, pos, _ = plan.trajectory.sample(0.01)
    np.testing.assert_allclose(line.get_xydata(), pos)
    markers = {li.get_label(): li.get_xydata()[0] for li in ax.lines if li.get_marker() in "s^"}
    np.testing.assert_allclose(markers["start"], [0.1, 0.1])
    np.testing.assert_allclose(markers["goal"], [1.9, 0.9])
    numbers = [t.get_text() for t in ax.texts]
    assert numbers == ["1", "2"]
    assert "J = 6.500" in ax.get_title()
    assert len(ax.patches) == 1  # the keep-out box


def test_waypoint_figure_shows_trials(plan, tmp_path):
    fig = plot_waypoints(DoubleGyre(), plan, tmp_path / "w.png")
    assert len(fig.axes) >= 2  # trial errors beside the map
    assert (tmp_path / "w.png").stat().st_size > 1000


def test_waypoint_figure_numbers_in_visiting_order(plan):
    """As on the trajectory figure, with the selection order alongside."""
    fig = plot_waypoints(DoubleGyre(), plan)
    labels = {t.get_text(): t.xy for ax in fig.axes for t in ax.texts if hasattr(t, "xy")}
    assert set(labels) == {"2 (s1)", "1 (s2)"}
    np.testing.assert_allclose(labels["1 (s2)"], plan.ordered_waypoints[0])


def test_sweep_figure(tmp_path):
    summary = []
    for m in (1, 2, 3):
        row = {"m": m}
        for key in "EFD":
            row[f"{key}_mean"], row[f"{key}_std"] = float(m), 0.1
        summary.append(row)
    fig = plot_sweep(summary, tmp_path / "s.png")
    assert len(fig.axes) == 3
    np.testing.assert_allclose(fig.axes[2].lines[0].get_ydata(), [1.0, 2.0, 3.0])
    assert (tmp_path / "s.png").stat().st_size > 1000
