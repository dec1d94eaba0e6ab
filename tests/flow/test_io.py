"""Loading flows: built-in names, .npz and CF NetCDF files (built here with xarray)."""

import numpy as np
import pandas as pd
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
from dcs_gcs.geo import GeoFrame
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


def _cmems(path, snaps, land=None):
    """CMEMS layout: uo/vo (time, depth, latitude, longitude), datetime times, float32."""
    frame = GeoFrame(lat=40.0, lon=-70.0, length_scale=1000.0)  # 1 domain unit = 1 km
    lat, _ = frame.domain_to_geodetic(np.zeros_like(snaps.y), snaps.y)
    _, lon = frame.domain_to_geodetic(snaps.x, np.zeros_like(snaps.x))
    u = snaps.u[:, None].astype(np.float32)
    v = snaps.v[:, None].astype(np.float32)
    if land is not None:
        u[:, :, land[0], land[1]] = np.nan
        v[:, :, land[0], land[1]] = np.nan
    times = pd.Timestamp("2024-03-01") + pd.to_timedelta(snaps.t, unit="h")
    dims = ("time", "depth", "latitude", "longitude")
    ds = xr.Dataset(
        {
            "uo": (dims, u, {"standard_name": "eastward_sea_water_velocity", "units": "m s-1"}),
            "vo": (dims, v, {"standard_name": "northward_sea_water_velocity", "units": "m s-1"}),
        },
        coords={
            "time": times,
            "depth": ("depth", [0.494], {"standard_name": "depth"}),
            "latitude": ("latitude", lat, {"standard_name": "latitude"}),
            "longitude": ("longitude", lon, {"standard_name": "longitude"}),
        },
    )
    ds.to_netcdf(path, encoding={"uo": {"_FillValue": -9999.0}, "vo": {"_FillValue": -9999.0}})
    return lat, lon


def test_builtin_names():
    assert set(BUILTIN_FLOWS) == {"double-gyre", "multi-gyre"}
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


def test_netcdf_xy_gives_the_analytic_pod(tmp_path, analytic):
    snaps, pod = analytic
    path = tmp_path / "gyre.nc"
    xr.Dataset(
        {"u": (("t", "y", "x"), snaps.u), "v": (("t", "y", "x"), snaps.v)},
        coords={"t": snaps.t, "y": snaps.y, "x": snaps.x},
    ).to_netcdf(path)
    flow = load_flow(path)
    assert flow.units == "domain" and flow.origin is None
    np.testing.assert_array_equal(flow.t, snaps.t)
    loaded = sample(flow)
    np.testing.assert_array_equal(loaded.points, snaps.points)
    _assert_same_pod(POD(method="exact").fit(loaded), pod)
    # interpolation between grid nodes follows the analytic flow closely
    u, v = flow.velocity(0.55, 0.37, 3.33)
    ua, va = GYRE.velocity(0.55, 0.37, 3.33)
    assert abs(u - ua) < 0.01 and abs(v - va) < 0.01


def test_cmems_style_file(tmp_path, analytic):
    snaps, pod = analytic
    path = tmp_path / "cmems.nc"
    lat, lon = _cmems(path, snaps)
    flow = load_flow(path)
    assert flow.units == "m" and flow.origin == pytest.approx((lat[0], lon[0]))
    np.testing.assert_allclose(flow.x, snaps.x * 1000.0, rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(flow.y, snaps.y * 1000.0, rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(flow.t, snaps.t * 3600.0)  # datetimes -> seconds
    loaded = sample(flow)
    a = POD(method="exact").fit(loaded)
    # float32 storage: the same POD to single precision
    np.testing.assert_allclose(a.singular_values_[:4], pod.singular_values_[:4], rtol=1e-6)


def test_cmems_land_cells_are_dropped(tmp_path, analytic):
    snaps, _ = analytic
    path = tmp_path / "land.nc"
    _cmems(path, snaps, land=(slice(0, 3), slice(0, 4)))  # a 3 x 4 block of land
    loaded = sample(load_flow(path))
    assert loaded.n_locations == snaps.n_locations - 12
    assert not loaded.valid[:3, :4].any() and np.isfinite(loaded.matrix()).all()


def test_hycom_style_file(tmp_path, analytic):
    snaps, pod = analytic
    path = tmp_path / "hycom.nc"
    frame = GeoFrame(lat=21.0, lon=-158.0, length_scale=500.0)
    lat, _ = frame.domain_to_geodetic(np.zeros_like(snaps.y), snaps.y)
    _, lon = frame.domain_to_geodetic(snaps.x, np.zeros_like(snaps.x))
    dims = ("time", "depth", "lat", "lon")
    # latitudes stored north to south (the loader flips them); two depth levels, the first
    # (the surface) is used
    u = np.concatenate([snaps.u[:, None, ::-1, :], np.zeros_like(snaps.u[:, None])], axis=1)
    v = np.concatenate([snaps.v[:, None, ::-1, :], np.ones_like(snaps.v[:, None])], axis=1)
    ds = xr.Dataset(
        {
            "water_u": (dims, u, {"standard_name": "eastward_sea_water_velocity"}),
            "water_v": (dims, v, {"standard_name": "northward_sea_water_velocity"}),
        },
        coords={
            "time": ("time", snaps.t, {"units": "hours since 2000-01-01 00:00:00"}),
            "depth": [0.0, 2.0],
            "lat": lat[::-1],
            "lon": lon,
        },
    )
    ds.to_netcdf(path)
    flow = load_flow(path)
    np.testing.assert_array_equal(np.diff(flow.y) > 0, True)
    np.testing.assert_allclose(flow.t, snaps.t * 3600.0, atol=1e-6)
    _assert_same_pod(POD(method="exact").fit(sample(flow)), pod)


def _uv(dims, shape, **coords):
    return xr.Dataset(
        {"u": (dims, np.zeros(shape)), "v": (dims, np.ones(shape))}, coords=coords or None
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
                {"u": (("t", "y", "x"), np.zeros((3, 2, 2))), "v": (("t", "x"), np.zeros((3, 2)))}
            ),
            "'u' has dimensions",
        ),
        (lambda: _uv(("a", "y", "x"), (3, 2, 2)), "expected time and lon/lat or x/y"),
        (lambda: _uv(("t", "d", "e", "y", "x"), (3, 2, 2, 2, 2)), "cannot reduce extra dimension"),
        (lambda: _uv(("t", "y", "x"), (3, 2, 2), t=[0.0, 2.0, 1.0]), "axis 't' is not monotonic"),
        (
            lambda: _uv(("time", "lat", "lon"), (3, 2, 2), lat=[10.0, 95.0], lon=[0.0, 1.0]),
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
