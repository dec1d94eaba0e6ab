"""Vehicle kinematics: drift with the flow, speed / acceleration limits, position control."""

import math

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.geo import GeoFrame
from sitl.model import Limits, Setpoint, VehicleModel


class _Uniform:
    """A steady uniform flow, easy to reason about."""

    def __init__(self, u: float, v: float):
        self.u, self.v = u, v
        self.bounds = None
        self.period = None
        self.source = "uniform"

    def velocity(self, x, y, t):
        return np.full(np.shape(x), self.u), np.full(np.shape(x), self.v)


def _model(flow=None, limits=None, vertical="surface", start=(10.0, 10.0, 0.0)):
    return VehicleModel(
        flow or DoubleGyre(), GeoFrame(), np.array(start), 0.0, limits or Limits(), vertical
    )


def test_unpropelled_vehicle_drifts_with_a_uniform_flow():
    model = _model(_Uniform(0.1, -0.05))  # domain units per flow time: 1 m/s east, 0.5 m/s south
    for i in range(100):
        model.step(i * 0.1, 0.1, None)
    assert model.position[1] == pytest.approx(10.0 + 10.0)
    assert model.position[0] == pytest.approx(10.0 - 5.0)
    assert np.allclose(model.ground_velocity[:2], [-0.5, 1.0])


def test_flow_time_uses_t0_and_time_scale():
    model = VehicleModel(DoubleGyre(), GeoFrame(time_scale=4.0), np.zeros(3), t0=2.5)
    assert model.flow_time(10.0) == pytest.approx(5.0)


def test_velocity_setpoint_is_ground_velocity_with_acceleration_limit():
    limits = Limits(max_accel=1.0, max_speed=10.0)
    model = _model(_Uniform(0.2, 0.0), limits)  # 2 m/s current to the east
    sp = Setpoint(velocity=np.array([1.0, 0.0, math.nan]))  # 1 m/s north over ground
    speeds = []
    for i in range(100):
        model.step(i * 0.05, 0.05, sp)
        speeds.append(np.linalg.norm(model.own_velocity))
    assert np.allclose(model.ground_velocity[:2], [1.0, 0.0], atol=1e-9)
    # own velocity must cancel the 2 m/s current and add 1 m/s north: |own| = sqrt(5)
    assert speeds[-1] == pytest.approx(math.sqrt(5))
    assert max(np.diff([0.0, *speeds])) <= 1.0 * 0.05 + 1e-12


def test_speed_limit_lets_a_strong_current_win():
    model = _model(_Uniform(0.5, 0.0), Limits(max_speed=2.0, max_accel=100.0))  # 5 m/s east
    for i in range(200):
        model.step(i * 0.05, 0.05, Setpoint(position=np.array([10.0, -100.0, math.nan])))
    assert np.linalg.norm(model.own_velocity) == pytest.approx(2.0)
    assert model.ground_velocity[1] == pytest.approx(3.0)  # still pushed east at 5 - 2 m/s


def test_position_controller_reaches_and_holds_target_in_a_flow():
    model = _model(limits=Limits(cruise_speed=3.0))
    target = np.array([40.0, 60.0, math.nan])
    for i in range(4000):
        model.step(i * 0.02, 0.02, Setpoint(position=target))
    assert np.hypot(*(model.position[:2] - target[:2])) < 0.05
    assert np.linalg.norm(model.ground_velocity[:2]) < 0.05


def test_cruise_speed_caps_ground_speed_toward_a_position():
    model = _model(limits=Limits(cruise_speed=1.5, max_accel=5.0))
    far = np.array([10.0, 150.0, math.nan])
    for i in range(500):
        model.step(i * 0.02, 0.02, Setpoint(position=far))
    assert np.linalg.norm(model.ground_velocity[:2]) == pytest.approx(1.5, rel=2e-3)


def test_vertical_envelopes():
    copter = _model(vertical="air", start=(0.0, 0.0, 0.0))
    sub = _model(vertical="water", start=(0.0, 0.0, 0.0))
    boat = _model(start=(0.0, 0.0, 0.0))
    for i in range(400):
        copter.step(i * 0.05, 0.05, Setpoint(position=np.array([0.0, 0.0, -5.0])))
        sub.step(i * 0.05, 0.05, Setpoint(velocity=np.array([0.0, 0.0, -1.0])))  # try to fly
        boat.step(i * 0.05, 0.05, Setpoint(position=np.array([0.0, 0.0, 7.0])))
    assert copter.position[2] == pytest.approx(-5.0, abs=0.01)
    assert sub.position[2] == 0.0  # cannot rise above the surface
    assert boat.position[2] == 0.0


def test_yaw_follows_setpoint_at_a_bounded_rate():
    model = _model(_Uniform(0.0, 0.0))
    sp = Setpoint(position=model.position.copy(), yaw=math.pi / 2)
    model.step(0.0, 0.1, sp)
    assert model.yaw == pytest.approx(math.radians(9.0))
    for i in range(20):
        model.step(i * 0.1, 0.1, sp)
    assert model.yaw == pytest.approx(math.pi / 2)


def test_gridded_flow_matches_its_analytic_source():
    gyre = DoubleGyre()
    x = np.linspace(0, 2, 81)
    y = np.linspace(0, 1, 41)
    t = np.linspace(0, 1, 11)
    tt, yy, xx = np.meshgrid(t, y, x, indexing="ij")
    u, v = gyre.velocity(xx, yy, tt)
    grid = GriddedFlow(x, y, t, u, v)
    a, b = _model(gyre), _model(grid)
    for i in range(500):
        a.step(i * 0.02, 0.02, None)
        b.step(i * 0.02, 0.02, None)
    assert np.hypot(*(a.position[:2] - b.position[:2])) < 0.05  # metres, after 10 s
