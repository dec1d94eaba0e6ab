"""POD by exact and randomised SVD: spectrum, modes, energy, truncation error."""

import dask.array as da
import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, MultiGyre, Snapshots, sample
from dcs_gcs.pod import POD


@pytest.fixture(scope="module")
def gyre():
    return sample(DoubleGyre(nx=24, ny=12, dt=0.05)).matrix()  # 576 x 401


@pytest.fixture(scope="module")
def multi():
    return sample(MultiGyre(nx=20, ny=10, dt=0.2)).matrix()  # 400 x 201


@pytest.fixture(scope="module")
def exact(gyre):
    return POD(method="exact").fit(gyre)


def test_exact_is_the_svd_of_the_fluctuations(gyre, exact):
    Xc = gyre - gyre.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(exact.mean_, gyre.mean(axis=1))
    k = exact.modes_.shape[1]
    assert k == min(gyre.shape[0], gyre.shape[1] - 1)
    np.testing.assert_allclose(exact.modes_.T @ exact.modes_, np.eye(k), atol=1e-10)
    np.testing.assert_allclose(exact.modes_ @ exact.coefficients_, Xc, atol=1e-12)
    assert np.all(np.diff(exact.singular_values_) <= 0)
    assert exact.total_energy_ == pytest.approx(np.sum(Xc**2))


@pytest.mark.parametrize("data", ["gyre", "multi"])
def test_randomized_matches_exact(request, data):
    X = request.getfixturevalue(data)
    ref = POD(method="exact").fit(X)
    fast = POD(20).fit(X)
    # the leading ten, or those above 1e-10 of the largest (the rest is at rounding level)
    r = min(10, int(np.sum(ref.singular_values_ > 1e-10 * ref.singular_values_[0])))
    assert r >= 8
    np.testing.assert_allclose(fast.singular_values_[:r], ref.singular_values_[:r], rtol=1e-6)
    # modes agree up to sign where the spectrum is well separated
    dots = np.abs(np.sum(fast.modes_[:, :4] * ref.modes_[:, :4], axis=0))
    np.testing.assert_allclose(dots, 1.0, atol=1e-8)
    np.testing.assert_allclose(fast.modes_.T @ fast.modes_, np.eye(20), atol=1e-10)
    np.testing.assert_allclose(fast.coefficients_, fast.transform(X, 20), atol=1e-10)


def test_truncation_error_is_the_true_residual_even_when_tiny(gyre, exact):
    Xc = gyre - exact.mean_[:, None]
    norm = np.linalg.norm(Xc)
    fast = POD(20).fit(gyre)
    for r in (0, 1, 2, 4, 6, 8, 12):
        U = exact.modes_[:, :r]
        direct = np.linalg.norm(Xc - U @ (U.T @ Xc)) / norm
        assert exact.truncation_error(r) == pytest.approx(direct, rel=1e-6, abs=1e-14)
        # randomised: residual measured, not total minus kept (which cancels near 1e-8)
        assert fast.truncation_error(r) == pytest.approx(direct, rel=1e-3, abs=1e-14)
    assert exact.truncation_error(0) == pytest.approx(1.0)
    assert exact.truncation_error(8) < 1e-9


def test_energy_modes_for_and_rank(gyre, exact, multi):
    assert exact.energy_[-1] == pytest.approx(1.0)
    assert np.all(np.diff(exact.energy_) >= -1e-15)
    assert exact.modes_for(0.99) == 2  # the double gyre: two modes hold > 99 %
    assert exact.modes_for(1.0) <= exact.rank + 1
    np.testing.assert_allclose(
        1 - exact.energy_[:5], [exact.truncation_error(r) ** 2 for r in range(1, 6)], atol=1e-12
    )
    assert 5 <= exact.rank < 20
    rich = POD(method="exact").fit(multi)
    assert rich.modes_for(0.99) > 5 and rich.rank > exact.rank
    few = POD(3).fit(multi)
    assert few.modes_for(0.999) == 3  # the kept modes hold less: the number kept
    with pytest.raises(ValueError, match="energy fraction"):
        exact.modes_for(0.0)


def test_transform_round_trip(gyre, exact):
    a = exact.transform(gyre[:, :5], 6)
    assert a.shape == (6, 5)
    back = exact.inverse_transform(a)
    err = np.linalg.norm(back - gyre[:, :5]) / np.linalg.norm(gyre[:, :5] - exact.mean_[:, None])
    assert err < 1e-6


def test_coefficients_and_snapshot_energy_are_the_snapshots_projected(gyre, exact):
    """What the temporal model and the sensing read instead of the matrix: the coefficients
    are ``modes^T (X - mean)`` and each snapshot's centred energy is its own, both methods."""
    Xc = gyre - gyre.mean(axis=1, keepdims=True)
    energy = np.sum(Xc**2, axis=0)
    for pod in (exact, POD(20).fit(gyre)):
        np.testing.assert_allclose(pod.coefficients_, pod.modes_.T @ Xc, atol=1e-12)
        np.testing.assert_allclose(pod.snapshot_energy_, energy, rtol=1e-12)
        assert pod.snapshot_energy_.sum() == pytest.approx(pod.total_energy_, rel=1e-12)


def test_mismatch_names_snapshots_the_pod_was_not_fitted_to():
    snaps = sample(DoubleGyre(nx=12, ny=6, dt=0.5))
    pod = POD(8).fit(snaps)
    assert pod.mismatch(snaps) is None
    coarse = sample(DoubleGyre(nx=10, ny=6, dt=0.5))
    assert "it has 144 rows, they have 120" in pod.mismatch(coarse)
    short = sample(DoubleGyre(nx=12, ny=6, dt=0.5, t_end=10.0))
    assert f"fitted to {snaps.n_snapshots} snapshots, not {short.n_snapshots}" in pod.mismatch(
        short
    )
    stronger = sample(DoubleGyre(nx=12, ny=6, dt=0.5, A=0.11))  # same shape, other flow
    assert "fitted to others (snapshot 0 differs)" in pod.mismatch(stronger)


def test_accepts_snapshots_and_seeds(gyre):
    snaps = sample(DoubleGyre(nx=24, ny=12, dt=0.05))
    a, b = POD(5, seed=3).fit(snaps), POD(5, seed=3).fit(gyre)
    np.testing.assert_array_equal(a.singular_values_, b.singular_values_)


def test_constant_data_has_no_energy():
    pod = POD(method="exact").fit(np.ones((6, 4)))
    assert pod.total_energy_ == 0 and pod.rank == 0 and pod.truncation_error(1) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "X", "message"),
    [
        ({"method": "eig"}, None, "unknown POD method"),
        ({"n_modes": 0}, None, "n_modes must be >= 1"),
        ({}, np.zeros(5), r"must be \(2n, T\) with T >= 2"),
        ({}, np.zeros((4, 1)), r"must be \(2n, T\) with T >= 2"),
        ({}, np.array([[1.0, np.nan], [0.0, 1.0]]), "NaN or infinite"),
    ],
)
def test_bad_input(kwargs, X, message):
    with pytest.raises(ValueError, match=message):
        POD(**kwargs).fit(X)


# ---------------------------------------------------------------- out-of-core (dask) input
@pytest.fixture(scope="module")
def masked():
    """A multi-gyre with a block of invalid cells (land), as in-memory Snapshots."""
    s = sample(MultiGyre(nx=30, ny=15, dt=0.1))  # 401 snapshots
    valid = np.ones(s.valid.shape, dtype=bool)
    valid[4:8, 10:16] = False
    u, v = (np.where(valid, a, np.nan) for a in (s.u, s.v))
    return Snapshots(s.x, s.y, s.t, u, v, valid)


def _lazy(snaps, chunks):
    return Snapshots(
        snaps.x, snaps.y, snaps.t, *(da.from_array(a, chunks=chunks) for a in (snaps.u, snaps.v)),
        snaps.valid,
    )  # fmt: skip


def _assert_same_pod(lazy, eager, lead):
    np.testing.assert_allclose(lazy.mean_, eager.mean_, rtol=0, atol=1e-14)
    assert lazy.total_energy_ == pytest.approx(eager.total_energy_, rel=1e-12)
    s = eager.singular_values_
    np.testing.assert_allclose(lazy.singular_values_, s, rtol=0, atol=1e-12 * s[0])
    np.testing.assert_allclose(lazy.modes_[:, :lead], eager.modes_[:, :lead], atol=1e-9)
    np.testing.assert_allclose(
        lazy.coefficients_[:lead], eager.coefficients_[:lead], atol=1e-9 * s[0]
    )
    for r in (1, 5, lead, 20):
        assert lazy.truncation_error(r) == pytest.approx(eager.truncation_error(r), rel=1e-6)


def test_lazy_pod_equals_the_eager_one(masked):
    eager = POD(20).fit(masked)
    lazy_snaps = _lazy(masked, (100, 4, 30))
    assert lazy_snaps.lazy
    X = lazy_snaps.lazy_matrix()  # column blocks: all locations, 100 snapshots each
    np.testing.assert_array_equal(X.compute(), masked.matrix())
    by_rows = da.from_array(masked.matrix(), chunks=(150, 120))  # blocks of rows and columns
    lead = int(np.sum(eager.singular_values_ > 1e-6 * eager.singular_values_[0]))
    assert lead >= 10
    for data in (lazy_snaps, by_rows):
        lazy = POD(20).fit(data)
        assert isinstance(lazy.modes_, np.ndarray) and lazy.modes_.shape == eager.modes_.shape
        np.testing.assert_allclose(lazy.snapshot_energy_, eager.snapshot_energy_, rtol=1e-12)
        # same sketch, same steps: equal to rounding where the spectrum is resolved
        _assert_same_pod(lazy, eager, lead)
    expected = eager.transform(masked.matrix(), 5)
    np.testing.assert_allclose(lazy.transform(X, 5), expected, atol=1e-10)
    # and both match the exact SVD on the leading modes
    ref = POD(method="exact").fit(masked)
    np.testing.assert_allclose(lazy.singular_values_[:lead], ref.singular_values_[:lead], rtol=1e-6)


def test_lazy_pod_of_a_chunked_netcdf_file(tmp_path, masked):
    xr = pytest.importorskip("xarray")
    ds = xr.Dataset(
        {name: (("time", "y", "x"), getattr(masked, name)) for name in ("u", "v")},
        coords={"time": masked.t, "y": masked.y, "x": masked.x},
    )
    path = tmp_path / "flow.nc"
    encoding = {name: {"chunksizes": (50, 5, 30)} for name in ("u", "v")}
    ds.chunk({"time": 50}).to_netcdf(path, encoding=encoding)
    with xr.open_dataset(path, chunks={"time": 100, "y": 5}) as opened:
        assert isinstance(opened.u.data, da.Array)
        valid = np.isfinite(opened.u.isel(time=0).values)
        snaps = Snapshots(
            opened.x.values, opened.y.values, opened.time.values,
            opened.u.data, opened.v.data, valid,
        )  # fmt: skip
        lazy = POD(20).fit(snaps)
    np.testing.assert_array_equal(valid, masked.valid)
    eager = POD(20).fit(masked)
    lead = int(np.sum(eager.singular_values_ > 1e-6 * eager.singular_values_[0]))
    _assert_same_pod(lazy, eager, lead)


def test_lazy_pod_bad_input(masked):
    X = da.from_array(masked.matrix(), chunks=(200, 100))
    with pytest.raises(ValueError, match="exact POD needs the snapshot matrix in memory"):
        POD(method="exact").fit(X)
    bad = da.where(da.arange(X.shape[0])[:, None] == 7, np.nan, X)
    with pytest.raises(ValueError, match="NaN or infinite"):
        POD(5).fit(bad)
    unknown = X[X[:, 0] > -np.inf]  # boolean selection: chunk sizes unknown until computed
    with pytest.raises(ValueError, match=r"unknown chunk sizes: call X.compute_chunk_sizes\(\)"):
        POD(5).fit(unknown)
