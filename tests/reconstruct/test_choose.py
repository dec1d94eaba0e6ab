"""The temporal model chosen by the data: frequencies, cross-validated size, short records."""

import json

import casadi as ca
import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, GriddedFlow, QuasiPeriodicFlow, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import (
    HarmonicModel,
    PersistenceModel,
    SpectralModel,
    fit_temporal_model,
    reconstruct_batch,
)


@pytest.fixture(scope="module")
def quasi():
    flow = QuasiPeriodicFlow()
    snaps = sample(flow)
    return flow, snaps, POD(30).fit(snaps)


@pytest.fixture(scope="module")
def quasi_model(quasi):
    _, snaps, pod = quasi
    return fit_temporal_model(pod, snaps)


@pytest.fixture(scope="module")
def gyre():
    flow = DoubleGyre(dt=0.05)
    snaps = sample(flow)
    return flow, snaps, POD(12).fit(snaps)


def test_quasi_periodic_frequencies_are_found_not_assumed(quasi, quasi_model):
    flow, _, pod = quasi
    model = quasi_model
    assert isinstance(model, SpectralModel) and model.period_ is None
    found = np.asarray(model.cross_validation_.frequencies)
    for w in flow.frequencies:  # the two incommensurate ones and the wave's
        assert np.min(np.abs(found - w)) < 1e-4 * w
    # harmonics of the deformed gyre's frequency are found as frequencies of their own
    assert np.min(np.abs(found - 2 * flow.frequencies[0])) < 1e-4
    # two unknowns per frequency, however many modes hold it
    assert model.n_params_ == 2 * model.frequencies_.size
    assert model.r_ > 2
    # a single period cannot hold the flow: the chosen model's floor is far lower
    assert model.floor_ < 0.02 < pod.truncation_error(2)


def test_cross_validation_picks_a_size_no_fixed_target(quasi_model):
    model = quasi_model
    cv = model.cross_validation_
    r, F = cv.chosen
    assert (model.r_, model.frequencies_.size) == (r, F)
    errors = cv.errors
    assert errors.shape == (len(cv.modes), len(cv.frequencies) + 1)
    assert np.allclose(errors[:, 0], 1.0)  # no frequency: the mean predicts nothing
    # the chosen size is within the tolerances of the best total: held-out error and the
    # noise part of the estimate from the default path
    assert cv.estimation is not None and cv.estimation.shape == (errors.shape[1],)
    total = np.hypot(errors, cv.estimation[None, :])
    assert total[r - 1, F] <= 1.3 * total.min()
    # and the held-out error is an honest floor: at least the in-sample floor
    assert cv.error >= 0.9 * model.floor_
    json.dumps(cv.to_dict())


def test_noise_aware_sizing_uses_no_finer_model_than_the_samples_resolve(quasi, quasi_model):
    _, snaps, pod = quasi
    plain = quasi_model
    t = np.linspace(0, 5, 500)
    design = (t, 0.1 + 0.36 * t, 0.1 + 0.16 * t)
    sigma = 0.01 * float(np.sqrt(np.mean(snaps.matrix() ** 2)))
    sized = fit_temporal_model(pod, snaps, noise=sigma, design=design)
    assert sized.cross_validation_.estimation is not None
    assert sized.r_ <= plain.r_ and sized.n_params_ <= plain.n_params_
    assert sized.r_ < plain.r_ or sized.n_params_ < plain.n_params_


def test_known_period_gives_its_harmonics(gyre):
    flow, snaps, pod = gyre
    model = fit_temporal_model(pod, snaps, period=flow.period)
    w = 2 * np.pi / flow.period
    ratios = model.frequencies_ / w
    np.testing.assert_allclose(ratios, np.round(ratios), atol=1e-9)
    assert model.period_ == flow.period and "harmonics of the period 10" in model.describe()
    estimated = fit_temporal_model(pod, snaps)
    assert estimated.period_ is None
    assert estimated.floor_ == pytest.approx(model.floor_, rel=0.2, abs=1e-4)
    assert not model.warnings_  # two whole periods in the record


def test_double_gyre_model_beats_the_old_default_floor(gyre):
    flow, snaps, pod = gyre
    model = fit_temporal_model(pod, snaps, period=flow.period)
    # the harmonic model's default (r = 2, H = 3): 9.7e-3, with as many unknowns
    assert model.floor_ < 0.25 * HarmonicModel().fit(pod, snaps, period=flow.period).floor_
    assert model.n_params_ <= 12


def test_few_cycles_warned():
    short = sample(DoubleGyre(dt=0.05, t_end=15.0))
    model = fit_temporal_model(POD(8).fit(short), short)
    codes = [w.code for w in model.warnings_]
    assert "few-cycles" in codes
    w = next(w for w in model.warnings_ if w.code == "few-cycles")
    assert w.data["cycles"] == pytest.approx(1.5, rel=0.05)
    assert "period 10" in w.message


def _short_file_flow(n_snapshots):
    base = DoubleGyre(nx=20, ny=10)
    g = base.grid()
    t = np.linspace(0.0, 4 * 86400.0, n_snapshots)  # 5 snapshots over 4 days
    u, v = base.velocity(g.x[None, None, :], g.y[None, :, None], t[:, None, None] / 86400.0)
    shape = (t.size, g.y.size, g.x.size)
    return GriddedFlow(g.x, g.y, t, np.broadcast_to(u, shape), np.broadcast_to(v, shape))


def test_short_record_fits_only_what_it_can_determine():
    flow = _short_file_flow(5)
    snaps = sample(flow)
    pod = POD(4, method="exact").fit(snaps)
    model = fit_temporal_model(pod, snaps, modes=10)
    assert isinstance(model, PersistenceModel)
    codes = [w.code for w in model.warnings_]
    assert codes.count("short-record") == 2  # too few for 10 modes, and for any frequency
    assert model.r_ <= 4 and model.n_params_ == model.r_  # a constant per mode, no period
    assert "no frequency" in model.describe() and "period" not in model.describe().split("(")[0]
    # its expected error is over the sampled window, and honest about the record
    t = np.linspace(86400.0, 90000.0, 50)
    x, y = np.full(50, 0.5), np.linspace(0.2, 0.8, 50)
    sigma = 0.01 * model.velocity_rms_
    parts = model.expected_error_parts(t, x, y, sigma)
    assert parts["record"]["total"] > 0.9  # a constant cannot hold four days
    assert model.cost_window_ == "sampled"
    assert model.expected_error(t, x, y, sigma) == pytest.approx(parts["window"]["total"])
    assert parts["window"]["total"] < parts["record"]["total"]
    z = ca.MX.sym("z", 150)  # the NLP's E: the same, the window being the path's span
    e = ca.Function("E", [z], [model.expected_error_expr(z[:50], z[50:100], z[100:], sigma)])
    assert float(e(np.r_[t, x, y])) == pytest.approx(parts["window"]["total"], rel=1e-10)
    u, v = flow.velocity(x, y, t)
    est = reconstruct_batch(model, t, x, y, u, v, sigma=sigma, ridge=True)
    assert np.all(np.isfinite(est.theta))


def test_steady_flow_has_no_unknowns():
    snaps = sample(DoubleGyre(epsilon=0.0, dt=0.5))
    model = fit_temporal_model(POD(4).fit(snaps), snaps)
    assert model.n_params_ == 0 and model.floor_ < 1e-12
    assert model.expected_error([0.0, 1.0], [0.5, 0.6], [0.5, 0.5], 0.01) == 0.0


def test_bad_arguments(gyre):
    _, snaps, pod = gyre
    with pytest.raises(ValueError, match="period"):
        fit_temporal_model(pod, snaps, period=-1.0)
    other = sample(DoubleGyre(nx=10, ny=5, dt=0.5))
    with pytest.raises(ValueError, match="rows"):
        fit_temporal_model(pod, other)


def test_a_lazy_reference_fits_the_same_model_a_block_at_a_time():
    """The reference as dask arrays (a record larger than memory, here in chunks of 40
    snapshots, with land): the same model as from the matrix in memory, the matrix never
    built; a reconstruction scored against either gets the same report."""
    da = pytest.importorskip("dask.array")
    from dcs_gcs.flow import MultiGyre, Snapshots

    s = sample(MultiGyre(nx=24, ny=12, t_end=30.0, dt=0.2))
    valid = np.ones(s.valid.shape, bool)
    valid[4:7, 10:14] = False
    u, v = (np.where(valid, a, np.nan) for a in (s.u, s.v))
    eager = Snapshots(s.x, s.y, s.t, u, v, valid)
    lazy = Snapshots(s.x, s.y, s.t, da.from_array(u, chunks=40), da.from_array(v, chunks=40), valid)
    models = [
        fit_temporal_model(POD(16).fit(snaps), snaps, modes=6, max_frequencies=4)
        for snaps in (eager, lazy)
    ]
    assert "_matrix" not in lazy.__dict__
    a, b = models
    assert a.describe() == b.describe() and a.kind == "spectral"
    np.testing.assert_allclose(b.frequencies_, a.frequencies_, rtol=1e-10)
    for name in ("floor_", "velocity_rms_", "residual_time_", "fluctuation_energy_"):
        assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-9), name
    for name in (
        "floor_over_time_", "residual_variance_", "truncation_variance_", "subgrid_variance_",
        "prior_precision_", "coefficient_residual_",
    ):  # fmt: skip
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-7, atol=1e-14)
    t = np.linspace(0.0, 8.0, 400)
    x, y = 0.1 + 0.225 * t, 0.5 + 0.35 * np.sin(t)
    uu, vv = MultiGyre(nx=24, ny=12, t_end=30.0, dt=0.2).velocity(x, y, t)
    reps = [
        reconstruct_batch(m, t, x, y, uu, vv, sigma=0.01, ridge=True).report(snaps)
        for m, snaps in zip(models, (eager, lazy), strict=True)
    ]
    assert "_matrix" not in lazy.__dict__
    for name in ("error", "floor", "predicted"):
        assert getattr(reps[1], name) == pytest.approx(getattr(reps[0], name), rel=1e-7), name
    np.testing.assert_allclose(reps[1].error_map, reps[0].error_map, rtol=1e-6, atol=1e-12)


def test_a_period_far_beyond_the_record_gives_a_model_not_a_singular_matrix(tmp_path):
    """A period 10^6 times the record (harmonics a path cannot tell from the mean: the
    sizing's covariance is singular, to rounding) gives a reference, not a LinAlgError
    (found by the fuzz target: a .npz whose period was scaled by 10^6, then planned)."""
    from dcs_gcs.analysis import Reference
    from dcs_gcs.flow import load_flow, save_npz
    from dcs_gcs.flow.defaults import fit_to_flow
    from dcs_gcs.spec import MissionSpec

    path = tmp_path / "gyre.npz"
    save_npz(path, DoubleGyre(nx=20, ny=10, dt=0.1))
    arrays = dict(np.load(path))
    np.savez(path, **{**arrays, "period": arrays["period"] * 1e6})
    spec = MissionSpec()
    spec.flow.source = str(path)
    spec.planner.m = 2
    flow = load_flow(path)
    fit_to_flow(spec, flow)
    reference = Reference.build(spec, flow)
    assert reference.flow.period == pytest.approx(1e7)
    assert np.isfinite(reference.sigma) and reference.sigma > 0
