"""Small synthetic ocean-model files in each convention, written by the tests.

One known eddy (:func:`eddy`: a Gaussian vortex on the ellipsoid plus a uniform current,
its strength varying in time) is sampled at each layout's own points, in its own units and
along its own axes, with pyproj computing positions and directions independently of the
loader. Loading any of them must give the same east/north velocity at the same lat/lon.

Writers take ``times`` (a pandas DatetimeIndex): a short record (e.g. 5 snapshots over 4
days) is ``pd.date_range("2016-02-01", periods=5, freq="24h")``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr
from pyproj import Geod, Transformer

GEOD = Geod(ellps="WGS84")
#: The eddy's centre (lat, lon), radius of the largest speed (m), peak swirl (m/s).
CENTRE = (40.0, -70.0)
RADIUS = 30e3
SWIRL = 0.5
#: Uniform current (east, north) m/s, so that directions are tested, not only speeds.
CURRENT = (0.10, -0.05)
#: Period (s) of the eddy's strength.
PERIOD = 2 * 86400.0
#: Default record: 9 snapshots, 3 hours apart.
TIMES = pd.date_range("2016-02-01", periods=9, freq="3h")
#: Grid spacing (m) and half-width (m) of the synthetic grids.
STEP = 3e3
HALF = 60e3
#: Velocity factor at depth z (m) of the 3-D files.
DECAY = 100.0


def depth_factor(z):
    return np.exp(-np.asarray(z, dtype=float) / DECAY)


def eddy(lat, lon, seconds, centre=CENTRE):
    """Ground velocity (east, north) m/s at (lat, lon) and ``seconds`` since TIMES[0]."""
    lat, lon = np.broadcast_arrays(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float))
    clat, clon = centre
    az, _, dist = GEOD.inv(np.full(lat.shape, clon), np.full(lat.shape, clat), lon, lat)
    r = np.asarray(dist) / RADIUS
    strength = SWIRL * (1 + 0.3 * np.sin(2 * np.pi * np.asarray(seconds) / PERIOD))
    speed = strength * r * np.exp(0.5 * (1 - r**2))
    heading = np.deg2rad(np.asarray(az) - 90.0)  # counter-clockwise about the centre
    return speed * np.sin(heading) + CURRENT[0], speed * np.cos(heading) + CURRENT[1]


def seconds(times) -> np.ndarray:
    return np.asarray((times - TIMES[0]) / pd.Timedelta(1, "s"), dtype=float)


class PlaneGrid:
    """Points ``(i, j)`` of a grid rotated by ``angle`` degrees in an azimuthal equidistant
    plane about ``centre``, as lon/lat (pyproj)."""

    def __init__(self, n: int, angle: float, centre=CENTRE, step=STEP):
        self.n, self.step = n, step
        self.rot = np.deg2rad(angle)
        proj = f"+proj=aeqd +lat_0={centre[0]} +lon_0={centre[1]} +datum=WGS84 +units=m"
        self.inverse = Transformer.from_crs(proj, "EPSG:4326", always_xy=True)

    def lonlat(self, i, j):
        a = (np.asarray(i, dtype=float) - (self.n - 1) / 2) * self.step
        b = (np.asarray(j, dtype=float) - (self.n - 1) / 2) * self.step
        c, s = np.cos(self.rot), np.sin(self.rot)
        return self.inverse.transform(c * a - s * b, s * a + c * b)

    def angle(self, i, j):
        """Radians from east of the grid's i direction at (i, j) (geodesic azimuth)."""
        lon0, lat0 = self.lonlat(np.asarray(i) - 0.5, j)
        lon1, lat1 = self.lonlat(np.asarray(i) + 0.5, j)
        az, _, _ = GEOD.inv(lon0, lat0, lon1, lat1)
        return np.deg2rad(90.0 - np.asarray(az))


def _grid_components(e, n, a_u, a_v):
    """East/north -> components along the grid's i axis (angle a_u) and j axis (a_v + 90)."""
    return e * np.cos(a_u) + n * np.sin(a_u), -e * np.sin(a_v) + n * np.cos(a_v)


def _snapshots(lat, lon, times, levels=None, centre=CENTRE):
    """(e, n) shaped (T[, Z], ...) of the eddy at the points, times and depth levels."""
    t = seconds(times)[(slice(None),) + (None,) * np.ndim(lat)]
    e, n = eddy(lat[None], lon[None], t, centre=centre)
    if levels is None:
        return e, n
    f = depth_factor(levels)[(None, slice(None)) + (None,) * np.ndim(lat)]
    return e[:, None] * f, n[:, None] * f


def write_cmems(path, times=TIMES, units="m s-1", scale=1.0, land=None, depths=(0.494, 10, 50)):
    """CMEMS: uo/vo (time, depth, latitude, longitude) on 1-D lon/lat, time in hours since
    1950, float32 with a fill value; ``land`` a (lat slice, lon slice) of NaN."""
    clat, clon = CENTRE
    dlat = np.rad2deg(STEP / 6.371e6)
    dlon = dlat / np.cos(np.deg2rad(clat))
    k = int(HALF / STEP)
    lat = clat + dlat * np.arange(-k, k + 1)
    lon = clon + dlon * np.arange(-k, k + 1)
    LON, LAT = np.meshgrid(lon, lat)
    e, n = _snapshots(LAT, LON, times, np.asarray(depths))
    e, n = (scale * e).astype(np.float32), (scale * n).astype(np.float32)
    if land is not None:
        e[..., land[0], land[1]] = np.nan
        n[..., land[0], land[1]] = np.nan
    dims = ("time", "depth", "latitude", "longitude")
    ds = xr.Dataset(
        {
            "uo": (dims, e, {"standard_name": "eastward_sea_water_velocity", "units": units}),
            "vo": (dims, n, {"standard_name": "northward_sea_water_velocity", "units": units}),
        },
        coords={
            "time": ("time", times),
            "depth": ("depth", np.asarray(depths, float), {"units": "m", "positive": "down"}),
            "latitude": ("latitude", lat, {"units": "degrees_north"}),
            "longitude": ("longitude", lon, {"units": "degrees_east"}),
        },
    )
    enc = {"_FillValue": -32767.0}
    ds.to_netcdf(
        path,
        encoding={"uo": enc, "vo": enc, "time": {"units": "hours since 1950-01-01"}},
    )
    return lat, lon


def write_hycom(path, times=TIMES):
    """HYCOM: water_u/water_v (time, depth, lat, lon), lon in 0..360, lat north to south,
    time numbers in "hours since 2000-01-01 00:00:00", two depth levels."""
    clat, clon = CENTRE
    dlat = np.rad2deg(STEP / 6.371e6)
    dlon = dlat / np.cos(np.deg2rad(clat))
    k = int(HALF / STEP)
    lat = (clat + dlat * np.arange(-k, k + 1))[::-1]
    lon = (clon + dlon * np.arange(-k, k + 1)) % 360
    LON, LAT = np.meshgrid(lon, lat)
    e, n = _snapshots(LAT, LON, times, np.array([0.0, 2.0]))
    hours = (times - pd.Timestamp("2000-01-01")) / pd.Timedelta(1, "h")
    dims = ("time", "depth", "lat", "lon")
    ds = xr.Dataset(
        {
            "water_u": (dims, e, {"standard_name": "eastward_sea_water_velocity", "units": "m/s"}),
            "water_v": (dims, n, {"standard_name": "northward_sea_water_velocity", "units": "m/s"}),
        },
        coords={
            "time": (
                "time",
                np.asarray(hours, float),
                {"units": "hours since 2000-01-01 00:00:00"},
            ),
            "depth": ("depth", [0.0, 2.0], {"units": "m", "positive": "down"}),
            "lat": ("lat", lat, {"units": "degrees_north"}),
            "lon": ("lon", lon, {"units": "degrees_east"}),
        },
    )
    ds.to_netcdf(path)


def _island(n):
    """A block of land in the grid's south-west quarter (rows, columns of centres)."""
    return slice(n // 5, n // 5 + 4), slice(n // 5, n // 5 + 5)


def write_roms(path, times=TIMES, angle=30.0, equal_sizes=False, face_coords=True, n=37):
    """ROMS his: u on (eta_u, xi_u), v on (eta_v, xi_v), lon/lat_rho, angle, masks (land 0,
    velocities 0 there), 3 s-levels (Vtransform 2, h = 100 m, Cs_r = s_rho), ocean_time
    in seconds since 2016-01-01. ``equal_sizes``: a subset cut with equal rho/u/v sizes."""
    g = PlaneGrid(n, angle)
    i, j = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    lon_r, lat_r = g.lonlat(i, j)
    iu, ju = i[:, :-1] + 0.5, j[:, :-1]
    iv, jv = i[:-1, :], j[:-1, :] + 0.5
    lon_u, lat_u = g.lonlat(iu, ju)
    lon_v, lat_v = g.lonlat(iv, jv)
    s_rho = np.array([-5 / 6, -0.5, -1 / 6])
    h, hc = 100.0, 10.0
    z = h * (hc * s_rho + h * s_rho) / (hc + h)  # Vtransform 2 with Cs_r = s_rho
    eu, nu = _snapshots(lat_u, lon_u, times, -z)
    ev, nv = _snapshots(lat_v, lon_v, times, -z)
    a_u = g.angle(iu, ju)
    a_v = g.angle(iv, jv)
    u, _ = _grid_components(eu, nu, a_u, a_u)
    _, v = _grid_components(ev, nv, a_v, a_v)
    mask = np.ones((n, n))
    mask[_island(n)] = 0
    mask_u = mask[:, :-1] * mask[:, 1:]
    mask_v = mask[:-1, :] * mask[1:, :]
    u, v = u * mask_u, v * mask_v
    arrays = {
        "lon_rho": lon_r,
        "lat_rho": lat_r,
        "mask_rho": mask,
        "angle": g.angle(i, j),
        "lon_u": lon_u,
        "lat_u": lat_u,
        "mask_u": mask_u,
        "lon_v": lon_v,
        "lat_v": lat_v,
        "mask_v": mask_v,
        "u": u,
        "v": v,
    }
    if equal_sizes:  # ncks -d xi_rho,1,n-2 -d xi_u,1,n-2 ... (the same index ranges)
        inner = slice(1, -1)
        for key in ("lon_rho", "lat_rho", "mask_rho", "angle"):
            arrays[key] = arrays[key][inner, inner]
        for key in ("lon_u", "lat_u", "mask_u"):
            arrays[key] = arrays[key][inner, 1:]
        for key in ("lon_v", "lat_v", "mask_v"):
            arrays[key] = arrays[key][1:, inner]
        arrays["u"] = arrays["u"][..., inner, 1:]
        arrays["v"] = arrays["v"][..., 1:, inner]
    rho, ud, vd = ("eta_rho", "xi_rho"), ("eta_u", "xi_u"), ("eta_v", "xi_v")
    deg = {"lon": {"units": "degree_east"}, "lat": {"units": "degree_north"}}
    data = {
        "u": (("ocean_time", "s_rho", *ud), arrays["u"], {"units": "meter second-1"}),
        "v": (("ocean_time", "s_rho", *vd), arrays["v"], {"units": "meter second-1"}),
        "lon_rho": (rho, arrays["lon_rho"], deg["lon"]),
        "lat_rho": (rho, arrays["lat_rho"], deg["lat"]),
        "mask_rho": (rho, arrays["mask_rho"]),
        "angle": (rho, arrays["angle"], {"units": "radians"}),
        "mask_u": (ud, arrays["mask_u"]),
        "mask_v": (vd, arrays["mask_v"]),
        "h": (rho, np.full(arrays["lon_rho"].shape, h), {"units": "meter"}),
        "hc": ((), hc),
        "Cs_r": (("s_rho",), s_rho),
        "Vtransform": ((), 2),
    }
    if face_coords:
        for key, dims, kind in (
            ("lon_u", ud, "lon"),
            ("lat_u", ud, "lat"),
            ("lon_v", vd, "lon"),
            ("lat_v", vd, "lat"),
        ):
            data[key] = (dims, arrays[key], deg[kind])
    secs = (times - pd.Timestamp("2016-01-01")) / pd.Timedelta(1, "s")
    ds = xr.Dataset(
        data,
        coords={
            "ocean_time": (
                "ocean_time",
                np.asarray(secs, float),
                {"units": "seconds since 2016-01-01"},
            ),
            "s_rho": ("s_rho", s_rho, {"positive": "up", "standard_name": "ocean_s_coordinate_g2"}),
        },
    )
    ds.to_netcdf(path)
    return g


def write_nemo(path, times=TIMES, angle=-20.0, n=37):
    """NEMO: uo on U points (i + 1/2), vo on V points (j + 1/2), along the grid
    (sea_water_x/y_velocity), dims (time_counter, depthu|depthv, y, x), nav_lon/nav_lat on
    the T points, tmask (z, y, x) with an island, 0 on land faces."""
    g = PlaneGrid(n, angle)
    i, j = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    lon_t, lat_t = g.lonlat(i, j)
    lon_u, lat_u = g.lonlat(i + 0.5, j)
    lon_v, lat_v = g.lonlat(i, j + 0.5)
    levels = np.array([0.5, 10.0])
    eu, nu = _snapshots(lat_u, lon_u, times, levels)
    ev, nv = _snapshots(lat_v, lon_v, times, levels)
    a_u, a_v = g.angle(i + 0.5, j), g.angle(i, j + 0.5)
    uo, _ = _grid_components(eu, nu, a_u, a_u)
    _, vo = _grid_components(ev, nv, a_v, a_v)
    tmask = np.ones((n, n))
    tmask[_island(n)] = 0
    umask = np.zeros((n, n))
    umask[:, :-1] = tmask[:, :-1] * tmask[:, 1:]
    vmask = np.zeros((n, n))
    vmask[:-1, :] = tmask[:-1, :] * tmask[1:, :]
    uo, vo = uo * umask, vo * vmask
    secs = (times - pd.Timestamp("1900-01-01")) / pd.Timedelta(1, "s")
    ds = xr.Dataset(
        {
            "uo": (
                ("time_counter", "depthu", "y", "x"),
                uo,
                {"standard_name": "sea_water_x_velocity", "units": "m/s"},
            ),
            "vo": (
                ("time_counter", "depthv", "y", "x"),
                vo,
                {"standard_name": "sea_water_y_velocity", "units": "m/s"},
            ),
            "nav_lon": (("y", "x"), lon_t, {"units": "degrees_east"}),
            "nav_lat": (("y", "x"), lat_t, {"units": "degrees_north"}),
            "tmask": (("z", "y", "x"), np.stack([tmask, tmask])),
        },
        coords={
            "time_counter": (
                "time_counter",
                np.asarray(secs, float),
                {"units": "seconds since 1900-01-01"},
            ),
            "depthu": ("depthu", levels, {"units": "m", "positive": "down"}),
            "depthv": ("depthv", levels, {"units": "m", "positive": "down"}),
        },
    )
    ds.to_netcdf(path)
    return g


POLAR = {
    "grid_mapping_name": "polar_stereographic",
    "straight_vertical_longitude_from_pole": -45.0,
    "latitude_of_projection_origin": 90.0,
    "standard_parallel": 70.0,
    "false_easting": 0.0,
    "false_northing": 0.0,
    "semi_major_axis": 6378137.0,
    "inverse_flattening": 298.257223563,
}


def write_polar(path, times=TIMES, centre=CENTRE, standard_parallel=70.0):
    """A polar-stereographic grid in km (projection_x/y_coordinate, grid_mapping) with
    velocities along its axes (x_sea_water_velocity), centred on the eddy at ``centre``."""
    attrs = dict(POLAR, standard_parallel=standard_parallel)
    proj = (
        f"+proj=stere +lat_0=90 +lat_ts={standard_parallel} +lon_0=-45 +x_0=0 +y_0=0 "
        "+ellps=WGS84 +units=m"
    )
    fwd = Transformer.from_crs("EPSG:4326", proj, always_xy=True)
    inv = Transformer.from_crs(proj, "EPSG:4326", always_xy=True)
    cx, cy = fwd.transform(centre[1], centre[0])
    k = int(HALF / STEP)
    x = cx + STEP * np.arange(-k, k + 1)
    y = cy + STEP * np.arange(-k, k + 1)
    X, Y = np.meshgrid(x, y)
    lon, lat = inv.transform(X, Y)
    e, n = _snapshots(lat, lon, times, centre=centre)
    theta = np.deg2rad(lon - attrs["straight_vertical_longitude_from_pole"])
    ux = e * np.cos(theta) - n * np.sin(theta)  # north polar: east is (cos, sin)(lon - lon0)
    uy = e * np.sin(theta) + n * np.cos(theta)
    dims = ("time", "y", "x")
    common = {"units": "m s-1", "grid_mapping": "crs"}
    ds = xr.Dataset(
        {
            "u": (dims, ux, {**common, "standard_name": "x_sea_water_velocity"}),
            "v": (dims, uy, {**common, "standard_name": "y_sea_water_velocity"}),
            "crs": ((), 0, attrs),
        },
        coords={
            "time": ("time", times),
            "x": ("x", x / 1000, {"units": "km", "standard_name": "projection_x_coordinate"}),
            "y": ("y", y / 1000, {"units": "km", "standard_name": "projection_y_coordinate"}),
        },
    )
    ds.to_netcdf(path)
