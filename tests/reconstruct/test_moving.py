"""Reconstruction from moving samples: batch LS, Kalman filter, reports, bad input."""

import json
from dataclasses import dataclass

import numpy as np
import pytest

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import DoubleGyre, GriddedFlow, MultiGyre, QuasiPeriodicFlow, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import fit_temporal_model
from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import (
    KalmanReconstructor,
    SampleError,
    reconstruct_batch,
)


@pytest.fixture(scope="module")
def gyre():
    flow = DoubleGyre(dt=0.05)  # reference: two whole periods
    snaps = sample(flow)
    pod = POD(12).fit(snaps)
    return flow, snaps, pod, HarmonicModel().fit(pod, snaps, period=flow.period)


def lawnmower(duration=6.0, dt=0.01):
    """A path sweeping the double-gyre domain in ``duration`` flow-time units."""
    t = np.arange(0.0, duration + 1e-9, dt)
    s = t / duration
    return t, 0.1 + 1.8 * s, 0.5 + 0.38 * np.sin(2 * np.pi * 2.5 * s)


def measure(flow, t, x, y, sigma, seed=0):
    rng = np.random.default_rng(seed)
    u, v = flow.velocity(x, y, t)
    return u + sigma * rng.standard_normal(t.size), v + sigma * rng.standard_normal(t.size)


@pytest.mark.parametrize("dt", [0.01, 0.1])
def test_one_percent_noise_within_twice_the_floor(gyre, dt):
    flow, snaps, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, dt)
    u, v = measure(flow, t, x, y, sigma, seed=int(dt * 100))
    batch = reconstruct_batch(model, t, x, y, u, v, sigma=sigma).report(snaps)
    kalman = KalmanReconstructor(model, sigma).update(t, x, y, u, v).estimate.report(snaps)
    for rep in (batch, kalman):
        assert rep.predicted is not None and rep.window["span"] == [0.0, pytest.approx(6.0)]
        assert rep.times.size == snaps.t.size  # over the whole reference (two periods)
        assert rep.floor == pytest.approx(model.floor_, rel=1e-9)
        assert rep.floor <= rep.error <= 2 * rep.floor, rep.summary()
    assert batch.samples == t.size


def test_noiseless_double_gyre_below_1e3(gyre):
    flow, snaps, pod, _ = gyre
    model = HarmonicModel(target_floor=3e-4).fit(pod, snaps, period=flow.period)
    t, x, y = lawnmower(6.0, 0.02)
    u, v = flow.velocity(x, y, t)
    rep = reconstruct_batch(model, t, x, y, u, v).report(snaps)
    assert rep.floor <= rep.error < min(1e-3, 2 * rep.floor)


def test_kalman_equals_ridge_batch_and_approaches_ls(gyre):
    flow, _, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.02)
    u, v = measure(flow, t, x, y, sigma, seed=3)
    kf = KalmanReconstructor(model, sigma, process_noise=0.0)
    for i in range(t.size):  # one sample at a time, as live
        kf.update(t[i], x[i], y[i], u[i], v[i])
    ridge = reconstruct_batch(model, t, x, y, u, v, sigma=sigma, ridge=True)
    est = kf.estimate
    scale = np.linalg.norm(ridge.theta)
    assert np.linalg.norm(est.theta - ridge.theta) < 1e-8 * scale
    assert np.allclose(est.covariance, ridge.covariance, rtol=1e-6, atol=1e-12)
    # the prior's pull vanishes as samples accumulate: closer to plain LS with more data
    ls = reconstruct_batch(model, t, x, y, u, v, sigma=sigma)
    half = KalmanReconstructor(model, sigma, process_noise=0.0)
    half.update(t[::4], x[::4], y[::4], u[::4], v[::4])
    ls_half = reconstruct_batch(model, t[::4], x[::4], y[::4], u[::4], v[::4], sigma=sigma)
    gap_full = np.linalg.norm(est.theta - ls.theta)
    gap_half = np.linalg.norm(half.estimate.theta - ls_half.theta)
    assert gap_full < gap_half and gap_full < 1e-3 * scale


def test_predicted_error_matches_E_and_the_noise_effect(gyre):
    flow, snaps, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.01)
    est_part = model.expected_error_parts(t, x, y, sigma, sample_dt=0.01)["record"]["estimation"]
    clean_kf = KalmanReconstructor(model, sigma, process_noise=0.0)
    est = clean_kf.update(t, x, y, *measure(flow, t, x, y, 0.0)).estimate
    predicted = est.predicted_error(np.linspace(0, 10, 400, endpoint=False))
    # E's estimation part is the covariance's error averaged over the record
    assert np.sqrt(np.mean(predicted**2)) == pytest.approx(est_part, rel=0.02)
    # the actual noise-driven error, over several noise draws, is of the size E predicts
    clean = est.theta
    noise_err = []
    for seed in range(8):
        noisy = KalmanReconstructor(model, sigma, process_noise=0.0).update(
            t, x, y, *measure(flow, t, x, y, sigma, seed)
        )
        d = model.field(noisy.theta, snaps.t) - model.field(clean, snaps.t)
        noise_err.append(np.mean(np.sum(d**2, axis=0)) / model.fluctuation_energy_)
    assert np.sqrt(np.mean(noise_err)) < est_part


def test_report_predicts_its_own_error_floor_and_bias_included():
    flow = QuasiPeriodicFlow(nx=30, ny=15, t_end=30.0, dt=0.1)  # coarse: sub-grid error
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    model = fit_temporal_model(pod, snaps)
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.01)
    keep = model.contains(x, y)
    t, x, y = t[keep], x[keep], y[keep]
    u, v = measure(flow, t, x, y, sigma, seed=2)
    rep = reconstruct_batch(model, t, x, y, u, v, sigma=sigma, ridge=True).report(snaps)
    assert rep.error / 1.5 <= rep.predicted <= 1.5 * rep.error, rep.summary()
    w = rep.window
    assert w["span"] == [pytest.approx(t[0]), pytest.approx(t[-1])]
    assert w["error"] / 1.5 <= w["predicted"] <= 1.5 * w["error"]
    assert rep.floor <= rep.predicted
    # E of the plan is of the same size; on this coarse grid it counts the error between grid
    # points for longer than the path takes to cross a cell: cautious by up to 2x
    E = model.expected_error(t, x, y, sigma)
    assert rep.error / 1.5 <= E <= 2 * rep.error
    assert model.subgrid_variance_.max() > 0
    assert "predicted" in rep.describe() and "sampled window" in rep.describe()


def test_samples_outside_the_record_are_warned(gyre):
    flow, snaps, _, model = gyre
    t, x, y = lawnmower(6.0, 0.1)
    t = t + 17.0  # the reference ends at 20
    rep = reconstruct_batch(model, t, x, y, *measure(flow, t, x, y, 0.0), sigma=0.01).report(snaps)
    codes = [w.code for w in rep.warnings]
    assert "outside-record" in codes
    w = next(w for w in rep.warnings if w.code == "outside-record")
    assert 0 < w.data["outside"] < t.size and "extrapolates" in w.message
    json.dumps(rep.summary())


def test_kalman_ar_state_follows_what_no_frequency_explains():
    flow = MultiGyre(nx=30, ny=15, t_end=30.0, dt=0.2)
    snaps = sample(flow)
    model = fit_temporal_model(POD(16).fit(snaps), snaps, modes=4, max_frequencies=3)
    assert np.all(model.coefficient_residual_ > 0) and np.all(model.coefficient_time_ > 0)
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.05)
    u, v = measure(flow, t, x, y, sigma, seed=4)
    ar = KalmanReconstructor(model, sigma).update(t, x, y, u, v).estimate
    plain = KalmanReconstructor(model, sigma, process_noise=0.0).update(t, x, y, u, v).estimate
    assert ar.state is not None and ar.state_time == pytest.approx(6.0)
    assert plain.state is None
    # near the last samples the AR state helps; far from them it has faded to nothing
    X = snaps.matrix()
    k = int(np.argmin(np.abs(snaps.t - 6.0)))

    def err_at(est, i):
        return np.linalg.norm(est.field(snaps.t[i])[:, 0] - X[:, i])

    assert err_at(ar, k) < err_at(plain, k)
    far = int(np.argmin(np.abs(snaps.t - 28.0)))
    fade = np.exp(-22.0 / model.coefficient_time_.max())
    left = ar.coefficients(snaps.t[far]) - model.coefficients(ar.theta, snaps.t[far])
    assert np.abs(left).max() <= fade * np.abs(ar.state).max() + 1e-15


def test_kalman_process_noise_forgets(gyre):
    flow, snaps, _, model = gyre
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.05)
    u, v = measure(flow, t, x, y, sigma, seed=5)
    still = KalmanReconstructor(model, sigma).update(t, x, y, u, v).estimate
    drift = KalmanReconstructor(model, sigma, process_noise=1e-3).update(t, x, y, u, v).estimate
    assert np.trace(drift.covariance) > np.trace(still.covariance)
    rep = drift.report(snaps)
    assert np.isfinite(rep.error) and rep.error < 5 * rep.floor


@dataclass(frozen=True)
class QuasiPeriodicGyre(DoubleGyre):
    """A double gyre whose oscillation mixes two incommensurate frequencies."""

    @property
    def period(self):
        return None

    def velocity(self, x, y, t, xp=np):
        s = np.sin(self.omega * t) + 0.8 * np.sin(np.sqrt(2) * 1.7 * self.omega * t)
        a, b = self.epsilon * s, 1 - 2 * self.epsilon * s
        f, dfdx = a * x * x + b * x, 2 * a * x + b
        u = -np.pi * self.A * np.sin(np.pi * f) * np.cos(np.pi * y)
        v = np.pi * self.A * np.cos(np.pi * f) * np.sin(np.pi * y) * dfdx
        return u, v


def test_single_period_model_of_a_quasi_periodic_flow_warns():
    flow = QuasiPeriodicGyre(dt=0.05)
    snaps = sample(flow)
    pod = POD(12).fit(snaps)
    model = HarmonicModel().fit(pod, snaps, period=flow.period)
    assert model.period_estimated_
    assert model.floor_ > 0.05  # a single-frequency model cannot hold this flow
    sigma = 0.01 * model.velocity_rms_
    t, x, y = lawnmower(6.0, 0.02)
    u, v = measure(flow, t, x, y, sigma)
    for est in (
        reconstruct_batch(model, t, x, y, u, v, sigma=sigma, ridge=True),
        KalmanReconstructor(model, sigma, process_noise=1e-2).update(t, x, y, u, v).estimate,
    ):
        rep = est.report(snaps)
        assert np.all(np.isfinite(rep.error_over_time))
        assert rep.error > rep.floor and rep.ratio > 1
        # the prediction is honest: floor and bias included, of the size of the error
        assert rep.predicted >= rep.floor and rep.predicted > 0.5 * rep.error
        assert "floor-dominates" in [w.code for w in rep.warnings]


def test_fields_grids_and_report_shapes(gyre):
    flow, snaps, _, model = gyre
    t, x, y = lawnmower(6.0, 0.1)
    est = reconstruct_batch(model, t, x, y, *measure(flow, t, x, y, 0.0))
    assert est.coefficients([0.0, 1.0]).shape == (model.r_, 2)
    assert est.field([0.0, 1.0]).shape == (2 * snaps.n_locations, 2)
    u, v = est.grids(2.0)
    assert u.shape == v.shape == (1, *snaps.shape)
    rep = est.report(snaps)
    assert rep.error_map.shape == snaps.shape
    assert rep.error_over_time.shape == rep.floor_over_time.shape == snaps.t.shape
    assert np.sqrt(np.mean(rep.error_over_time**2)) == pytest.approx(rep.error)
    assert rep.sample_span == (0.0, pytest.approx(6.0))
    assert json.loads(json.dumps(rep.summary()))["samples"] == t.size


def test_bad_samples(gyre):
    flow, _, _, model = gyre
    t, x, y = lawnmower(2.0, 0.1)
    u, v = measure(flow, t, x, y, 0.0)
    with pytest.raises(SampleError, match="differ in length"):
        reconstruct_batch(model, t, x[:-1], y, u, v)
    with pytest.raises(SampleError, match="no samples"):
        reconstruct_batch(model, [], [], [], [], [])
    assert issubclass(SampleError, DcsError)
    u2, x2 = u.copy(), x.copy()
    u2[3] = np.nan
    x2[5] = 2.5  # east of the domain
    est = reconstruct_batch(model, t, x2, y, u2, v)
    assert est.dropped == {"non_finite": 1, "outside": 1} and est.samples == t.size - 2
    with pytest.raises(SampleError, match="sample 3 has a non-finite u"):
        reconstruct_batch(model, t, x2, y, u2, v, on_bad="raise")
    with pytest.raises(SampleError, match=r"sample 5 at \(2.5, .*outside the domain"):
        reconstruct_batch(model, t, x2, y, u, v, on_bad="raise")
    with pytest.raises(SampleError, match="no usable samples: all 21 dropped"):
        reconstruct_batch(model, t, x + 5, y, u, v)
    with pytest.raises(ValueError, match="sigma"):
        reconstruct_batch(model, t, x, y, u, v, ridge=True)
    kf = KalmanReconstructor(model, 0.01)
    kf.update(1.0, 0.5, 0.5, np.nan, 0.0)  # live: a bad sample is counted, not fatal
    assert kf.samples == 0 and kf.estimate.dropped["non_finite"] == 1


def test_masked_cells_are_outside():
    base = DoubleGyre(nx=20, ny=10, dt=0.25)
    g = base.grid()
    snaps = sample(base)
    u, v = snaps.u.copy(), snaps.v.copy()
    u[:, :3, :4] = np.nan  # land in the south-west corner
    flow = GriddedFlow(g.x, g.y, g.t, u, v, period=base.period)
    masked = sample(flow)
    model = HarmonicModel().fit(POD(6).fit(masked), masked, period=flow.period)
    assert not model.contains(0.1, 0.05) and model.contains(1.0, 0.5)
    t = np.linspace(0, 5, 30)
    x = np.where(t < 1, 0.1, 1.0)
    y = np.full_like(t, 0.5)
    y[t < 1] = 0.05
    uu, vv = base.velocity(x, y, t)
    est = reconstruct_batch(model, t, x, y, uu, vv)
    assert est.dropped["outside"] == int(np.sum(t < 1))
    assert np.isnan(est.report(masked).error_map[0, 0])


def test_the_reference_at_a_long_path_is_read_a_window_at_a_time(monkeypatch):
    """Samples over 160 snapshots with a budget of 20 at once: read in windows of at most
    20 snapshots, and the values differ from one spline through the whole span by far less
    than both differ from the flow (the interpolation error)."""
    from dcs_gcs.flow import Snapshots
    from dcs_gcs.reconstruct import moving

    flow = DoubleGyre(dt=0.05)
    snaps = sample(flow)
    t = np.linspace(0.3, 8.3, 1500)
    x, y = 0.1 + 0.22 * t, 0.5 + 0.38 * np.sin(t)
    whole = moving._reference_at(snaps, t, x, y)
    read = []
    frames = Snapshots.frames
    monkeypatch.setattr(Snapshots, "frames", lambda s, i: read.append(len(i)) or frames(s, i))
    monkeypatch.setattr(moving, "REFERENCE_BYTES", 20 * 16 * snaps.valid.size)
    windows = moving._reference_at(snaps, t, x, y)
    assert len(read) >= 8 and max(read) <= 20
    truth = flow.velocity(x, y, t)
    interpolation = max(np.abs(a - b).max() for a, b in zip(whole, truth, strict=True))
    assert 0 < interpolation < 1e-5
    for a, b in zip(windows, whole, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=0.02 * interpolation)
