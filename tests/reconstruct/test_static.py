"""Static point-sensor reconstruction: least squares, the POD-prior variant, error maps."""

import numpy as np
import pytest

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import DoubleGyre, MultiGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import StaticReconstructor, error_maps, measure, relative_error
from dcs_gcs.sensing import select_waypoints


@pytest.fixture(scope="module")
def gyre():
    snaps = sample(DoubleGyre(nx=20, ny=10, dt=0.1))
    return snaps, POD(30).fit(snaps), snaps.matrix()


@pytest.fixture(scope="module")
def multi():
    snaps = sample(MultiGyre(nx=24, ny=12, dt=0.2))
    return snaps, POD(60).fit(snaps), snaps.matrix()


def test_lstsq_reproduces_the_sensing_score(gyre):
    snaps, pod, X = gyre
    for noise in (0.0, 0.005):
        sel = select_waypoints(snaps, 3, "qr", pod=pod, noise=noise, seed=3)
        rec = StaticReconstructor(modes=sel.modes).fit(pod, sel.indices)
        X_hat = rec.predict(measure(X, sel.indices, noise=noise, seed=3))
        assert relative_error(X, X_hat, pod.mean_) == pytest.approx(sel.error, rel=1e-9)


def test_lstsq_is_exact_in_the_span_of_the_modes(gyre):
    snaps, pod, _ = gyre
    rec = StaticReconstructor(modes=4).fit(pod, select_waypoints(snaps, 2, pod=pod).indices)
    truth = pod.inverse_transform(pod.coefficients_[:4, :7])
    y = truth[snaps.rows(rec.locations_)]
    np.testing.assert_allclose(rec.coefficients(y), pod.coefficients_[:4, :7], atol=1e-9)
    np.testing.assert_allclose(rec.predict(y[:, 0]), truth[:, 0], atol=1e-12)


def test_prior_beats_lstsq_under_noise(multi):
    snaps, pod, X = multi
    sigma = 0.02
    for method, gain in (("optimal", 1.0), ("random", 0.8)):
        locs = select_waypoints(snaps, 4, method, pod=pod, noise=sigma).indices
        y = measure(snaps, locs, noise=sigma, seed=1)
        ls = StaticReconstructor(modes=8).fit(pod, locs)
        prior = StaticReconstructor(method="prior", noise=sigma).fit(pod, locs)
        assert prior.r_ > 8  # the prior may use more modes than 2m ...
        err_ls = relative_error(X, ls.predict(y), pod.mean_)
        err_prior = relative_error(X, prior.predict(y), pod.mean_)
        assert err_prior < gain * err_ls  # ... and still does better, most on poor sets


def test_error_maps_are_grids_with_nan_off_the_valid_cells(tmp_path):
    x, y, t = np.linspace(0, 1, 6), np.linspace(0, 1, 4), np.linspace(0, 1, 5)
    u = np.sin(3 * t)[:, None, None] * np.cos(x)[None, None, :] * np.ones((5, 4, 6))
    v = np.cos(2 * t)[:, None, None] * np.sin(y)[None, :, None] * np.ones((5, 4, 6))
    u[:, 0, 0] = np.nan
    from dcs_gcs.flow import GriddedFlow

    snaps = sample(GriddedFlow(x, y, t, u, v))
    pod = POD(method="exact").fit(snaps)
    rec = StaticReconstructor().fit(pod, [3, 10])
    X = snaps.matrix()
    X_hat = rec.predict(measure(X, [3, 10]))
    eu, ev = error_maps(snaps, X_hat, X)
    assert eu.shape == ev.shape == (5, 4, 6)
    assert np.isnan(eu[:, 0, 0]).all() and np.isfinite(eu[:, 1:, :]).all()
    np.testing.assert_allclose(snaps.to_grid(X_hat)[0] - snaps.u, eu)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: StaticReconstructor(method="magic"), "unknown reconstruction method"),
        (lambda: StaticReconstructor(method="prior"), "needs a noise sigma"),
        (lambda: StaticReconstructor(noise=-1), "noise sigma must be"),
    ],
)
def test_bad_settings(make, message):
    with pytest.raises(DcsError, match=message):
        make()


def test_bad_fit_and_measurements(gyre):
    _, pod, _ = gyre
    with pytest.raises(DcsError, match=r"must be in 0\.\.199"):
        StaticReconstructor().fit(pod, [0, 200])
    with pytest.raises(DcsError, match="no sensor locations"):
        StaticReconstructor().fit(pod, [])
    with pytest.raises(DcsError, match=r"modes must be in 1\.\.30"):
        StaticReconstructor(modes=31).fit(pod, [1])
    rec = StaticReconstructor().fit(pod, [1, 2])
    with pytest.raises(DcsError, match="expected 4"):
        rec.predict(np.zeros((3, 5)))
    with pytest.raises(DcsError, match="NaN"):
        rec.predict(np.full(4, np.nan))
