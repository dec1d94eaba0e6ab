"""Orderings: seeded shuffles, the flow-aware leg estimate and the search."""

import itertools

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.ordering import LegEstimator, random_orders, search_orders


def uniform(u0: float, v0: float = 0.0) -> GriddedFlow:
    x, y, t = np.linspace(0, 2, 5), np.linspace(0, 1, 3), np.array([0.0, 1.0, 2.0])
    return GriddedFlow(
        x, y, t, np.full((3, 3, 5), u0), np.full((3, 3, 5), v0), period=None, source="uniform"
    )


def test_random_orders_are_seeded_permutations():
    a = random_orders(6, 7, seed=3)
    assert a == random_orders(6, 7, seed=3)
    assert a != random_orders(6, 7, seed=4)
    assert all(sorted(o) == list(range(6)) for o in a)


def test_leg_in_still_water_is_distance_over_speed():
    est = LegEstimator(uniform(0.0), v_max=0.5, weights=(1.0, 0.0, 0.0))
    cost, dt = est.legs(np.array([[0.0, 0.0]]), np.array([[1.2, 0.5]]), 0.0)
    assert dt[0] == pytest.approx(1.3 / 0.5)
    assert cost[0] == pytest.approx(1.3 / 0.5)


def test_energy_weight_slows_the_vehicle_to_its_optimum():
    # per unit length (a1 + a3 g^2) / g is least at g = sqrt(a1 / a3) = 0.25 < v_max
    est = LegEstimator(uniform(0.0), v_max=0.5, weights=(1.0, 0.0, 16.0))
    cost, dt = est.legs(np.array([[0.0, 0.5]]), np.array([[1.0, 0.5]]), 0.0)
    assert dt[0] == pytest.approx(1.0 / 0.25)
    assert cost[0] == pytest.approx((1.0 + 16.0 * 0.25**2) * 4.0)


def test_current_helps_downstream_and_hurts_upstream():
    est = LegEstimator(uniform(0.3), v_max=0.5, weights=(1.0, 0.0, 0.0))
    a, b = np.array([[0.2, 0.5]]), np.array([[1.2, 0.5]])
    _, down = est.legs(a, b, 0.0)
    _, up = est.legs(b, a, 0.0)
    assert down[0] == pytest.approx(1.0 / 0.8)
    assert up[0] == pytest.approx(1.0 / 0.2)
    # crossing the current: the vehicle cancels it, sqrt(0.5^2 - 0.3^2) = 0.4 over ground
    _, across = est.legs(np.array([[1.0, 0.0]]), np.array([[1.0, 1.0]]), 0.0)
    assert across[0] == pytest.approx(1.0 / 0.4)


def test_exhaustive_search_returns_the_best_orders_by_the_estimate():
    flow = DoubleGyre()
    est = LegEstimator(flow, 0.7, weights=(1.0, 0.0, 1.0))
    rng = np.random.default_rng(1)
    wps = rng.uniform([0, 0], [2, 1], (5, 2))
    start, goal = np.array([0.1, 0.1]), np.array([1.9, 0.9])
    orders, cost, times = search_orders(est, start, wps, goal, k=3)
    perms = np.array(list(itertools.permutations(range(5))))
    all_cost, _ = est.orders(np.vstack([start, wps, goal]), perms)
    np.testing.assert_allclose(cost, np.sort(all_cost)[:3])
    assert len({tuple(o) for o in orders}) == 3
    assert times.shape == (3, 6)
    assert np.all(times > 0)


def test_local_search_for_many_waypoints_beats_nearest_neighbour_and_shuffles():
    flow = DoubleGyre()
    est = LegEstimator(flow, 0.7, weights=(1.0, 0.0, 1.0))
    rng = np.random.default_rng(2)
    wps = rng.uniform([0, 0], [2, 1], (10, 2))
    start, goal = np.array([0.1, 0.1]), np.array([1.9, 0.9])
    orders, cost, _ = search_orders(est, start, wps, goal, k=2, seed=0)
    assert all(sorted(o) == list(range(10)) for o in orders)
    assert cost[0] <= cost[1]
    shuffles, _ = est.orders(np.vstack([start, wps, goal]), np.array(random_orders(10, 50, 0)))
    assert cost[0] < shuffles.min()


@pytest.mark.slow
def test_search_no_worse_than_best_of_7_shuffles_on_9_of_10_sets():
    """The done-when comparison (also printed by bench/bench_planner.py), on a coarser flow."""
    from dcs_gcs.analysis import Reference
    from dcs_gcs.flow import sample
    from dcs_gcs.planner import candidate_orders, make_optimizer, select, solve_order
    from dcs_gcs.pod import POD
    from dcs_gcs.reconstruct import HarmonicModel
    from dcs_gcs.spec import MissionSpec

    flow = DoubleGyre(dt=0.1)
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    model = HarmonicModel().fit(pod, snaps, period=flow.period)
    ctx = Reference(flow, snaps, pod, model, 0.01 * model.velocity_rms_)
    spec = MissionSpec()
    spec.planner.method, spec.planner.c1 = "cs", 5
    opt = make_optimizer(spec, ctx, spec.planner.m)
    wins = 0
    for seed in range(10):
        waypoints = select(spec, ctx, seed=seed).points
        best = {"search": np.inf, "shuffle": np.inf}
        for order, source, legs in candidate_orders(spec, flow, waypoints, seed):
            res = solve_order(opt, spec, waypoints, order, legs)
            if res.success:
                best[source] = min(best[source], res.J)
        wins += best["search"] <= best["shuffle"] + 1e-9
    assert wins >= 9
