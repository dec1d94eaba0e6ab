"""Flow statistics: the acceleration bound a vehicle in the flow must allow for."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.flow.statistics import flow_acceleration, flow_max_speed, flow_rms


def test_flow_acceleration_of_the_double_gyre():
    """A bound of |du/dt + (v . grad) u| checked against finite differences along paths."""
    flow = DoubleGyre()
    bound = flow_acceleration(flow, 0.7)
    rng = np.random.default_rng(0)
    x, y, t = rng.uniform(0, 2, 2000), rng.uniform(0, 1, 2000), rng.uniform(0, 20, 2000)
    u = np.stack(flow.velocity(x, y, t), axis=-1)
    angle = rng.uniform(0, 2 * np.pi, 2000)
    v = u + 0.7 * np.stack([np.cos(angle), np.sin(angle)], axis=-1)  # own speed v_max
    e = 1e-6
    ahead = np.stack(flow.velocity(x + e * v[:, 0], y + e * v[:, 1], t + e), axis=-1)
    behind = np.stack(flow.velocity(x - e * v[:, 0], y - e * v[:, 1], t - e), axis=-1)
    seen = np.linalg.norm((ahead - behind) / (2 * e), axis=1)
    assert seen.max() <= bound < 2 * seen.max()
    assert flow_acceleration(flow, 0.0) < bound  # slower vehicles see less of it


def test_rms_and_largest_speed_of_the_double_gyre():
    """The double gyre's speed peaks at pi A (1 + 2 epsilon) (v at x = 0, y = 1/2 when
    sin(omega t) = -1, all on the grid and its 41 times); the RMS lies well below it."""
    flow = DoubleGyre()
    assert flow_max_speed(flow) == pytest.approx(np.pi * 0.1 * 1.5, rel=1e-9)
    assert 0.2 * flow_max_speed(flow) < flow_rms(flow) < 0.5 * flow_max_speed(flow)
