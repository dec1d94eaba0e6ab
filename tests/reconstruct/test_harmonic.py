"""The harmonic model: model choice and floor, splines, and the expected-error term E."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.harmonic import HarmonicModel


@pytest.fixture(scope="module")
def gyre():
    flow = DoubleGyre(dt=0.05)  # 401 snapshots over two periods
    snaps = sample(flow)
    return flow, snaps, POD(12).fit(snaps)


@pytest.fixture(scope="module")
def model(gyre):
    flow, snaps, pod = gyre
    return HarmonicModel().fit(pod, snaps, period=flow.period)


def _path(n=60, duration=6.0):
    t = np.linspace(0.0, duration, n)
    return t, 0.1 + 1.8 * t / duration, 0.5 + 0.35 * np.sin(2 * np.pi * t / duration * 1.5)


def test_default_model_meets_target_with_few_unknowns(gyre, model):
    _, _, pod = gyre
    assert model.r_ == 2  # two modes hold the double gyre's energy to about 1 %
    assert model.floor_ <= model.target_floor
    # the floor includes the POD truncation and cannot be below it
    assert model.floor_ >= pod.truncation_error(model.r_) - 1e-12
    assert model.floor_ <= 1.05 * pod.truncation_error(model.r_)
    # per-mode harmonics: far fewer unknowns than the full r (2H + 1)
    assert model.n_params_ < model.r_ * (2 * model.n_harmonics_ + 1)
    assert model.terms_.shape == (model.n_params_, 2)
    assert np.isclose(np.sqrt(np.mean(model.floor_over_time_**2)), model.floor_)


def test_floor_is_the_best_theta(gyre, model):
    _, snaps, _ = gyre
    floor, _ = model.floor(snaps)
    assert floor == pytest.approx(model.floor_, rel=1e-9)
    X = snaps.matrix()
    denom = np.linalg.norm(X - model.mean_[:, None])
    best = np.linalg.norm(model.field(model.theta_best_, snaps.t) - X) / denom
    assert best == pytest.approx(floor, rel=1e-9)
    rng = np.random.default_rng(1)
    for _ in range(3):
        theta = model.theta_best_ + 1e-3 * rng.standard_normal(model.n_params_)
        assert np.linalg.norm(model.field(theta, snaps.t) - X) / denom > floor


def test_lower_target_and_full_terms(gyre, model):
    flow, snaps, pod = gyre
    fine = HarmonicModel(target_floor=1e-3).fit(pod, snaps, period=flow.period)
    assert fine.floor_ <= 1e-3 < model.floor_
    full = HarmonicModel(terms="full").fit(pod, snaps, r=2, n_harmonics=3, period=flow.period)
    assert full.n_params_ == 2 * 7
    # the full model contains the selected one: no worse a floor
    assert full.floor_ <= model.floor_ + 1e-12


def test_period_estimated_from_coefficients(gyre, model):
    _, snaps, pod = gyre
    est = HarmonicModel().fit(pod, snaps)
    assert est.period_estimated_ and not model.period_estimated_
    assert est.period_ == pytest.approx(10.0, rel=1e-6)
    assert est.floor_ == pytest.approx(model.floor_, rel=1e-3)


def test_splines_interpolate_grid_and_flow(gyre, model):
    flow, snaps, _ = gyre
    pts = snaps.points[::37]
    n = snaps.n_locations
    idx = np.arange(n)[::37]
    rows = np.concatenate([idx, n + idx])
    assert np.allclose(model.modes_at(pts[:, 0], pts[:, 1]), model.modes_[rows], atol=1e-12)
    assert np.allclose(model.mean_at(pts[:, 0], pts[:, 1]), model.mean_[rows], atol=1e-12)
    rng = np.random.default_rng(0)
    x, y, t = rng.uniform(0, 2, 500), rng.uniform(0, 1, 500), rng.uniform(0, 20, 500)
    u, v = flow.velocity(x, y, t)
    mean = model.mean_at(x, y)
    pred = mean + model.rows(t, x, y) @ model.theta_best_
    rel = np.linalg.norm(pred - np.r_[u, v]) / np.linalg.norm(np.r_[u, v] - mean)
    assert rel < 1.5 * model.floor_  # off-grid points are as good as the grid


def test_expected_error_includes_the_floor(model):
    sigma = 0.01 * model.velocity_rms_
    t, x, y = _path(60)
    parts = model.expected_error_parts(t, x, y, sigma)
    rec = parts["record"]
    assert rec["floor"] == pytest.approx(model.floor_)
    assert rec["total"] == pytest.approx(np.hypot(rec["floor"], rec["estimation"]))
    assert model.expected_error(t, x, y, sigma) == pytest.approx(rec["total"])
    # the harmonic model's floor (r = 2, H = 3) is of the size of the noise part
    assert rec["floor"] > 0.3 * rec["estimation"]


def test_steady_flow_has_no_unknowns():
    flow = DoubleGyre(epsilon=0.0, dt=0.5)
    snaps = sample(flow)
    pod = POD(4).fit(snaps)
    model = HarmonicModel().fit(pod, snaps)
    assert model.n_params_ == 0 and model.period_ is None and model.floor_ < 1e-12
    assert model.expected_error([0.0, 1.0], [0.5, 0.6], [0.5, 0.5], 0.01) == 0.0
    assert np.allclose(model.field(np.zeros(0), [0.0, 3.0])[:, 1], snaps.matrix()[:, 0])


def test_bad_arguments(gyre):
    _, snaps, pod = gyre
    with pytest.raises(ValueError, match="period"):
        HarmonicModel().fit(pod, snaps, period=-1.0)
    with pytest.raises(ValueError, match="terms"):
        HarmonicModel(terms="some")
    with pytest.raises(ValueError, match="r must be"):
        HarmonicModel().fit(pod, snaps, r=99)
