"""Trajectory NLP: constraints hold on the saved spline everywhere, costs are what they claim,
infeasible requests are named, and the NLP is built once and re-solved."""

import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st

from dcs_gcs import interrupt
from dcs_gcs.errors import Cancelled, InfeasibleError
from dcs_gcs.flow import DoubleGyre, GriddedFlow, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import HarmonicModel
from dcs_gcs.trajectory import (
    Budget,
    SolveLimitReached,
    TrajectoryOptimizer,
    clearance,
    energy,
    masked_boxes,
)

START, GOAL = np.array([0.1, 0.1]), np.array([1.9, 0.9])
WAYPOINTS = np.array([[0.6, 0.8], [1.3, 0.2]])


def dense(traj, per_interval=200):
    """Times, positions, velocities sampled finely on every node interval (ends included)."""
    s = np.linspace(0.0, 1.0, per_interval)
    t = (traj.t[:-1, None] + np.diff(traj.t)[:, None] * s).ravel()
    pos, vel = traj.at(t)
    return t, pos, vel


def dense_acceleration(traj, per_interval=200):
    """|acceleration| inside every node interval by central differences of ``traj.at``'s
    velocity (exact for the spline's quadratic velocity; not the optimiser's formula)."""
    s = np.linspace(0.001, 0.999, per_interval)
    h = np.diff(traj.t)
    t = (traj.t[:-1, None] + h[:, None] * s).ravel()
    d = np.repeat(h, per_interval) * 1e-4
    acc = (traj.at(t + d)[1] - traj.at(t - d)[1]) / (2 * d[:, None])
    return np.linalg.norm(acc, axis=1)


def fine_energy(traj, flow, order=20):
    """F by Gauss-Legendre with ``order`` points per node interval (not the NLP's rule)."""
    x, w = np.polynomial.legendre.leggauss(order)
    s, w = (x + 1) / 2, w / 2
    h = np.diff(traj.t)
    t = (traj.t[:-1, None] + h[:, None] * s).ravel()
    pos, vel = traj.at(t)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    integrand = ((vel[:, 0] - u) ** 2 + (vel[:, 1] - v) ** 2).reshape(h.size, -1)
    return float(np.sum(h * (integrand @ w)))


@pytest.fixture(scope="module")
def gyre():
    return DoubleGyre()


@pytest.fixture(scope="module")
def solved(gyre):
    opt = TrajectoryOptimizer(gyre, 2, v_max=0.7, nodes=6)
    points = np.vstack([START, WAYPOINTS, GOAL])
    return opt, points, opt.solve(points, weights=(1.0, 0.0, 1.0))


def test_passes_through_start_waypoints_goal(solved):
    _, points, res = solved
    traj = res.trajectory
    assert res.success
    np.testing.assert_allclose(traj.xy[traj.waypoint_nodes], points, atol=1e-12)
    pos, _ = traj.at(traj.t[traj.waypoint_nodes])
    np.testing.assert_allclose(pos, points, atol=1e-6)
    assert traj.waypoint_nodes.tolist() == [0, 6, 12, 18]


def test_relative_speed_never_exceeds_vmax_between_nodes(solved, gyre):
    _, _, res = solved
    t, pos, vel = dense(res.trajectory)
    u, v = gyre.velocity(pos[:, 0], pos[:, 1], t)
    speed = np.hypot(vel[:, 0] - u, vel[:, 1] - v)
    assert speed.max() <= 0.7 + 1e-6
    # the optimum is time-heavy, so it rides the limit somewhere
    assert speed.max() > 0.69


@pytest.fixture(scope="module")
def limited(gyre):
    """A vehicle at rest at both ends with a_max = 2 (2 m/s^2 at 100 m and 10 s per unit)."""
    opt = TrajectoryOptimizer(gyre, 2, v_max=0.7, a_max=2.0, rest_at_ends=True, nodes=6)
    points = np.vstack([START, WAYPOINTS, GOAL])
    return opt, points, opt.solve(points, weights=(1.0, 0.0, 1.0))


def test_rest_at_ends_and_acceleration_limit_hold_everywhere(limited, solved, gyre):
    _, points, res = limited
    traj = res.trajectory
    assert res.success
    np.testing.assert_array_equal(traj.velocity[[0, -1]], 0.0)  # at rest at start and goal
    pos, _ = traj.at(traj.t[traj.waypoint_nodes])
    np.testing.assert_allclose(pos, points, atol=1e-6)
    acc = dense_acceleration(traj)
    assert acc.max() <= 2.0 + 1e-6
    assert acc.max() > 1.99  # the limit binds: it shapes the path
    assert res.acceleration == pytest.approx(acc.max(), abs=1e-4)
    t, pos, vel = dense(traj)
    u, v = gyre.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6
    assert gyre.bounds.contains(pos[:, 0], pos[:, 1], tol=1e-12).all()
    # the unlimited vehicle starts at speed, accelerates harder and arrives sooner
    free = solved[2]
    assert np.linalg.norm(free.trajectory.velocity[0]) > 0.5
    assert dense_acceleration(free.trajectory).max() > 4.0
    assert free.D < res.D
    assert pytest.approx(fine_energy(traj, gyre), rel=1e-6) == res.F
    assert pytest.approx(traj.duration, rel=1e-12) == res.D


@pytest.mark.parametrize("a_max", [5.0, 50.0])
def test_acceleration_limit_that_binds_at_a_few_turns_or_not_at_all(solved, gyre, a_max):
    """Limits above the guess's needs: the problem without them is solved first and kept
    when it complies (50), or slowed down and re-solved with them (5)."""
    opt = TrajectoryOptimizer(gyre, 2, v_max=0.7, a_max=a_max, nodes=6)
    _, points, free = solved
    res = opt.solve(points, weights=(1.0, 0.0, 1.0))
    acc = dense_acceleration(res.trajectory)
    assert res.success and acc.max() <= a_max + 1e-6
    if a_max > acc.max() + 1:
        assert pytest.approx(free.J, rel=1e-6) == res.J  # the unlimited optimum complies
    else:
        assert acc.max() > a_max - 0.01 and res.J > free.J
    t, pos, vel = dense(res.trajectory)
    u, v = gyre.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6


def test_waypoint_unreachable_under_the_acceleration_limit_is_named(gyre):
    # from rest, 1.8 units need 2 sqrt(1.8 / a) = 85 time units at a = 1e-3; at most 20 allowed
    opt = TrajectoryOptimizer(gyre, 0, a_max=1e-3, rest_at_ends=True, nodes=4)
    with pytest.raises(InfeasibleError) as info:
        opt.solve(np.vstack([START, GOAL]))
    msg = str(info.value)
    assert msg.startswith("goal (1.9, 0.9) cannot be reached from start (0.1, 0.1)")
    assert "a_max = 0.001" in msg and "acceleration limit" in msg and "\n" not in msg


def test_stays_in_domain(solved, gyre):
    _, pos, _ = dense(solved[2].trajectory)
    assert gyre.bounds.contains(pos[:, 0], pos[:, 1], tol=1e-12).all()


def test_costs_recomputed_independently(solved, gyre):
    _, _, res = solved
    traj = res.trajectory
    assert pytest.approx(traj.t[-1] - traj.t[0], rel=1e-12) == res.D
    assert pytest.approx(fine_energy(traj, gyre), rel=1e-6) == res.F
    assert pytest.approx(energy(traj, gyre), rel=1e-9) == res.F
    assert pytest.approx(res.D + res.F, rel=1e-12) == res.J


def test_energy_is_an_integral_independent_of_node_count(gyre):
    """Same path at two node counts: F agrees to a fraction of a percent, D too."""
    points = np.vstack([START, WAYPOINTS, GOAL])
    coarse = TrajectoryOptimizer(gyre, 2, nodes=5).solve(points)
    fine = TrajectoryOptimizer(gyre, 2, nodes=12).solve(points)
    assert pytest.approx(fine.F, rel=0.02) == coarse.F
    assert pytest.approx(fine.D, rel=0.02) == coarse.D


def test_built_once_and_resolved_for_another_order(solved):
    opt, points, first = solved
    build = opt.build_seconds
    swapped = points[[0, 2, 1, 3]]
    res = opt.solve(swapped, weights=(1.0, 0.0, 1.0))
    assert opt.build_seconds == build  # no rebuild
    np.testing.assert_allclose(res.trajectory.xy[res.trajectory.waypoint_nodes], swapped)
    assert pytest.approx(first.J) != res.J


def test_ground_speed_limit(gyre):
    opt = TrajectoryOptimizer(gyre, 1, v_max=0.5, nodes=6, speed_limit="ground")
    res = opt.solve(np.vstack([START, [1.0, 0.6], GOAL]))
    _, _, vel = dense(res.trajectory)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    assert speed.max() <= 0.5 + 1e-6
    assert speed.max() > 0.49


def test_start_time_shifts_the_clock(gyre):
    opt = TrajectoryOptimizer(gyre, 1, nodes=5)
    points = np.vstack([START, [1.0, 0.6], GOAL])
    late = opt.solve(points, t0=2.5)
    assert late.trajectory.t[0] == 2.5
    t, pos, vel = dense(late.trajectory)
    u, v = gyre.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6


def test_keep_out_box_is_never_entered(gyre):
    box = [0.8, 1.2, 0.3, 0.7]
    opt = TrajectoryOptimizer(gyre, 0, nodes=12, keep_out=[box])
    res = opt.solve(np.vstack([[0.5, 0.5], [1.5, 0.5]]), weights=(1.0, 0.0, 1.0))
    _, pos, _ = dense(res.trajectory, 400)
    inside = (
        (pos[:, 0] > box[0]) & (pos[:, 0] < box[1]) & (pos[:, 1] > box[2]) & (pos[:, 1] < box[3])
    )
    assert not inside.any()
    assert res.clearance > 0


def test_a_keep_out_reaching_the_domain_edge_leaves_no_gap_along_it(gyre):
    from dcs_gcs.trajectory.regions import sealed_to_edges

    box = [0.9, 1.1, 0.0, 0.4]  # from the bottom edge up: the way is over it, not under it
    sealed = sealed_to_edges(np.array([box, [0.2, 0.3, 0.4, 0.5]]), gyre.bounds)
    assert sealed[0, 2] < -1.0 and sealed[0, 3] == 0.4 and list(sealed[1]) == [0.2, 0.3, 0.4, 0.5]
    opt = TrajectoryOptimizer(gyre, 0, nodes=12, keep_out=[box])
    res = opt.solve(np.vstack([[0.5, 0.05], [1.5, 0.05]]), weights=(1.0, 0.0, 1.0))
    _, pos, _ = dense(res.trajectory, 400)
    under = (pos[:, 0] > box[0]) & (pos[:, 0] < box[1])
    assert pos[under, 1].min() >= box[3] - 1e-6  # it goes over the box


def box_distance(pos: np.ndarray, box) -> np.ndarray:
    """Euclidean distance of points ``(K, 2)`` to a box (shapely; 0 inside)."""
    return shapely.distance(shapely.points(pos), shapely.box(box[0], box[2], box[1], box[3]))


@pytest.mark.parametrize("vehicle", [{}, {"a_max": 2.0, "rest_at_ends": True}])
def test_the_path_keeps_the_keep_out_margin_between_its_nodes(gyre, vehicle):
    box, points = [0.8, 1.2, 0.3, 0.7], np.array([[0.5, 0.5], [1.5, 0.5]])
    opt = TrajectoryOptimizer(gyre, 0, nodes=12, keep_out=[box], keep_out_margin=0.05, **vehicle)
    res = opt.solve(points, weights=(1.0, 0.0, 1.0))
    assert res.success
    _, pos, _ = dense(res.trajectory, 400)
    passes = box_distance(pos, box).min()
    assert 0.05 <= res.clearance <= passes  # kept, and reported as a lower bound
    # without the margin the shortest way hugs the box
    bare = TrajectoryOptimizer(gyre, 0, nodes=12, keep_out=[box], **vehicle)
    _, pos, _ = dense(bare.solve(points, weights=(1.0, 0.0, 1.0)).trajectory, 400)
    assert 0 <= box_distance(pos, box).min() < 0.05


def test_a_waypoint_just_beyond_the_margin_is_reached(gyre):
    # 1 mm in domain units beyond it: the bound between the dense samples must be that tight
    opt = TrajectoryOptimizer(
        gyre, 1, nodes=8, keep_out=[[0.8, 1.2, 0.3, 0.7]], keep_out_margin=0.04
    )
    res = opt.solve(np.array([START, [1.0, 0.741], GOAL]), weights=(1.0, 0.0, 1.0))
    assert res.success and 0.04 <= res.clearance <= 0.041


@settings(max_examples=50)
@given(
    st.lists(st.floats(-1, 1), min_size=12, max_size=12),
    st.floats(0.1, 0.9),
    st.floats(0.1, 0.9),
    st.sampled_from([0.0, 0.02, 0.2]),
)
@example([0, 0, -1, 0, 0, 0, 0.5, 0, 0, 0, 0, 0], 0.5, 0.25, 0.0)  # turns back between samples
def test_the_dense_clearance_is_a_lower_bound_between_the_samples(data, bx, by, above):
    from dcs_gcs.plan import Trajectory
    from dcs_gcs.trajectory.optimizer import dense_clearance

    xy, velocity = np.reshape(data[:6], (3, 2)), 3 * np.reshape(data[6:], (3, 2))
    traj = Trajectory(np.array([0.0, 0.5, 1.0]), xy, velocity, np.array([0, 2]))
    box = [bx - 0.05, bx + 0.05, by - 0.05, by + 0.05]
    coarse = dense_clearance(traj, np.array([box]), above=above, samples=8)  # may refine
    fine = dense(traj, 4000)[1].reshape(2, 4000, 2)
    outside = np.array([box_distance(f, box).min() for f in fine])
    inside = [clearance(f, np.array([box])).min() for f in fine]  # negative: the depth
    assert (coarse <= np.where(outside > 0, outside, inside) + 1e-12).all()


def test_points_closer_than_the_margin_are_named(gyre):
    opt = TrajectoryOptimizer(
        gyre, 1, nodes=4, keep_out=[[0.9, 1.1, 0.4, 0.6]], keep_out_margin=0.05
    )
    with pytest.raises(InfeasibleError, match=r"waypoint 1 \(1.12, 0.5\) is 0.02 from a keep-out"):
        opt.solve(np.vstack([START, [1.12, 0.5], GOAL]))


def test_a_leg_under_a_box_sealed_to_the_edge_starts_over_it(gyre):
    # straight through the box, the start gave IPOPT a path it could not pull out of it
    box = [1.4, 1.6, 0.0, 0.35]
    opt = TrajectoryOptimizer(gyre, 0, nodes=10, keep_out=[box], keep_out_margin=0.02)
    points = np.array([[1.2, 0.1], [1.8, 0.1]])
    guess = opt.layout.trajectory(opt.initial_guess(points), points, 0.0)
    _, pos, _ = dense(guess, 50)
    assert pos[np.abs(pos[:, 0] - 1.5) < 0.1, 1].min() > 0.35  # the guess goes over the box
    res = opt.solve(points, weights=(1.0, 0.0, 1.0))
    assert res.success and res.clearance >= 0.02


@pytest.mark.parametrize(
    ("point", "match"),
    [
        ([2.5, 0.5], "waypoint 1 \\(2.5, 0.5\\) is outside the domain"),
        ([1.0, 0.5], "waypoint 1 \\(1, 0.5\\) is inside a keep-out area"),
    ],
)
def test_bad_waypoints_are_named(gyre, point, match):
    opt = TrajectoryOptimizer(gyre, 1, nodes=4, keep_out=[[0.9, 1.1, 0.4, 0.6]])
    with pytest.raises(InfeasibleError, match=match):
        opt.solve(np.vstack([START, point, GOAL]))


def _river(u0=1.0, mask=None):
    """A steady uniform current ``u0`` to the east on [0, 2] x [0, 1] (gridded)."""
    x, y, t = np.linspace(0, 2, 21), np.linspace(0, 1, 11), np.array([0.0, 1.0, 2.0])
    u = np.full((3, 11, 21), u0)
    v = np.zeros_like(u)
    if mask is not None:
        u[:, mask] = np.nan
        v[:, mask] = np.nan
    return GriddedFlow(x, y, t, u, v, source="river")


def test_unreachable_waypoint_against_the_current_is_named():
    opt = TrajectoryOptimizer(_river(1.0), 1, v_max=0.3, nodes=4)
    with pytest.raises(InfeasibleError) as info:
        opt.solve(np.array([[1.5, 0.5], [0.5, 0.5], [1.8, 0.5]]))
    msg = str(info.value)
    assert msg.startswith("waypoint 1 (0.5, 0.5) cannot be reached from start (1.5, 0.5)")
    assert "v_max = 0.3" in msg
    assert "\n" not in msg


def test_rest_in_a_current_faster_than_vmax_is_named():
    opt = TrajectoryOptimizer(_river(1.0), 1, v_max=0.3, rest_at_ends=True, nodes=4)
    with pytest.raises(InfeasibleError, match=r"^start \(1.5, 0.5\): the flow there \(1\) is"):
        opt.solve(np.array([[1.5, 0.5], [0.5, 0.5], [1.8, 0.5]]))


@pytest.mark.parametrize("vehicle", [{}, {"a_max": 0.5, "rest_at_ends": True}])
def test_gridded_flow_with_masked_cells_is_avoided(vehicle):
    mask = np.zeros((11, 21), dtype=bool)
    mask[4:7, 9:12] = True  # an island around (1.0, 0.5)
    flow = _river(0.1, mask)
    boxes = masked_boxes(flow)
    assert boxes.shape == (1, 4)
    np.testing.assert_allclose(boxes[0], [0.85, 1.15, 0.35, 0.65])
    opt = TrajectoryOptimizer(flow, 0, v_max=0.5, nodes=12, **vehicle)
    res = opt.solve(np.array([[0.4, 0.5], [1.6, 0.5]]))
    assert res.success
    _, pos, vel = dense(res.trajectory, 400)
    b = boxes[0]
    inside = (pos[:, 0] > b[0]) & (pos[:, 0] < b[1]) & (pos[:, 1] > b[2]) & (pos[:, 1] < b[3])
    assert not inside.any()
    t, _, _ = dense(res.trajectory, 400)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.5 + 1e-6
    if vehicle:
        np.testing.assert_array_equal(res.trajectory.velocity[[0, -1]], 0.0)
        assert 0.49 < dense_acceleration(res.trajectory).max() <= 0.5 + 1e-6


@pytest.fixture(scope="module")
def model():
    flow = DoubleGyre(dt=0.1)
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    return HarmonicModel().fit(pod, snaps, period=flow.period)


@pytest.mark.parametrize("vehicle", [{}, {"a_max": 2.0, "rest_at_ends": True}])
def test_information_term_is_the_models_and_lowers_j(gyre, model, vehicle):
    sigma = 0.01 * model.velocity_rms_
    opt = TrajectoryOptimizer(gyre, 1, nodes=6, error_model=model, sigma=sigma, **vehicle)
    points = np.vstack([START, [1.0, 0.7], GOAL])
    weights = (1.0, 1000.0, 1.0)
    plain = opt.solve(points, weights=(1.0, 0.0, 1.0))
    withE = opt.solve(points, weights=weights, warm=plain)
    traj = withE.trajectory
    # E through the model's numpy path on the saved nodes (trapezoid in time)
    e_numpy = model.expected_error(traj.t, traj.xy[:, 0], traj.xy[:, 1], sigma)
    assert pytest.approx(e_numpy, rel=1e-9) == withE.E
    assert (
        pytest.approx(
            model.expected_error(plain.trajectory.t, *plain.trajectory.xy.T, sigma), rel=1e-9
        )
        == plain.E
    )
    j_plain = weights[0] * plain.D + weights[1] * plain.E + weights[2] * plain.F
    assert j_plain - 1e-4 > withE.J
    assert withE.E < plain.E
    t, pos, vel = dense(traj)
    u, v = gyre.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6
    if vehicle:
        np.testing.assert_array_equal(traj.velocity[[0, -1]], 0.0)
        assert dense_acceleration(traj).max() <= 2.0 + 1e-6


@pytest.fixture(scope="module")
def gridded_gyre(gyre):
    """The double gyre sampled on a 50 x 25 grid every 0.05 (a gridded copy)."""
    g = DoubleGyre(dt=0.05).grid()
    u, v = gyre.velocity(g.x[None, None, :], g.y[None, :, None], g.t[:, None, None])
    return GriddedFlow(g.x, g.y, g.t, u, v, period=gyre.period, source="gridded gyre")


@pytest.mark.parametrize("vehicle", [{}, {"a_max": 2.0, "rest_at_ends": True}])
def test_a_gridded_copy_of_the_gyre_gives_the_analytic_trajectory(gyre, gridded_gyre, vehicle):
    points = np.vstack([START, WAYPOINTS, GOAL])
    analytic = TrajectoryOptimizer(gyre, 2, nodes=6, **vehicle).solve(points)
    opt = TrajectoryOptimizer(gridded_gyre, 2, nodes=6, **vehicle)
    res = opt.solve(points)
    assert res.success and pytest.approx(analytic.J, rel=0.01) == res.J
    # The NLP's F is the energy in the flow's own interpolant (what the vehicle meets) ...
    assert pytest.approx(energy(res.trajectory, gridded_gyre), rel=1e-9) == res.F
    # ... and the speed limit holds in it between the nodes.
    t, pos, vel = dense(res.trajectory)
    u, v = gridded_gyre.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6


def test_an_iteration_cap_ends_the_solve_with_its_reason(gyre):
    opt = TrajectoryOptimizer(gyre, 2, nodes=6)
    points = np.vstack([START, WAYPOINTS, GOAL])
    seen = []
    budget = Budget(iterations=5, progress=lambda it, s: seen.append((it, s)))
    with pytest.raises(SolveLimitReached, match=r"^max_iterations = 5 reached after [\d.]+ s$"):
        opt.solve(points, budget=budget)
    assert [it for it, _ in seen] == [1, 2, 3, 4, 5]
    assert [s for _, s in seen] == sorted(s for _, s in seen)  # elapsed time grows
    assert opt.solve(points).success  # the optimiser is usable afterwards, uncapped


def test_a_time_cap_ends_the_solve(gyre):
    opt = TrajectoryOptimizer(gyre, 1, nodes=4)
    with pytest.raises(SolveLimitReached, match=r"^max_seconds_per_order = 1e-09 s reached"):
        opt.solve(np.vstack([START, [1.0, 0.6], GOAL]), budget=Budget(seconds=1e-9))


def test_the_progress_callback_can_cancel_inside_a_solve(gyre):
    opt = TrajectoryOptimizer(gyre, 1, nodes=4)

    def progress(iterations, seconds):
        if iterations == 3:
            raise Cancelled("cancelled by the operator")

    with pytest.raises(Cancelled):
        opt.solve(np.vstack([START, [1.0, 0.6], GOAL]), budget=Budget(progress=progress))


def test_a_recorded_interrupt_ends_the_solve(gyre):
    """A signal during IPOPT is recorded (CasADi would swallow the exception): the solve
    stops at its next iteration and raises KeyboardInterrupt."""
    opt = TrajectoryOptimizer(gyre, 1, nodes=4)
    seen = []

    def progress(iterations, seconds):
        seen.append(iterations)
        if iterations == 2:
            interrupt.request()

    try:
        with pytest.raises(KeyboardInterrupt):
            opt.solve(np.vstack([START, [1.0, 0.6], GOAL]), budget=Budget(progress=progress))
    finally:
        interrupt.clear()
    assert seen == [1, 2]
