"""Ocean-model files in each convention give the same eddy at the same lat/lon.

Every file is written by :mod:`tests.flow.ocean_files` from one analytic eddy, each in its
own layout (1-D lon/lat, a rotated curvilinear C grid, a projected grid in km), units and
axes; the loaded flow's east/north velocity at a lat/lon is compared with the eddy's there.
"""

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pyproj import Geod

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import load_flow, sample
from tests.flow import ocean_files as of

#: Test points (lat, lon) around the eddy, inside every grid and clear of the islands.
LAT = np.array([40.2, 39.85, 40.0, 40.3, 39.75, 40.1, 40.0])
LON = np.array([-70.0, -70.05, -69.6, -69.8, -69.9, -70.35, -70.0])
#: Interpolation tolerance (m/s): 2 % of the eddy's 0.5 m/s swirl.
TOL = 0.01
#: Flow times (s) checked: a snapshot and a time between two.
TIMES = (0.0, 5 * 3600.0)


def ground_velocity(flow, lat, lon, t):
    x, y = flow.frame.geodetic_to_domain(lat, lon)
    u, v = flow.velocity(x, y, t)
    return flow.frame.flow_to_east_north(u, v, x, y)


def assert_eddy(flow, factor=1.0, lat=LAT, lon=LON, times=TIMES, tol=TOL, centre=of.CENTRE):
    x, y = flow.frame.geodetic_to_domain(lat, lon)
    assert flow.valid_at(x, y).all()
    for t in times:
        e, n = ground_velocity(flow, lat, lon, t)
        ee, nn = of.eddy(lat, lon, t, centre=centre)
        np.testing.assert_allclose(e, factor * ee, atol=tol)
        np.testing.assert_allclose(n, factor * nn, atol=tol)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ocean")
    paths = {}
    for name, writer in (
        ("cmems", of.write_cmems),
        ("hycom", of.write_hycom),
        ("roms", of.write_roms),
        ("nemo", of.write_nemo),
        ("polar", of.write_polar),
    ):
        paths[name] = d / f"{name}.nc"
        writer(paths[name])
    return paths


@pytest.fixture(scope="module")
def flows(files):
    return {name: load_flow(path) for name, path in files.items()}


@pytest.mark.parametrize(
    ("name", "depth"),
    [("cmems", 0.494), ("hycom", 0.0), ("roms", 100 / 6), ("nemo", 0.5), ("polar", 0.0)],
)
def test_every_layout_gives_the_same_eddy(flows, name, depth):
    flow = flows[name]
    assert flow.units == "m" and flow.frame is not None
    assert_eddy(flow, factor=float(of.depth_factor(depth)))  # the surface level by default


def test_domain_metres_are_ground_metres(flows):
    """Distances in the domain are geodesic distances (the plane is true to scale)."""
    geod = Geod(ellps="WGS84")
    for name, flow in flows.items():
        x, y = flow.frame.geodetic_to_domain(LAT, LON)
        d_plane = np.hypot(x[1:] - x[0], y[1:] - y[0])
        _, _, d_true = geod.inv(np.full(6, LON[0]), np.full(6, LAT[0]), LON[1:], LAT[1:])
        np.testing.assert_allclose(d_plane, d_true, rtol=2e-4, err_msg=name)
        lat, lon = flow.frame.domain_to_geodetic(x, y)
        np.testing.assert_allclose(lat, LAT, atol=1e-9)
        np.testing.assert_allclose(lon, LON, atol=1e-9)


def test_times_are_seconds_with_their_utc_epoch(flows):
    for name, flow in flows.items():
        np.testing.assert_allclose(flow.t, np.arange(9) * 3 * 3600.0, atol=1e-3, err_msg=name)
        assert flow.epoch == "2016-02-01T00:00:00Z", name
        assert flow.info["time"]["record_seconds"] == pytest.approx(86400.0)
        assert flow.info["time"]["snapshots"] == 9 and flow.duration == pytest.approx(86400.0)


def test_velocity_units_are_converted(tmp_path):
    path = tmp_path / "cms.nc"
    of.write_cmems(path, units="cm/s", scale=100.0)
    flow = load_flow(path)
    assert_eddy(flow, factor=float(of.depth_factor(0.494)))
    assert "cm/s" in flow.info["units"]["velocity"]
    knots = tmp_path / "knots.nc"
    of.write_cmems(knots, units="knots", scale=1 / 0.514444)
    assert_eddy(load_flow(knots), factor=float(of.depth_factor(0.494)))


def test_land_masks_are_carried(flows, tmp_path):
    # ROMS mask_rho and NEMO tmask: the island's centres are not water
    for name in ("roms", "nemo"):
        flow = flows[name]
        grid = of.PlaneGrid(37, 30.0 if name == "roms" else -20.0)
        rows, cols = of._island(37)
        jj, ii = np.meshgrid(np.arange(rows.start, rows.stop), np.arange(cols.start, cols.stop))
        lon, lat = grid.lonlat(ii.ravel(), jj.ravel())
        x, y = flow.frame.geodetic_to_domain(lat, lon)
        assert not flow.valid_at(x, y).any(), name
        snaps = sample(flow)
        assert np.isfinite(snaps.matrix()).all()
    # CMEMS NaN (fill values) over land
    path = tmp_path / "land.nc"
    lat, lon = of.write_cmems(path, land=(slice(5, 12), slice(5, 12)))
    flow = load_flow(path)
    LON_, LAT_ = np.meshgrid(lon[6:11], lat[6:11])
    x, y = flow.frame.geodetic_to_domain(LAT_, LON_)
    assert not flow.valid_at(x, y).any()
    assert flow.valid.sum() < flows["cmems"].valid.sum()


@pytest.mark.parametrize("face_coords", [True, False])
def test_roms_subset_with_equal_rho_u_v_sizes(tmp_path, face_coords):
    path = tmp_path / "roms_sub.nc"
    of.write_roms(path, equal_sizes=True, face_coords=face_coords)
    with xr.open_dataset(path) as ds:
        assert ds.sizes["xi_u"] == ds.sizes["xi_rho"] and ds.sizes["eta_v"] == ds.sizes["eta_rho"]
    assert_eddy(load_flow(path), factor=float(of.depth_factor(100 / 6)))


def test_depth_by_value_nearest_and_interpolated(files):
    flow = load_flow(files["cmems"], depth=10.0)
    assert_eddy(flow, factor=float(of.depth_factor(10.0)))
    assert flow.info["depth"]["used"].startswith("nearest level 1 at 10 m")
    near = load_flow(files["cmems"], depth=35.0)  # nearer 50 than 10
    assert_eddy(near, factor=float(of.depth_factor(50.0)))
    mid = load_flow(files["cmems"], depth=30.0, depth_method="interpolate")
    expected = 0.5 * (of.depth_factor(10.0) + of.depth_factor(50.0))
    assert_eddy(mid, factor=float(expected))
    assert "interpolated between levels at 10 m and 50 m" in mid.info["depth"]["used"]
    with pytest.raises(FlowDataError, match=r"outside the levels' range \[0.494, 50\] m"):
        load_flow(files["cmems"], depth=80.0, depth_method="interpolate")


def test_roms_depth_by_value_on_s_levels(files):
    # h = 100 m, Vtransform 2, Cs_r = s_rho: levels at 83.3, 50 and 16.7 m in every column
    flow = load_flow(files["roms"], depth=50.0)
    assert_eddy(flow, factor=float(of.depth_factor(50.0)))
    depth = 100 / 3  # halfway between 16.7 and 50
    mid = load_flow(files["roms"], depth=depth, depth_method="interpolate")
    expected = 0.5 * (of.depth_factor(100 / 6) + of.depth_factor(50.0))
    assert_eddy(mid, factor=float(expected))
    with pytest.raises(FlowDataError, match="150 m is below the sea floor everywhere"):
        load_flow(files["roms"], depth=150.0)  # h = 100 m


def test_time_window_keeps_absolute_times(files):
    flow = load_flow(files["hycom"], time=["2016-02-01T06:00", "2016-02-01T18:00"])
    assert flow.n_snapshots == 5 and flow.t[0] == 0.0
    assert flow.epoch == "2016-02-01T06:00:00Z"
    x, y = flow.frame.geodetic_to_domain(LAT, LON)
    e, n = flow.frame.flow_to_east_north(*flow.velocity(x, y, 0.0), x, y)
    ee, nn = of.eddy(LAT, LON, 6 * 3600.0)  # flow time 0 is 06:00 in the file
    np.testing.assert_allclose(e, ee, atol=TOL)
    np.testing.assert_allclose(n, nn, atol=TOL)
    with pytest.raises(FlowDataError, match=r"holds 1 of the file's 9 snapshots"):
        load_flow(files["hycom"], time=["2016-02-01T05:00", "2016-02-01T07:00"])


def test_region_subset(files, flows):
    bbox = [-70.2, -69.7, 39.8, 40.25]
    flow = load_flow(files["cmems"], bbox=bbox)
    assert flow.valid.sum() < flows["cmems"].valid.sum() / 2
    xx, yy = np.meshgrid(flow.x, flow.y)
    lat, lon = flow.frame.domain_to_geodetic(xx[flow.valid], yy[flow.valid])
    assert (lon >= bbox[0] - 0.01).all() and (lon <= bbox[1] + 0.01).all()
    assert (lat >= bbox[2] - 0.01).all() and (lat <= bbox[3] + 0.01).all()
    inside = (bbox[0] + 0.05 < LON) & (bbox[1] - 0.05 > LON) & (LAT > 39.85) & (LAT < 40.2)
    assert_eddy(flow, factor=float(of.depth_factor(0.494)), lat=LAT[inside], lon=LON[inside])
    # the same region of HYCOM's 0..360 longitudes
    hy = load_flow(files["hycom"], bbox=bbox)
    assert hy.valid.sum() == pytest.approx(flow.valid.sum(), rel=0.1)
    with pytest.raises(FlowDataError, match="holds no grid point"):
        load_flow(files["cmems"], bbox=[10.0, 11.0, 39.8, 40.2])


def test_projected_grid_kept_in_its_projection_where_true_to_scale(tmp_path):
    """Near its standard parallel a polar-stereographic grid is used as it is."""
    centre = (75.0, -30.0)
    path = tmp_path / "arctic.nc"
    of.write_polar(path, centre=centre, standard_parallel=75.0)
    flow = load_flow(path)
    assert flow.info["plane"]["regridded"] is False
    assert "+proj=stere" in flow.frame.crs or "Stereographic" in flow.frame.crs
    with xr.open_dataset(path) as ds:
        assert flow.x.size == ds.sizes["x"]
        np.testing.assert_allclose(flow.x, (ds.x.values - ds.x.values[0]) * 1000, atol=1e-6)
    lat = centre[0] + np.array([0.2, -0.15, 0.0, 0.3])
    lon = centre[1] + np.array([0.0, 0.4, -0.6, 0.5])
    assert_eddy(flow, lat=lat, lon=lon, centre=centre)


def test_several_files_as_one_record_and_lazy(tmp_path, files, flows):
    for k, part in enumerate((of.TIMES[:5], of.TIMES[5:])):
        of.write_hycom(tmp_path / f"hycom_{k}.nc", times=part)
    both = load_flow(str(tmp_path / "hycom_*.nc"))
    assert both.n_snapshots == 9 and not both.lazy
    ref = flows["hycom"]
    x, y = ref.frame.geodetic_to_domain(LAT, LON)
    for t in TIMES:
        np.testing.assert_allclose(both.velocity(x, y, t), ref.velocity(x, y, t), atol=1e-12)
    lazy = load_flow(files["hycom"], load="lazy")
    assert lazy.lazy and hasattr(lazy.u, "dask")
    for t in TIMES:
        np.testing.assert_allclose(lazy.velocity(x, y, t), ref.velocity(x, y, t), atol=1e-12)
    snaps, eager = sample(lazy), sample(ref)
    assert snaps.lazy and not eager.lazy
    X = snaps.lazy_matrix()
    assert X.shape == eager.matrix().shape
    np.testing.assert_allclose(X.compute(), eager.matrix(), atol=1e-12)
    np.testing.assert_allclose(snaps.matrix(), eager.matrix(), atol=1e-12)


@pytest.mark.parametrize(
    ("change", "options", "message"),
    [
        (
            lambda ds: ds.uo.attrs.pop("units"),
            {},
            "'uo' has no units attribute; set "
            r"\[flow\] velocity_units",
        ),
        (
            lambda ds: ds.uo.attrs.update(units="bogus"),
            {},
            "'uo' has units 'bogus', which are not known",
        ),
        (lambda ds: ds.uo.attrs.update(units="m"), {}, r"'uo' has units 'm' .* not a velocity"),
        (lambda ds: ds.vo.attrs.update(units="cm/s"), {}, "'uo' is in 'm s-1' but 'vo' in"),
    ],
)
def test_bad_units_are_refused_naming_the_variable(files, tmp_path, change, options, message):
    path = tmp_path / "bad.nc"
    with xr.open_dataset(files["cmems"]) as ds:
        ds = ds.load()
    change(ds)
    ds.to_netcdf(path)
    with pytest.raises(FlowDataError, match=message) as info:
        load_flow(path, **options)
    assert str(info.value).startswith(str(path))


def test_units_the_user_gives(files, tmp_path):
    with xr.open_dataset(files["polar"]) as ds:
        ds = ds.load()
    for var in ("u", "v", "x"):
        ds[var].attrs.pop("units")
    ds.time.encoding.clear()
    ds = ds.assign_coords(time=("time", np.arange(9) * 3.0))  # hours, without units
    path = tmp_path / "nounits.nc"
    ds.to_netcdf(path)
    with pytest.raises(FlowDataError, match=r"'u' has no units attribute"):
        load_flow(path)
    with pytest.raises(FlowDataError, match=r"'x' has no units attribute; set \[flow\] length"):
        load_flow(path, velocity_units="m/s")
    with pytest.raises(FlowDataError, match=r"'time' has no units attribute; set \[flow\] time"):
        load_flow(path, velocity_units="m/s", length_units="km")
    flow = load_flow(path, velocity_units="m/s", length_units="km", time_units="hours")
    assert flow.epoch is None and flow.t[1] == pytest.approx(3 * 3600.0)
    assert_eddy(flow)
    dated = load_flow(
        path, velocity_units="m/s", length_units="km", time_units="hours since 2016-02-01"
    )
    assert dated.epoch == "2016-02-01T00:00:00Z"


def test_grid_relative_velocities_without_a_standard_name_need_the_user(files, tmp_path):
    with xr.open_dataset(files["nemo"]) as ds:
        ds = ds.load()
    for var in ("uo", "vo"):
        ds[var].attrs.pop("standard_name")
    path = tmp_path / "nemo_nostd.nc"
    ds.to_netcdf(path)
    with pytest.raises(
        FlowDataError,
        match=r"grid turns by up to 2\d.\d deg; set \[flow\] "
        "velocity_axes",
    ):
        load_flow(path)
    assert_eddy(load_flow(path, velocity_axes="grid"), factor=float(of.depth_factor(0.5)))


def test_short_record_reports_its_length(tmp_path):
    path = tmp_path / "short.nc"
    of.write_hycom(path, times=pd.date_range("2016-02-01", periods=5, freq="24h"))
    flow = load_flow(path)
    assert flow.n_snapshots == 5
    assert flow.info["time"]["record_seconds"] == pytest.approx(4 * 86400.0)
    assert flow.info["time"]["step_seconds"] == pytest.approx(86400.0)
    assert any("5 snapshots" in line and "96 h" in line for line in flow.describe())


# --------------------------------------------------------------------------- properties
#: Units of a plain metric file and their factors to m/s, m and s.
SPEEDS = {"m/s": 1.0, "m s-1": 1.0, "cm/s": 0.01, "km/h": 1 / 3.6, "knot": 1852 / 3600}
LENGTHS = {"m": 1.0, "km": 1000.0}
DURATIONS = {"s": 1.0, "minutes": 60.0, "hours": 3600.0}


@st.composite
def plain_files(draw):
    """A metric file without geography: random grid, units, values and land."""
    nt, ny, nx = draw(st.integers(3, 5)), draw(st.integers(2, 5)), draw(st.integers(2, 5))
    step = draw(st.floats(0.5, 5000))
    values = st.floats(-5, 5, allow_nan=False)
    u = draw(hnp.arrays(float, (nt, ny, nx), elements=values))
    v = draw(hnp.arrays(float, (nt, ny, nx), elements=values))
    land = draw(hnp.arrays(bool, (ny, nx)))
    u[:, land] = np.nan
    units = [draw(st.sampled_from(sorted(d))) for d in (SPEEDS, LENGTHS, DURATIONS)]
    t = np.cumsum(draw(hnp.arrays(float, nt, elements=st.floats(1, 100)))) - 1
    return u, v, step * np.arange(nx), step * np.arange(ny), t, units


def _write_plain(path, u, v, x, y, t, units):
    speed, length, duration = ({"units": w} for w in units)
    xr.Dataset(
        {"u": (("time", "y", "x"), u, speed), "v": (("time", "y", "x"), v, speed)},
        coords={"time": ("time", t, duration), "y": ("y", y, length), "x": ("x", x, length)},
    ).to_netcdf(path)


@settings(max_examples=8)
@given(file=plain_files())
def test_a_plain_file_is_read_in_si_units(tmp_path_factory, file):
    """Any grid, units (pint's factors) and land: the flow is the file's values in m, s and
    m/s, NaN cells land; or, for a file with no water, an error naming it."""
    u, v, x, y, t, units = file
    path = tmp_path_factory.mktemp("nc") / "plain.nc"
    _write_plain(path, u, v, x, y, t, units)
    if np.isnan(u).all(axis=0).all():
        with pytest.raises(FlowDataError, match="NaN"):
            load_flow(path)
        return
    flow = load_flow(path)
    s, m, d = SPEEDS[units[0]], LENGTHS[units[1]], DURATIONS[units[2]]
    np.testing.assert_allclose(flow.x, x * m, rtol=1e-12)
    np.testing.assert_allclose(flow.t, t * d, rtol=1e-12)
    np.testing.assert_array_equal(flow.valid, ~np.isnan(u).any(axis=0))
    np.testing.assert_allclose(flow.u[:, flow.valid], u[:, flow.valid] * s, rtol=1e-12)
    np.testing.assert_allclose(flow.v[:, flow.valid], v[:, flow.valid] * s, rtol=1e-12)


@settings(max_examples=12)
@given(
    file=plain_files(),
    variable=st.sampled_from(["u", "x", "time"]),
    attribute=st.sampled_from(["units", "scale_factor", "add_offset", "_FillValue", "axis"]),
    value=st.one_of(
        st.text(max_size=12), st.floats(), st.integers(-(2**31), 2**31), st.just("x" * 5000)
    ),
)
def test_any_attribute_value_is_read_or_named(tmp_path_factory, file, variable, attribute, value):
    """An attribute of any value (text, NaN, numbers where text belongs): a flow, or an
    error naming the file, never an exception of xarray, pint or numpy."""
    path = tmp_path_factory.mktemp("nc") / "odd.nc"
    _write_plain(path, *file)
    with xr.open_dataset(path, decode_cf=False) as ds:
        ds = ds.load()
    ds[variable].attrs[attribute] = value
    try:
        ds.to_netcdf(path)
    except (ValueError, TypeError, RuntimeError):  # netCDF4 cannot write it: not a file
        assume(False)
    try:
        load_flow(path)
    except FlowDataError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)
        assert len(str(exc)) < 1000
