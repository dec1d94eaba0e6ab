"""What every temporal model shares: the residual, E (floor included) and its derivatives."""

import casadi as ca
import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, MultiGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import fit_temporal_model
from dcs_gcs.reconstruct.expected_error import ExpectedError, trapezoid_matrix
from dcs_gcs.reconstruct.temporal import trapezoid_weights


@pytest.fixture(scope="module")
def gyre():
    flow = DoubleGyre(dt=0.05)
    snaps = sample(flow)
    pod = POD(12).fit(snaps)
    return flow, snaps, fit_temporal_model(pod, snaps, period=flow.period)


@pytest.fixture(scope="module")
def multi():
    """A flow the model cannot hold exactly: a floor and a residual that matter."""
    flow = MultiGyre(nx=30, ny=15, t_end=30.0, dt=0.2)
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    return flow, snaps, fit_temporal_model(pod, snaps, modes=6, max_frequencies=6)


def _path(n=60, duration=6.0):
    t = np.linspace(0.0, duration, n)
    return t, 0.1 + 1.8 * t / duration, 0.5 + 0.35 * np.sin(2 * np.pi * t / duration * 1.5)


def test_residual_is_measured_on_the_reference(multi):
    _, snaps, model = multi
    X = snaps.matrix()
    fit = model.field(model.theta_best_, snaps.t)
    rho = X - fit
    measured = model.residual_variance_
    np.testing.assert_allclose(measured, np.mean(rho**2, axis=1), rtol=1e-9, atol=1e-30)
    assert np.all(model.subgrid_variance_ >= 0) and 0 < model.subgrid_share_ <= 1
    assert model.residual_time_ > 0
    # the part beyond the modes is orthogonal to them: summed over the grid, part of the whole
    assert np.sum(model.truncation_variance_) <= np.sum(model.residual_variance_) * (1 + 1e-9)
    # the floor is the residual's share of the fluctuation
    assert model.floor_**2 == pytest.approx(np.sum(measured) / model.fluctuation_energy_, rel=1e-9)
    # interpolated variance at the grid equals the grid's
    n = snaps.n_locations
    pts = snaps.points[::17]
    idx = np.arange(n)[::17]
    got = model.residual_at(pts[:, 0], pts[:, 1])
    grid = model.residual_variance_ + model.subgrid_share_ * model.subgrid_variance_
    np.testing.assert_allclose(got, grid[np.r_[idx, n + idx]], atol=1e-12)


def test_effective_noise_counts_the_residual_once_per_correlation_time(multi):
    _, _, model = multi
    x, y = np.array([0.5, 1.3]), np.array([0.4, 0.7])
    s2 = model.residual_at(x, y)
    sigma = 0.01
    dense = model.sample_variance(x, y, sigma, dt=1e-3)
    sparse = model.sample_variance(x, y, sigma, dt=10 * model.residual_time_)
    np.testing.assert_allclose(sparse, sigma**2 + s2)
    np.testing.assert_allclose(dense, sigma**2 + s2 * 2 * model.residual_time_ / 1e-3)


def test_expected_error_behaves(gyre):
    _, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = _path(60)
    e = model.expected_error(t, x, y, sigma)
    # an integral along the path: independent of the node count
    assert model.expected_error(*_path(240), sigma) == pytest.approx(e, rel=0.02)
    # more information, less error
    assert model.expected_error(*_path(120, duration=12.0), sigma) < e
    # less noise: the estimation part shrinks, down to what the model's residual leaves; the
    # floor stays
    levels = (sigma, sigma / 10, sigma / 1000)
    parts = [model.expected_error_parts(t, x, y, s)["record"] for s in levels]
    assert parts[0]["floor"] == parts[2]["floor"] == pytest.approx(model.floor_)
    assert parts[0]["estimation"] > parts[1]["estimation"] > parts[2]["estimation"] > 0
    assert model.expected_error(t, x, y, sigma / 10) >= model.floor_
    # no information: the prior alone, of order one
    prior = model.expected_error(t[:1], x[:1], y[:1], sigma)
    assert 0.5 < prior < 3


def test_window_and_record_are_both_stated(multi):
    _, _, model = multi
    sigma = 0.01 * model.velocity_rms_
    t, x, y = _path(60, duration=6.0)
    parts = model.expected_error_parts(t, x, y, sigma)
    assert parts["record"]["span"] == list(model.record_)
    assert parts["window"]["span"] == [0.0, 6.0]
    for part in parts.values():
        assert part["total"] == pytest.approx(np.hypot(part["floor"], part["estimation"]))
    # within the sampled window the best theta fits at least as well as the record's
    inside = (model.times_ >= 0) & (model.times_ <= 6)
    restricted = np.sqrt(
        np.mean(model.floor_over_time_[inside] ** 2)
        * model.fluctuation_energy_
        / np.mean(model.fluctuation_over_time_[inside])
    )
    assert parts["window"]["floor"] <= restricted * (1 + 1e-9)


def test_casadi_expression_matches_numpy_and_finite_differences(multi):
    _, _, model = multi
    sigma = 0.01 * model.velocity_rms_
    N = 30
    t, x, y = _path(N)
    z = ca.MX.sym("z", 3 * N)
    e = model.expected_error_expr(z[:N], z[N : 2 * N], z[2 * N :], sigma)
    f = ca.Function("E", [z], [e, ca.gradient(e, z)])
    z0 = np.r_[t, x, y]
    val, grad = f(z0)
    assert float(val) == pytest.approx(model.expected_error(t, x, y, sigma), rel=1e-10)
    grad = np.asarray(grad).ravel()
    h = 1e-6
    fd = np.empty_like(z0)
    for i in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[i] += h
        zm[i] -= h
        ep = model.expected_error(zp[:N], zp[N : 2 * N], zp[2 * N :], sigma)
        em = model.expected_error(zm[:N], zm[N : 2 * N], zm[2 * N :], sigma)
        fd[i] = (ep - em) / (2 * h)
    assert np.max(np.abs(fd - grad)) < 1e-5 * np.max(np.abs(grad))


def test_fast_derivatives_equal_automatic_differentiation(multi):
    _, _, model = multi
    sigma = 0.01 * model.velocity_rms_
    N = 25
    t, x, y = _path(N)
    x[3] = 2.2  # outside the domain: the clamp's derivatives
    z = ca.MX.sym("z", 3 * N)
    out = {}
    for fast in (False, True):
        model.fast_derivatives = fast
        try:
            e = model.expected_error_expr(z[:N], z[N : 2 * N], z[2 * N :], sigma)
            h, g = ca.hessian(e, z)
            out[fast] = [np.asarray(v) for v in ca.Function("H", [z], [e, g, h])(np.r_[t, x, y])]
        finally:
            model.fast_derivatives = True
    for ref, got in zip(out[False], out[True], strict=True):
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-11 * np.abs(ref).max())


def test_expected_error_evaluator_caches_and_trapezoid():
    T = trapezoid_matrix(4)
    t = np.array([0.0, 1.0, 3.0, 3.5])
    np.testing.assert_allclose(T @ t, trapezoid_weights(t))


def test_evaluator_is_the_numpy_value(gyre):
    _, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = _path(20)
    ev = ExpectedError(model, 20, sigma, 0.01)
    E, g, H = ev(np.r_[t, x, y])
    assert model.expected_error(t, x, y, sigma) == pytest.approx(E, rel=1e-12)
    assert g.shape == (60,) and H.shape == (60, 60)
    assert ev(np.r_[t, x, y])[0] is E  # the same point: kept, not recomputed


def test_casadi_with_weights_and_lists(gyre):
    _, _, model = gyre
    sigma = 0.02 * model.velocity_rms_
    t, x, y = _path(20)
    w = trapezoid_weights(t) * 1.5
    xs = [ca.MX.sym(f"x{i}") for i in range(t.size)]
    e = model.expected_error_expr(t, xs, y, sigma, weights=w, sample_dt=0.1)
    val = ca.Function("E", [ca.vertcat(*xs)], [e])(x)
    ref = model.expected_error(t, x, y, sigma, weights=w, sample_dt=0.1)
    assert float(val) == pytest.approx(ref, rel=1e-10)
