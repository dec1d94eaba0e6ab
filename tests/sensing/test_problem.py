"""The sensing problem: mode count, POD floor, search criterion vs exact scoring."""

import numpy as np
import pytest

from dcs_gcs.sensing import SensingProblem
from dcs_gcs.sensing.problem import RESOLVED


def test_default_modes_are_2m_capped_by_resolved_modes_and_noise(gyre):
    snaps, pod = gyre
    assert SensingProblem(snaps, 3, pod=pod).r == 6
    s = pod.singular_values_
    resolved = int(np.sum(s > RESOLVED * s[0]))
    assert SensingProblem(snaps, 7, pod=pod).r == resolved == 8 < pod.rank  # mode 9: rounding
    noisy = SensingProblem(snaps, 4, pod=pod, noise=0.01)
    s2 = pod.singular_values_**2
    threshold = snaps.n_snapshots * 0.01**2 * snaps.n_locations / 4
    assert noisy.r == int(np.sum(s2 > threshold)) == 2


def test_floor_is_the_truncation_error(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 2, pod=pod)
    assert problem.pod_floor == pytest.approx(pod.truncation_error(4))


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_search_criterion_is_the_exact_expected_error(multi, noise):
    snaps, pod = multi
    problem = SensingProblem(snaps, 4, pod=pod, noise=noise)
    rng = np.random.default_rng(2)
    sets = np.array([rng.choice(problem.n, 4, replace=False) for _ in range(6)])
    search = problem.search_errors(sets)
    exact = np.array([problem.evaluate(s)[1] for s in sets])
    # only the energy beyond the 60 basis modes at the measured rows is left out
    np.testing.assert_allclose(search, exact, rtol=2e-3)


def test_evaluate_noise_draw_is_seeded(small_gyre):
    snaps, pod = small_gyre
    a = SensingProblem(snaps, 2, pod=pod, noise=0.01, seed=1).evaluate([3, 50])
    b = SensingProblem(snaps, 2, pod=pod, noise=0.01, seed=1).evaluate([3, 50])
    c = SensingProblem(snaps, 2, pod=pod, noise=0.01, seed=2).evaluate([3, 50])
    assert a == b and a[0] != c[0] and a[1] == c[1]


def test_blind_sets_score_as_missing_modes(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 1, pod=pod)
    corner = int(np.flatnonzero((snaps.points == [0.0, 0.0]).all(axis=1))[0])  # u = v = 0
    error, _ = problem.evaluate([corner])
    assert error == pytest.approx(1.0)  # nothing observed: the mean is all it has
    assert problem.search_errors([[corner]])[0] == pytest.approx(1.0)
