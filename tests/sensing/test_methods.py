"""Each method's own behaviour: greedy + exchanges, block QR, literal CS, random sets."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import linprog

from dcs_gcs.pod import POD
from dcs_gcs.sensing import SensingProblem
from dcs_gcs.sensing.cs import FullBasis, l1_solution, select_cs
from dcs_gcs.sensing.optimal import exchange, greedy_logdet, select_optimal
from dcs_gcs.sensing.qr import select_qr
from dcs_gcs.sensing.random_sets import select_random


def test_exchanges_only_improve_the_greedy_start(multi):
    snaps, pod = multi
    problem = SensingProblem(snaps, 5, pod=pod)
    start = greedy_logdet(problem, 5)
    refined = exchange(problem, start)
    before, after = problem.search_errors(np.array([start, refined]))
    assert after < before
    # a local optimum: no single exchange improves it any further
    free = np.setdiff1d(np.arange(problem.n), refined)
    for j in range(5):
        assert problem.swap_errors(refined, j, free).min() >= after * (1 - 1e-9)


def test_greedy_first_pick_maximises_the_pair_volume(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 1, pod=pod)  # r = 2: a location's block is 2 x 2
    first = greedy_logdet(problem, 1)[0]
    n = problem.n
    dets = [abs(np.linalg.det(problem.Phi[[i, n + i]])) for i in range(n)]
    assert dets[first] == pytest.approx(max(dets))


def test_qr_blocks_make_square_systems_invertible(gyre):
    snaps, pod = gyre
    for m in (1, 2, 3, 4):
        problem = SensingProblem(snaps, m, pod=pod)
        locs, _ = select_qr(problem)
        sv = np.linalg.svd(problem.Phi[problem.rows(locs)], compute_uv=False)
        assert sv[-1] > 1e-3 * sv[0]
        assert problem.evaluate(locs)[0] < 2 * problem.pod_floor


def test_qr_restarts_a_sweep_once_the_modes_are_spanned(gyre):
    snaps, pod = gyre
    problem = SensingProblem(snaps, 7, pod=pod)  # r = 9 modes, 14 rows
    locs, _ = select_qr(problem)
    assert len(set(locs.tolist())) == 7
    assert problem.evaluate(locs)[0] < 1e-9


def test_full_basis_is_orthonormal_and_starts_with_the_modes():
    rng = np.random.default_rng(0)
    modes = np.linalg.qr(rng.standard_normal((40, 6)))[0]
    basis = FullBasis(modes).left_multiply(np.eye(40))
    np.testing.assert_allclose(basis.T @ basis, np.eye(40), atol=1e-12)
    np.testing.assert_allclose(basis[:, :6], modes, atol=1e-14)


def test_l1_solution_is_the_basis_pursuit_optimum():
    rng = np.random.default_rng(1)
    theta = rng.standard_normal((12, 40))
    truth = np.zeros(40)
    truth[[3, 17, 30]] = [1.5, -2.0, 0.7]
    s = l1_solution(theta, theta @ truth)
    np.testing.assert_allclose(s, truth, atol=1e-8)  # 3-sparse from 12 measurements
    y = rng.standard_normal(5)
    theta2 = rng.standard_normal((5, 20))
    s2 = l1_solution(theta2, y)
    np.testing.assert_allclose(theta2 @ s2, y, atol=1e-9)
    ref = linprog(np.ones(40), A_eq=np.hstack([theta2, -theta2]), b_eq=y, method="highs-ipm")
    assert np.abs(s2).sum() == pytest.approx(ref.fun, rel=1e-7)
    assert np.count_nonzero(np.abs(s2) > 1e-12) <= 5  # a vertex: at most m non-zeros


def test_cs_reads_the_support_as_locations(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 4, pod=pod)
    best, errors, fills = select_cs(problem, 6, np.random.default_rng(3))
    assert errors.shape == (6,) and best.shape == (4,) and fills >= 0
    assert problem.search_errors(best[None])[0] == pytest.approx(errors.min())


def test_random_sets_are_distinct_allowed_and_best_is_kept(small_gyre):
    snaps, pod = small_gyre
    keep_out = np.zeros(snaps.n_locations, dtype=bool)
    keep_out[: snaps.n_locations // 2] = True
    problem = SensingProblem(snaps, 3, pod=pod, keep_out=keep_out)
    best, errors = select_random(problem, 10, np.random.default_rng(0))
    assert len(set(best.tolist())) == 3 and problem.allowed[best].all()
    assert problem.search_errors(best[None])[0] == pytest.approx(errors.min())


@pytest.mark.parametrize("m", [1, 2, 4, 5, 8])
def test_optimal_choice_does_not_follow_rounding(gyre, m):
    """The double gyre is symmetric: mirrored sets tie, and a perturbation at rounding level
    (what another BLAS thread count does to the POD) must not pick the other one."""
    snaps, pod = gyre
    rng = np.random.default_rng(m)
    scale = 1e-13 * np.abs(snaps.u).max()
    nudged = replace(
        snaps,
        u=snaps.u + scale * rng.standard_normal(snaps.u.shape),
        v=snaps.v + scale * rng.standard_normal(snaps.v.shape),
    )
    here = select_optimal(SensingProblem(snaps, m, pod=pod))[0]
    there = select_optimal(SensingProblem(nudged, m, pod=POD(40).fit(nudged.matrix())))[0]
    assert sorted(here) == sorted(there)


def test_restarts_improve_the_local_optimum_and_repeat(multi):
    snaps, pod = multi
    problem = SensingProblem(snaps, 4, pod=pod)
    single, errs0 = select_optimal(problem, restarts=0)
    assert errs0.size == 1
    best, errs = select_optimal(problem)
    e_single, e_best = problem.search_errors(np.array([single, best]))
    assert e_best <= e_single and errs.size > 1
    assert e_best == pytest.approx(errs.min(), rel=1e-12)
    # a budget in work, not seconds: the same set every time
    again, _ = select_optimal(SensingProblem(snaps, 4, pod=pod))
    assert sorted(again) == sorted(best)
    # a tight budget stops early
    _, few = select_optimal(problem, budget=1)
    assert few.size < errs.size


@pytest.mark.parametrize("m", [4, 5])
def test_restarts_on_a_grid_barely_larger_than_m(m):
    """Six locations for five waypoints: a restart moves what it can (one location, not
    m // 2 of them; the fuzz target's 2 x 3 grid raised ValueError in numpy's choice)."""
    from dcs_gcs.flow import GriddedFlow, sample

    rng = np.random.default_rng(0)
    u, v = rng.standard_normal((2, 8, 2, 3))
    snaps = sample(GriddedFlow(np.arange(3.0), np.arange(2.0), np.arange(8.0), u, v))
    problem = SensingProblem(snaps, m, pod=POD(6).fit(snaps.matrix()), noise=0.01)
    best, errors = select_optimal(problem)
    assert len(set(best.tolist())) == m and errors.size >= 1


def test_qr_is_guarded_by_the_greedy_set(multi):
    snaps, pod = multi
    for m in (2, 3, 4):
        problem = SensingProblem(snaps, m, pod=pod)
        locs, errs = select_qr(problem)
        greedy = greedy_logdet(problem, m)
        got = problem.search_errors(locs[None])[0]
        assert got == pytest.approx(errs.min(), rel=1e-12)
        assert got <= problem.search_errors(greedy[None])[0] * (1 + 1e-6)
