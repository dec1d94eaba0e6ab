"""Loading flows: built-in names, .npz and CF NetCDF files (built here with xarray)."""

import numpy as np
import pytest
import xarray as xr

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import (
    BUILTIN_FLOWS,
    DoubleGyre,
    GriddedFlow,
    MultiGyre,
    load_flow,
    load_npz,
    sample,
    save_npz,
)
from dcs_gcs.pod import POD

GYRE = DoubleGyre(nx=20, ny=10, dt=0.1)  # 201 snapshots


@pytest.fixture(scope="module")
def analytic():
    snaps = sample(GYRE)
    return snaps, POD(method="exact").fit(snaps)


def _assert_same_pod(a: POD, b: POD, k: int = 6):
    np.testing.assert_allclose(a.singular_values_[:k], b.singular_values_[:k], rtol=1e-9)
    np.testing.assert_allclose(a.mean_, b.mean_, atol=1e-12)
    signs = np.sign(np.sum(a.modes_[:, :k] * b.modes_[:, :k], axis=0))
    np.testing.assert_allclose(a.modes_[:, :k], b.modes_[:, :k] * signs, atol=1e-8)


def test_builtin_names():
    assert set(BUILTIN_FLOWS) == {"double-gyre", "multi-gyre", "quasi-periodic"}
    assert load_flow("double-gyre") == DoubleGyre()
    assert load_flow("multi-gyre") == MultiGyre()
    assert load_flow("double-gyre", A=0.2, nx=10).A == 0.2


def test_builtin_parameter_errors(tmp_path):
    with pytest.raises(FlowDataError, match="unknown parameter"):
        load_flow("double-gyre", speed=3)
    path = tmp_path / "f.npz"
    save_npz(path, GYRE)
    with pytest.raises(FlowDataError, match="apply to the built-in flows only"):
        load_flow(path, A=0.2)


def test_npz_round_trip_gives_the_analytic_pod(tmp_path, analytic):
    snaps, pod = analytic
    path = tmp_path / "gyre.npz"
    save_npz(path, GYRE)
    flow = load_flow(path)
    assert isinstance(flow, GriddedFlow) and flow.period == pytest.approx(10.0)
    loaded = sample(flow)
    np.testing.assert_array_equal(loaded.matrix(), snaps.matrix())
    _assert_same_pod(POD(method="exact").fit(loaded), pod)


def test_netcdf_in_domain_units_gives_the_analytic_pod(tmp_path, analytic):
    """A file whose values are all dimensionless ('1') is read in domain units."""
    snaps, pod = analytic
    path = tmp_path / "gyre.nc"
    one = {"units": "1"}
    xr.Dataset(
        {"u": (("t", "y", "x"), snaps.u, one), "v": (("t", "y", "x"), snaps.v, one)},
        coords={"t": ("t", snaps.t, one), "y": ("y", snaps.y, one), "x": ("x", snaps.x, one)},
    ).to_netcdf(path)
    flow = load_flow(path)
    assert flow.units == "domain" and flow.origin is None and flow.frame is None
    np.testing.assert_array_equal(flow.t, snaps.t)
    loaded = sample(flow)
    np.testing.assert_array_equal(loaded.points, snaps.points)
    _assert_same_pod(POD(method="exact").fit(loaded), pod)
    # interpolation between grid nodes follows the analytic flow closely
    u, v = flow.velocity(0.55, 0.37, 3.33)
    ua, va = GYRE.velocity(0.55, 0.37, 3.33)
    assert abs(u - ua) < 0.01 and abs(v - va) < 0.01


def test_netcdf_in_metres_without_geography(tmp_path, analytic):
    """x / y in km and velocities in cm/s without a grid_mapping: metres, no geography."""
    snaps, _ = analytic
    path = tmp_path / "plane.nc"
    cms = {"units": "cm/s"}
    xr.Dataset(
        {"u": (("t", "y", "x"), 100 * snaps.u, cms), "v": (("t", "y", "x"), 100 * snaps.v, cms)},
        coords={
            "t": ("t", snaps.t, {"units": "minutes"}),
            "y": ("y", snaps.y, {"units": "km"}),
            "x": ("x", snaps.x, {"units": "km"}),
        },
    ).to_netcdf(path)
    flow = load_flow(path)
    assert flow.units == "m" and flow.frame is None
    np.testing.assert_allclose(flow.x, 1000 * snaps.x)
    np.testing.assert_allclose(flow.t, 60 * snaps.t)
    np.testing.assert_allclose(flow.u, snaps.u, atol=1e-12)


def _uv(dims, shape, **coords):
    speed = {"units": "m s-1"}
    units = {"t": "s", "time": "s", "lat": "degrees_north", "lon": "degrees_east"}
    coords = {k: (k, v, {"units": units[k]}) for k, v in coords.items()}
    return xr.Dataset(
        {"u": (dims, np.zeros(shape), speed), "v": (dims, np.ones(shape), speed)},
        coords=coords or None,
    )


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: xr.Dataset({"speed": (("t", "y", "x"), np.zeros((3, 2, 2)))}),
            r"no velocity variables: expected standard_name .* found \['speed'\]",
        ),
        (
            lambda: xr.Dataset(
                {
                    "u": (("t", "y", "x"), np.zeros((3, 2, 2)), {"units": "m/s"}),
                    "v": (("t", "x"), np.zeros((3, 2)), {"units": "m/s"}),
                },
                coords={"t": ("t", [0.0, 1.0, 2.0], {"units": "s"})},
            ),
            "'v' has dimensions",
        ),
        (lambda: _uv(("a", "y", "x"), (3, 2, 2)), "none of them time"),
        (lambda: _uv(("t", "d", "e", "y", "x"), (3, 2, 2, 2, 2)), "cannot reduce extra dimension"),
        (
            lambda: _uv(
                ("t", "lat", "lon"), (3, 2, 2), t=[0.0, 2.0, 1.0], lat=[1.0, 2.0], lon=[0.0, 1.0]
            ),
            "axis 't' is not monotonic",  # the file's time axis, named as it is
        ),
        (
            lambda: _uv(
                ("time", "lat", "lon"), (3, 2, 2), time=[0.0, 1, 2], lat=[10.0, 95.0], lon=[0.0, 1]
            ),
            "are not latitudes / longitudes",
        ),
    ],
)
def test_bad_netcdf_names_the_problem(tmp_path, build, message):
    path = tmp_path / "bad.nc"
    build().to_netcdf(path)
    with pytest.raises(FlowDataError, match=message) as info:
        load_flow(path)
    assert str(info.value).startswith(str(path))


def test_unreadable_and_missing_files(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"not netcdf at all")
    with pytest.raises(FlowDataError, match="not a readable NetCDF file"):
        load_flow(bad)
    junk = tmp_path / "bad.npz"
    junk.write_bytes(b"garbage")
    with pytest.raises(FlowDataError, match=r"not a \.npz file \(a zip of arrays .*it is text"):
        load_flow(junk)
    junk.write_bytes(b"PK\x03\x04 a broken zip")  # a zip that numpy cannot read
    with pytest.raises(FlowDataError, match=r"not a readable \.npz file"):
        load_flow(junk)
    with pytest.raises(FlowDataError, match="no such file"):
        load_flow(tmp_path / "nothere.nc")
    with pytest.raises(FlowDataError, match=r"unknown flow file type '\.csv'"):
        (tmp_path / "f.csv").write_text("x")
        load_flow(tmp_path / "f.csv")


def test_npz_missing_arrays(tmp_path):
    path = tmp_path / "partial.npz"
    np.savez(path, x=np.arange(3.0), y=np.arange(2.0), t=np.arange(4.0), speed=np.zeros(3))
    with pytest.raises(
        FlowDataError, match=r"missing array\(s\) u, v; found \['speed', 't', 'x', 'y'\]"
    ):
        load_npz(path)
