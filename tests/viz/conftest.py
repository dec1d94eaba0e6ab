"""Shared fixtures of the figure tests: a small plan and a flow with land."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.spec import MissionSpec

#: The land block of :func:`land_flow` (cell centres inside it are NaN).
ISLAND = (0.85, 1.15, 0.35, 0.65)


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


@pytest.fixture(scope="session")
def land_flow():
    """The double gyre on a 21 x 11 grid with an island of NaN cells (:data:`ISLAND`)."""
    x, y, t = np.linspace(0, 2, 21), np.linspace(0, 1, 11), np.linspace(0, 2, 5)
    u, v = DoubleGyre().velocity(x[None, None, :], y[None, :, None], t[:, None, None])
    u, v = np.broadcast_to(u, (5, 11, 21)).copy(), np.broadcast_to(v, (5, 11, 21)).copy()
    x0, x1, y0, y1 = ISLAND
    land = (x[None, :] > x0) & (x[None, :] < x1) & (y[:, None] > y0) & (y[:, None] < y1)
    u[:, land], v[:, land] = np.nan, np.nan
    return GriddedFlow(x, y, t, u, v, source="gyre with an island")
