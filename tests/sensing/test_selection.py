"""The selection interface and the issue's accuracy criteria."""

import json

import numpy as np
import pytest

from dcs_gcs.errors import DcsError
from dcs_gcs.pod import POD
from dcs_gcs.sensing import METHODS, Selection, WaypointSelector, select_waypoints


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_default_within_1_3_of_floor_on_double_gyre(gyre, m):
    snaps, pod = gyre
    sel = select_waypoints(snaps, m, pod=pod)
    assert sel.method == "optimal"
    assert sel.modes == 2 * m
    assert sel.pod_floor <= sel.error <= 1.3 * sel.pod_floor


@pytest.mark.parametrize("m", [5, 8])
def test_default_at_rounding_level_beyond_four(gyre, m):
    snaps, pod = gyre
    sel = select_waypoints(snaps, m, pod=pod)
    assert sel.modes == 8 < min(pod.rank, 2 * m)  # capped by the resolved modes
    assert sel.error <= 1e-9


def test_default_beats_best_of_20_random_on_multi_gyre(multi):
    snaps, pod = multi
    for m in (2, 4, 6):
        best = select_waypoints(snaps, m, pod=pod)
        rand = select_waypoints(snaps, m, "random", pod=pod, trials=20)
        assert best.error < rand.error
        assert rand.error == pytest.approx(rand.trial_errors.min(), rel=1e-6)


def test_default_most_accurate_with_noise(gyre):
    """With sigma = 0.01 the default has the lowest expected error (what a method controls);
    one noise draw moves each realised error by about 1 % (sqrt(1/T) of the noise part), more
    than the 0.3-0.5 % that separate optimal from qr here, so the draw is checked to that band."""
    snaps, pod = gyre
    for m in (4, 6, 8):
        sels = {
            method: select_waypoints(snaps, m, method, pod=pod, noise=0.01) for method in METHODS
        }
        expected = {method: sel.expected_error for method, sel in sels.items()}
        assert min(expected, key=expected.get) == "optimal", expected
        others = min(sel.error for method, sel in sels.items() if method != "optimal")
        assert sels["optimal"].error <= 1.02 * others
        # well ahead of the random sets in what it controls (one draw moves cs's by luck)
        assert expected["optimal"] < 0.95 * min(expected["cs"], expected["random"])


def test_every_method_reports_honestly(small_gyre):
    snaps, pod = small_gyre
    for method in METHODS:
        sel = select_waypoints(snaps, 3, method, pod=pod, trials=5, seed=1)
        assert isinstance(sel, Selection)
        assert sel.indices.shape == (3,) and len(set(sel.indices.tolist())) == 3
        np.testing.assert_array_equal(sel.points, snaps.points[sel.indices])
        assert sel.error >= sel.pod_floor * (1 - 1e-9)
        assert sel.error == pytest.approx(sel.expected_error)
        if method in ("cs", "random"):
            assert sel.trials == 5 and sel.trial_errors.shape == (5,)
        elif method == "optimal":  # the local optima of the greedy start and each restart
            assert sel.trials == sel.trial_errors.size >= 2
            assert sel.trial_errors.min() == pytest.approx(sel.expected_error, rel=1e-6)
        else:  # qr: the pivoted set and its guard, the greedy log-det set
            assert sel.trials == sel.trial_errors.size == 2
            assert sel.trial_errors.min() == pytest.approx(sel.expected_error, rel=1e-6)
        cert = sel.certificate
        assert cert is not None and cert.modes == sel.modes
        assert cert.bound >= cert.logdet - 1e-6 * abs(cert.bound) and 0 < cert.efficiency <= 1
        json.dumps(sel.to_dict())


def test_error_matches_a_full_field_reconstruction(small_gyre):
    snaps, pod = small_gyre
    sel = select_waypoints(snaps, 2, "random", pod=pod, trials=3, noise=0.002, seed=4)
    X = snaps.matrix()
    n = snaps.n_locations
    rows = np.concatenate([sel.indices, n + sel.indices])
    Phi = pod.modes_[:, : sel.modes]
    rng = np.random.default_rng([4, 0x5E115])
    y = X[rows] + 0.002 * rng.standard_normal((rows.size, X.shape[1]))
    A = np.linalg.pinv(Phi[rows], rcond=1e-6) @ (y - pod.mean_[rows, None])
    Xhat = pod.mean_[:, None] + Phi @ A
    Xc = X - pod.mean_[:, None]
    assert sel.error == pytest.approx(np.linalg.norm(Xhat - X) / np.linalg.norm(Xc), rel=1e-9)


def test_seeded_and_reproducible(small_gyre):
    snaps, pod = small_gyre
    a = select_waypoints(snaps, 3, "cs", pod=pod, trials=4, seed=7, noise=0.01)
    b = select_waypoints(snaps, 3, "cs", pod=pod, trials=4, seed=7, noise=0.01)
    c = select_waypoints(snaps, 3, "random", pod=pod, trials=4, seed=8)
    d = select_waypoints(snaps, 3, "random", pod=pod, trials=4, seed=9)
    np.testing.assert_array_equal(a.indices, b.indices)
    assert a.error == b.error
    assert not np.array_equal(c.trial_errors, d.trial_errors)


def test_keep_out_rectangles_and_boolean_mask(small_gyre):
    snaps, pod = small_gyre
    box = [0.0, 1.0, 0.0, 1.0]  # the western gyre
    for method in METHODS:
        sel = select_waypoints(snaps, 3, method, pod=pod, trials=3, mask=[box])
        assert (sel.points[:, 0] > 1.0).all(), method
        assert sel.n_candidates == int((snaps.points[:, 0] > 1.0).sum())
    banned = select_waypoints(snaps, 3, pod=pod).indices
    mask = np.zeros(snaps.n_locations, dtype=bool)
    mask[banned] = True
    assert not set(select_waypoints(snaps, 3, pod=pod, mask=mask).indices) & set(banned)


def test_explicit_modes_and_noise_cap(gyre):
    snaps, pod = gyre
    assert select_waypoints(snaps, 2, "qr", pod=pod, modes=3).modes == 3
    # sigma = 0.01 leaves only the two leading modes above the noise for m = 4
    assert select_waypoints(snaps, 4, "qr", pod=pod, noise=0.01).modes == 2


def test_fits_its_own_pod_when_none_given_and_takes_an_exact_one(small_gyre):
    snaps, pod = small_gyre
    own = select_waypoints(snaps, 2, "qr")
    given = select_waypoints(snaps, 2, "qr", pod=pod)
    assert own.error == pytest.approx(given.error, rel=1e-6)
    exact = POD(method="exact").fit(snaps)  # every mode kept: the search uses a basis of them
    for method in METHODS:
        sel = select_waypoints(snaps, 3, method, pod=exact, trials=3)
        assert sel.pod_floor == pytest.approx(exact.truncation_error(6))
        assert sel.error >= sel.pod_floor


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"m": 0}, "m must be an integer >= 1"),
        ({"m": 2.5}, "m must be an integer >= 1"),
        ({"m": 10_000}, "only 200 candidate locations"),
        ({"m": 2, "method": "magic"}, "unknown selection method 'magic'"),
        ({"m": 2, "trials": 0}, "trials must be an integer >= 1"),
        ({"m": 2, "noise": -1.0}, "noise sigma must be"),
        ({"m": 2, "modes": 0}, "modes must be an integer >= 1"),
        ({"m": 2, "modes": 500}, "500 modes requested"),
        ({"m": 2, "mask": [[0, 3, 0, 2]]}, "only 0 candidate locations outside the keep-out"),
        ({"m": 2, "mask": [[1, 0, 0, 1]]}, "keep-out rectangle 0"),
        ({"m": 2, "mask": np.zeros(5, dtype=bool)}, "keep-out mask has shape"),
    ],
)
def test_bad_arguments_name_the_problem(small_gyre, kwargs, message):
    snaps, pod = small_gyre
    with pytest.raises(DcsError, match=message):
        select_waypoints(snaps, pod=pod, **kwargs)


def test_rejects_a_pod_of_other_snapshots(small_gyre, multi):
    snaps, _ = small_gyre
    other = multi[1]
    with pytest.raises(DcsError, match="does not match"):
        select_waypoints(snaps, 2, pod=other)


def test_estimator_keeps_its_problem(small_gyre):
    snaps, pod = small_gyre
    est = WaypointSelector(3, "qr").fit(snaps, pod=pod)
    assert est.problem_.r == est.selection_.modes == 6
    calls = []
    select_waypoints(snaps, 3, "cs", pod=pod, trials=3, progress=lambda *a: calls.append(a))
    assert calls and calls[-1][0] == calls[-1][1]


def test_methods_come_from_the_registry(small_gyre, monkeypatch):
    """The selector calls the registered function of its method (no list of names of its
    own), and a mission file may name exactly the registered methods."""
    from dcs_gcs import spec
    from dcs_gcs.sensing import selection

    assert spec.METHODS == METHODS == tuple(selection.REGISTRY)
    snaps, pod = small_gyre
    calls = []

    def corner(problem, trials, rng, progress):
        calls.append(trials)
        return selection.Choice(np.flatnonzero(problem.allowed)[:2])

    monkeypatch.setitem(selection.REGISTRY, "corner", selection.Method(corner, randomised=True))
    selector = WaypointSelector(2, "corner", trials=4).fit(snaps, pod=pod)
    sel = selector.selection_
    assert calls == [4] and sel.indices.tolist() == [0, 1] and sel.trials == 4
    assert (sel.error, sel.expected_error) == selector.problem_.evaluate(np.array([0, 1]))
