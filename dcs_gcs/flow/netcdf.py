"""Ocean-model NetCDF files (CMEMS, HYCOM, ROMS, NEMO, projected grids) as metric flows.

:func:`load_netcdf` reads one file, or several as one record (``xarray.open_mfdataset``),
and returns a :class:`~dcs_gcs.flow.GriddedFlow` in metres, seconds and m/s whose ``frame``
is the file's geography. What it does, in order:

1. **Variables.** The velocity pair by CF ``standard_name`` (eastward / northward, or
   ``sea_water_x_velocity`` / ``x_sea_water_velocity`` along the grid), else by name
   (``uo``/``vo``, ``water_u``/``water_v``, ``u``/``v``, ...), or as ``[flow] velocity``
   says. Axes and coordinates are found by cf_xarray (CF attributes, then its name guesses).
2. **Subsets.** The time window (``[flow] time``, absolute times), the depth (``[flow]
   depth`` by value, nearest level or interpolated, else the surface; see
   :mod:`dcs_gcs.flow.vertical`) and the region (``[flow] bbox`` in lon/lat).
3. **Staggering.** ROMS (``xi_u``/``eta_v`` dimensions) and NEMO (``depthu``/``depthv``)
   C-grid velocities are averaged to the cell centres with their land masks
   (:mod:`dcs_gcs.flow.cgrid`); ``mask_rho``/``tmask``/``mask``, NaN and fill values mark
   land.
4. **Units.** Velocities, projected axes and relative times are converted by pint
   (:mod:`dcs_gcs.flow.units`); missing or unknown units are refused unless the spec says.
5. **Directions.** Grid-relative velocities are rotated to east/north by ROMS ``angle``, by
   the grid's own direction (curvilinear lon/lat) or by the projection's axes.
6. **The plane.** A projected grid whose projection is true to scale over the domain
   (within ``MAX_SCALE_ERROR``) is kept as it is, in its own projection; any other grid
   (lon/lat, curvilinear, a projection off-scale there) is interpolated linearly
   (:mod:`dcs_gcs.flow.regrid`) onto a square grid of the data's own resolution in an
   azimuthal equidistant projection centred on the data, so that the domain's metres are
   ground metres to ``(d / R)**2 / 6`` (0.4 % at 1000 km from the centre).

Data over ``LAZY_ABOVE_BYTES`` (or ``[flow] load = "lazy"``) stays on disk as dask arrays in
time chunks of about ``CHUNK_BYTES``; every step above is then lazy.
"""

from __future__ import annotations

import glob
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from dcs_gcs.errors import FlowDataError, shown
from dcs_gcs.flow import cgrid, vertical
from dcs_gcs.flow.gridded import MIN_SNAPSHOTS, GriddedFlow, check_axis
from dcs_gcs.flow.options import LoadOptions
from dcs_gcs.flow.regrid import Regridder
from dcs_gcs.flow.units import conversion, is_degrees
from dcs_gcs.geo import GeoFrame

#: Velocity variable pairs tried by name when no standard_name says.
VELOCITY_NAMES = (
    ("uo", "vo"),
    ("water_u", "water_v"),
    ("u", "v"),
    ("ugos", "vgos"),
    ("uvel", "vvel"),
    ("U", "V"),
)
#: Data larger than this (u and v as float64) is loaded lazily by default.
LAZY_ABOVE_BYTES = 2 << 30
#: Size of one time chunk of lazily loaded data.
CHUNK_BYTES = 64 << 20
#: A projected grid is kept in its own projection when its scale is this true over the domain.
MAX_SCALE_ERROR = 0.005
#: Grid rotation below which velocities need not be told east/north from grid-relative.
UNROTATED = np.deg2rad(0.5)


def load_netcdf(source: str | Path | Sequence[str | Path], **options: Any) -> GriddedFlow:
    """A metric flow from one NetCDF file, a glob pattern or a list of files (one record).

    ``options`` are :class:`LoadOptions` fields. Raises :class:`FlowDataError` naming the
    file, the variable and the spec key for anything it cannot read or convert.
    """
    paths = _paths(source)
    where = str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} files)"
    try:
        opts = LoadOptions(**options)
    except TypeError as exc:
        raise FlowDataError(f"{where}: {exc}") from None
    bad = opts.problems()
    if bad:
        key, what, value = bad[0]
        raise FlowDataError(f"{where}: flow.{key} must be {what}, got {value!r}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # the libraries' warnings go into the flow's info
        ds = _open(paths, where)
        try:
            flow = _Reader(ds, opts, where, caught).read()
        except BaseException:
            ds.close()
            raise
    if not flow.lazy:
        ds.close()
    return flow


def _paths(source) -> list[Path]:
    if isinstance(source, str | Path):
        text = str(source)
        if any(c in text for c in "*?["):
            found = sorted(glob.glob(text))
            if not found:
                raise FlowDataError(f"{text}: no file matches this pattern")
            return [Path(p) for p in found]
        return [Path(text)]
    paths = [Path(p) for p in source]
    if not paths:
        raise FlowDataError("no flow files given")
    return paths


def _open(paths: list[Path], where: str) -> xr.Dataset:
    for path in paths:
        if not path.exists():
            raise FlowDataError(f"{path}: no such file")
    try:
        if len(paths) == 1:
            ds = xr.open_dataset(paths[0], decode_timedelta=False)
        else:
            ds = xr.open_mfdataset(
                paths,
                combine="by_coords",
                data_vars="minimal",
                coords="minimal",
                compat="override",
                decode_timedelta=False,
            )
    except Exception as exc:  # xarray raises many types for unreadable files
        raise FlowDataError(f"{where}: not a readable NetCDF file ({exc})") from None
    _check_packing(ds, where)
    return ds


#: CF attributes by which xarray decodes a variable's stored values (numbers, each).
PACKING = ("scale_factor", "add_offset", "_FillValue", "missing_value")


def _check_packing(ds: xr.Dataset, where: str) -> None:
    """Refuse a variable whose packing attributes are not numbers (xarray would fail on
    them, in any of a dozen ways, only when the values are read)."""
    for name, var in ds.variables.items():
        for key in PACKING:
            if key not in var.encoding:
                continue
            value = np.asarray(var.encoding[key])
            if value.dtype.kind not in "biuf" or value.ndim > 1:
                ds.close()
                raise FlowDataError(
                    f"{where}: '{name}' has {key} = {shown(var.encoding[key])}, not a number"
                )


@dataclass
class _Grid:
    """The horizontal layout after staggering: centre positions, masks, grid angle."""

    kind: str  #: "lonlat", "curvilinear", "projected", "plane"
    ydim: str
    xdim: str
    lon: np.ndarray | None = None  #: (ny, nx) degrees, or None without geography
    lat: np.ndarray | None = None
    x: np.ndarray | None = None  #: (nx,) metres (projected, plane) or domain units
    y: np.ndarray | None = None
    crs: str = ""
    mask: np.ndarray | None = None  #: (ny, nx) True on water
    angle: np.ndarray | None = None  #: (ny, nx) radians of the grid's x axis from east
    dimensionless: bool = False  #: x, y in domain units ("1")
    notes: list[str] = field(default_factory=list)


class _Reader:
    """One pass over an opened dataset; :meth:`read` returns the flow."""

    def __init__(self, ds: xr.Dataset, opts: LoadOptions, where: str, caught: list | None = None):
        self.ds, self.opts, self.where = ds, opts, where
        #: Warnings of the libraries while reading (recorded, then listed in the flow's info).
        self.caught = caught if caught is not None else []
        import cf_xarray  # noqa: F401  (registers the .cf accessor)

        small = [n for n in ds.data_vars if ds[n].ndim <= 2]
        self.meta = ds.set_coords(small).cf.guess_coord_axis()
        self.summary: list[str] = []
        self.info: dict[str, Any] = {}

    # ------------------------------------------------------------------ the steps
    def read(self) -> GriddedFlow:
        ds, opts, where = self.ds, self.opts, self.where
        east, north, axes = self._velocity_names()
        u, v = ds[east], ds[north]
        for name, var in ((east, u), (north, v)):
            if not np.issubdtype(var.dtype, np.number) or np.issubdtype(
                var.dtype, np.complexfloating
            ):
                raise FlowDataError(f"{where}: '{name}' holds {var.dtype}, not numbers")
        speed = conversion(east, u.attrs.get("units"), "velocity", where, opts.velocity_units)
        other = conversion(north, v.attrs.get("units"), "velocity", where, opts.velocity_units)
        if other.factor != speed.factor:
            raise FlowDataError(
                f"{where}: '{east}' is in {shown(speed.units)} but '{north}' in "
                f"{shown(other.units)}"
            )
        self.info["variables"] = [east, north]
        self.info["units"] = {"velocity": speed.describe()}
        if speed.factor != 1.0:
            self.summary.append(f"velocities in {speed.units!r}, x {speed.factor:g} to m/s")
        tdim = self._time_dim(u)
        if tdim not in v.dims:
            raise FlowDataError(f"{where}: '{north}' has no time dimension '{tdim}'")
        (zu, hu), (zv, hv) = self._split(u, tdim, east), self._split(v, tdim, north)
        for name, var, dims in ((east, u, (zu, *hu)), (north, v, (zv, *hv))):
            for dim in dims:
                if dim is not None and var.sizes[dim] < (1 if dim in (zu, zv) else 2):
                    raise FlowDataError(
                        f"{where}: '{name}' has {var.sizes[dim]} point(s) along '{dim}', too "
                        "few for a flow"
                    )
            if var.sizes[tdim] < MIN_SNAPSHOTS:
                raise FlowDataError(
                    f"{where}: '{name}' has {var.sizes[tdim]} snapshot(s) along '{tdim}', at "
                    f"least {MIN_SNAPSHOTS} are needed"
                )
        u, v = self._decode_time(u, tdim), self._decode_time(v, tdim)
        u, v = self._time_window(u, v, tdim)
        layout = self._layout(u, v, hu, hv, zu, zv, east, north)
        s_levels = zu is not None and vertical.is_s_coordinate(ds, zu)
        depth_later = s_levels and opts.depth is not None
        choice = None
        if zu is not None and not depth_later:
            u, v, choice = self._z_level(u, v, zu, zv)
        lazy = self._lazy(u)
        u, v = (self._chunk(w, tdim) if lazy else w.load() for w in (u, v))
        grid, u, v = self._stagger(layout, u, v, hu, hv, choice)
        if depth_later:
            u, v, choice = self._s_depth(u, v, zu)
        self.info["depth"] = None if choice is None else choice.to_dict()
        if choice is not None:
            self.summary.append(f"depth: {choice.used}")
            if choice.distance > max(1.0, 0.1 * (choice.requested or 0.0)):
                self.info.setdefault("warnings", []).append(
                    f"the level nearest to flow.depth = {choice.requested:g} m is "
                    f"{choice.distance:.3g} m away from it"
                )
        u = u.transpose(tdim, grid.ydim, grid.xdim)
        v = v.transpose(tdim, grid.ydim, grid.xdim)
        t, epoch = self._times(u[tdim], tdim)
        grid, u, v = self._region(grid, u, v)
        ue, vn = self._east_north(grid, u.data * speed.factor, v.data * speed.factor, axes, east)
        return self._flow(grid, t, ue, vn, epoch, speed.dimensionless)

    # ------------------------------------------------------------------ variables
    def _velocity_names(self) -> tuple[str, str, str]:
        """East (or x) and north (or y) variable names and their axes ('east-north',
        'grid' or 'auto' when nothing says)."""
        ds, opts = self.ds, self.opts
        if opts.velocity:
            missing = [n for n in opts.velocity if n not in ds.data_vars]
            if missing:
                raise FlowDataError(
                    f"{self.where}: flow.velocity names {missing[0]!r}, which is not in the "
                    f"file (variables: {sorted(ds.data_vars)})"
                )
            east, north = opts.velocity
            return east, north, self._axes_of(east)
        found: dict[str, str] = {}
        for name, var in ds.data_vars.items():
            std = str(var.attrs.get("standard_name", ""))
            if "sea_water" not in std or "velocity" not in std:
                continue
            for key, words in (
                ("east", ("eastward",)),
                ("north", ("northward",)),
                ("x", ("sea_water_x_", "x_sea_water")),
                ("y", ("sea_water_y_", "y_sea_water")),
            ):
                if any(w in std for w in words) and "upward" not in std:
                    found.setdefault(key, name)
        if "east" in found and "north" in found:
            return found["east"], found["north"], "east-north"
        if "x" in found and "y" in found:
            return found["x"], found["y"], "grid"
        for east, north in VELOCITY_NAMES:
            if east in ds.data_vars and north in ds.data_vars:
                return east, north, self._axes_of(east)
        raise FlowDataError(
            f"{self.where}: no velocity variables: expected standard_name "
            "'eastward_sea_water_velocity' / 'northward_sea_water_velocity' (or "
            "'sea_water_x_velocity' / 'sea_water_y_velocity'), variables "
            f"{' / '.join(VELOCITY_NAMES[0])} or {' / '.join(VELOCITY_NAMES[2])}, or "
            f'[flow] velocity = ["U", "V"]; found {sorted(ds.data_vars) or "none"}'
        )

    def _axes_of(self, name: str) -> str:
        std = str(self.ds[name].attrs.get("standard_name", ""))
        if "eastward" in std or "northward" in std:
            return "east-north"
        if "_x_" in std or std.startswith("x_") or "xi_u" in self.ds[name].dims:
            return "grid"
        return "auto"

    def _time_dim(self, var: xr.DataArray) -> str:
        axes = self.meta.cf.axes.get("T", []) + self.meta.cf.coordinates.get("time", [])
        for dim in var.dims:
            if dim in axes or dim.lower() in ("time", "t", "ocean_time", "time_counter"):
                return dim
        for dim in var.dims:
            if dim in self.ds.variables and np.issubdtype(self.ds[dim].dtype, np.datetime64):
                return dim
        raise FlowDataError(
            f"{self.where}: '{var.name}' has dimensions {var.dims}, none of them time "
            "(a CF time axis, or named time / ocean_time / time_counter / t)"
        )

    def _split(self, var: xr.DataArray, tdim: str, name: str) -> tuple[str | None, tuple]:
        """``(vertical dim or None, (y dim, x dim))`` of a velocity variable."""
        others = [d for d in var.dims if d != tdim]
        if len(others) < 2:
            raise FlowDataError(
                f"{self.where}: '{name}' has dimensions {var.dims}; expected time, an "
                "optional depth and two horizontal dimensions"
            )
        if len(others) > 3:
            raise FlowDataError(
                f"{self.where}: cannot reduce extra dimension(s) {others[:-3]} of '{name}'"
            )
        return (others[0] if len(others) == 3 else None), tuple(others[-2:])

    # ------------------------------------------------------------------ time
    def _decode_time(self, var: xr.DataArray, tdim: str) -> xr.DataArray:
        """Numeric times with ``since`` in their units (the file's or ``[flow] time_units``)
        as datetimes."""
        coord = self.ds[tdim] if tdim in self.ds.variables else None
        if coord is None:
            raise FlowDataError(f"{self.where}: time dimension '{tdim}' has no values")
        if not np.issubdtype(coord.dtype, np.number):
            return var
        units = self.opts.time_units or str(coord.attrs.get("units", ""))
        if "since" not in units:
            return var
        import cftime

        calendar = str(coord.attrs.get("calendar", "standard"))
        try:
            dates = cftime.num2date(coord.values, units, calendar, only_use_cftime_datetimes=False)
        except (ValueError, TypeError) as exc:
            raise FlowDataError(
                f"{self.where}: time '{tdim}' units {shown(units)} cannot be decoded "
                f"({shown(str(exc))})"
            ) from None
        values = np.array(dates)
        if values.dtype == object and not hasattr(values.flat[0], "calendar"):
            values = values.astype("datetime64[ns]")
        return var.assign_coords({tdim: values})

    def _time_window(self, u, v, tdim):
        total = u.sizes[tdim]
        self.info["time_window"] = list(self.opts.time) or None
        if not self.opts.time:
            return u, v
        coord = u[tdim]
        if np.issubdtype(coord.dtype, np.number):
            raise FlowDataError(
                f"{self.where}: flow.time needs absolute times, but '{tdim}' is relative "
                f"({shown(coord.attrs.get('units', 'no units'))}); set [flow] time_units = "
                '"seconds since YYYY-MM-DD" if you know its start'
            )
        index = u.indexes.get(tdim)
        if index is not None and index.is_monotonic_decreasing:  # sel needs increasing times
            u, v = (w.isel({tdim: slice(None, None, -1)}) for w in (u, v))
            coord = u[tdim]
        elif index is None or not index.is_monotonic_increasing:
            raise FlowDataError(
                f"{self.where}: time '{tdim}' is not in order, so flow.time cannot select a "
                "window of it"
            )
        start, end = self.opts.time
        u, v = (w.sel({tdim: slice(start, end)}) for w in (u, v))
        n = u.sizes[tdim]
        if n < MIN_SNAPSHOTS:
            first, last = (str(coord.values[i])[:19] for i in (0, -1))
            raise FlowDataError(
                f"{self.where}: flow.time [{start}, {end}] holds {n} of the file's {total} "
                f"snapshots ({first} to {last}); at least {MIN_SNAPSHOTS} are needed"
            )
        return u, v

    def _times(self, coord: xr.DataArray, tdim: str) -> tuple[np.ndarray, str | None]:
        """Seconds since the first snapshot (or flow-time units for "1") and its UTC epoch."""
        values = coord.values
        if np.issubdtype(values.dtype, np.datetime64):
            t = (values - values[0]) / np.timedelta64(1, "s")
            epoch = np.datetime_as_string(values[0], unit="s") + "Z"
        elif values.dtype == object:
            try:
                t = np.array([(w - values[0]).total_seconds() for w in values])
            except (TypeError, AttributeError):
                raise FlowDataError(
                    f"{self.where}: time '{tdim}' is not numeric or datetime"
                ) from None
            calendar = getattr(values[0], "calendar", "")
            epoch = values[0].isoformat() + "Z" + (f" ({calendar} calendar)" if calendar else "")
        else:
            attrs_units = self.ds[tdim].attrs.get("units") if tdim in self.ds.variables else None
            c = conversion(tdim, attrs_units, "time", self.where, self.opts.time_units)
            t, epoch = values.astype(float) * c.factor, None
            if c.factor != 1.0:
                self.summary.append(f"times in {c.units!r}, x {c.factor:g} to s")
        t = check_axis(tdim, t, self.where)
        steps = np.diff(t)
        self.info["time"] = {
            "epoch": epoch,
            "snapshots": int(t.size),
            "record_seconds": float(t[-1] - t[0]),
            "step_seconds": float(np.median(steps)) if steps.size else None,
        }
        span = f"{t[-1] - t[0]:g} s"
        if t[-1] - t[0] >= 7200:
            span += f" ({(t[-1] - t[0]) / 3600:.4g} h)"
        start = f"from {epoch} " if epoch else ""
        self.summary.append(f"time: {t.size} snapshots {start}over {span}")
        return t.astype(float), epoch

    # ------------------------------------------------------------------ depth
    def _z_level(self, u, v, zu, zv):
        opts = self.opts
        out, choice = [], None
        for var, dim in ((u, zu), (v, zv)):
            if dim is None:
                out.append(var)
                continue
            need = opts.depth is not None
            depths = vertical.z_depths(self.ds, dim, self.where, need)
            var, choice = vertical.select_z(
                var, dim, depths, opts.depth, opts.depth_method, self.where
            )
            out.append(var.drop_vars(dim, errors="ignore"))
        return out[0], out[1], choice

    def _s_depth(self, u, v, zdim):
        ds, opts = self.ds, self.opts
        depths = vertical.roms_depths(ds, zdim, self.where)
        depths = depths.rename(dict(zip(depths.dims[1:], u.dims[-2:], strict=True)))
        bottom = ds["h"].values
        if not np.nanmax(bottom) >= opts.depth:
            raise FlowDataError(
                f"{self.where}: flow.depth {opts.depth:g} m is below the sea floor everywhere "
                f"(h is at most {np.nanmax(bottom):g} m)"
            )
        out = []
        for var in (u, v):
            var, choice = vertical.select_columns(
                var, zdim, depths, bottom, opts.depth, opts.depth_method
            )
            out.append(var)
        return out[0], out[1], choice

    # ------------------------------------------------------------------ loading
    def _lazy(self, u: xr.DataArray) -> bool:
        size = 2 * 8 * int(np.prod([u.sizes[d] for d in u.dims]))
        auto = self.opts.load == "auto"
        lazy = size > LAZY_ABOVE_BYTES if auto else self.opts.load == "lazy"
        self.info["load"] = {"lazy": lazy, "bytes": size}
        return lazy

    def _chunk(self, var: xr.DataArray, tdim: str) -> xr.DataArray:
        per_snapshot = 8 * int(np.prod([var.sizes[d] for d in var.dims if d != tdim]))
        snapshots = max(1, CHUNK_BYTES // per_snapshot)
        return var.chunk({d: (snapshots if d == tdim else -1) for d in var.dims})

    # ------------------------------------------------------------------ horizontal layout
    def _layout(self, u, v, hu, hv, zu, zv, east, north) -> str:
        stagger = self.opts.stagger
        roms = "xi_u" in hu and "eta_v" in hv
        nemo = hu == hv and zu == "depthu" and zv == "depthv"
        if stagger == "none" and roms:
            raise FlowDataError(
                f"{self.where}: '{east}' and '{north}' are on ROMS' staggered points "
                '(xi_u / eta_v); flow.stagger = "none" cannot be used'
            )
        if roms and stagger != "none":
            return "roms"
        if hu != hv:
            raise FlowDataError(
                f"{self.where}: '{east}' has dimensions {u.dims} but '{north}' has {v.dims}"
            )
        if stagger == "c" or (nemo and stagger == "auto"):
            return "nemo"
        return "a"

    def _stagger(self, layout, u, v, hu, hv, choice):
        if layout == "roms":
            return self._roms(u, v, hu, hv)
        if layout == "nemo":
            return self._nemo(u, v, hu, choice)
        grid = self._collocated(u, hu)
        if grid.mask is not None:
            water = xr.DataArray(grid.mask, dims=(grid.ydim, grid.xdim))
            u, v = u.where(water), v.where(water)
        return grid, u, v

    def _coord2d(self, names: Sequence[str], dims: tuple) -> np.ndarray | None:
        for name in names:
            if name in self.ds.variables and self.ds[name].dims == dims:
                return np.asarray(self.ds[name].values, dtype=float)
        return None

    def _roms(self, u, v, hu, hv):
        where = self.where
        rho = ("eta_rho", "xi_rho")
        lon = self._coord2d(["lon_rho"], rho)
        lat = self._coord2d(["lat_rho"], rho)
        if lon is None or lat is None:
            raise FlowDataError(
                f"{where}: a ROMS file needs lon_rho / lat_rho on (eta_rho, xi_rho)"
            )
        if tuple(hu) != ("eta_u", "xi_u") or tuple(hv) != ("eta_v", "xi_v"):
            raise FlowDataError(
                f"{where}: a ROMS file has u on (eta_u, xi_u) and v on (eta_v, xi_v), this one "
                f"on ({', '.join(hu)}) and ({', '.join(hv)})"
            )
        _check_lonlat(lon, lat, "lon_rho", "lat_rho", where)
        ny, nx = lon.shape
        if u.sizes["eta_u"] != ny or v.sizes["xi_v"] != nx:
            raise FlowDataError(
                f"{where}: u has {u.sizes['eta_u']} eta_u rows and v {v.sizes['xi_v']} xi_v "
                f"columns, but the rho grid is {ny} x {nx}"
            )
        u_off = cgrid.face_offset(
            lon, lat, self._coord2d(["lon_u"], hu), self._coord2d(["lat_u"], hu), 1, where
        )
        v_off = cgrid.face_offset(
            lon, lat, self._coord2d(["lon_v"], hv), self._coord2d(["lat_v"], hv), 0, where
        )
        mask = self._coord2d(["mask_rho"], rho)
        water = None if mask is None else mask > 0.5
        u_mask = self._coord2d(["mask_u"], hu)
        v_mask = self._coord2d(["mask_v"], hv)
        if water is not None:
            u_mask = (
                u_mask
                if u_mask is not None
                else cgrid.face_mask_from_centres(water, 1, u.sizes["xi_u"], u_off)
            )
            v_mask = (
                v_mask
                if v_mask is not None
                else cgrid.face_mask_from_centres(water, 0, v.sizes["eta_v"], v_off)
            )
        u = u.rename({"eta_u": "eta_rho"})
        v = v.rename({"xi_v": "xi_rho"})
        uc = cgrid.to_centres(u, "xi_u", "xi_rho", nx, u_off, _face(u_mask, ("eta_rho", "xi_u")))
        vc = cgrid.to_centres(v, "eta_v", "eta_rho", ny, v_off, _face(v_mask, ("eta_v", "xi_rho")))
        if water is not None:
            w = xr.DataArray(water, dims=rho)
            uc, vc = uc.where(w), vc.where(w)
        angle = self._coord2d(["angle"], rho)
        notes = ["ROMS C grid: u, v averaged to the rho points"]
        if angle is None:
            angle = _grid_angle(lon, lat)
            notes.append("grid angle computed from lon_rho / lat_rho (no 'angle' variable)")
        grid = _Grid("curvilinear", "eta_rho", "xi_rho", lon, lat, mask=water, angle=angle)
        grid.notes = notes
        self.summary += notes
        return grid, uc, vc

    def _nemo(self, u, v, hu, choice):
        ydim, xdim = hu
        grid = self._collocated(u, hu, centre_names=True)
        water = grid.mask
        tmask = self._tmask(hu, choice)
        if tmask is not None:
            water = tmask if water is None else water & tmask
        u_mask = v_mask = None
        if water is not None:
            u_mask = cgrid.face_mask_from_centres(water, 1, u.sizes[xdim], 0)
            v_mask = cgrid.face_mask_from_centres(water, 0, v.sizes[ydim], 0)
        tmp = {"x": "__xface__", "y": "__yface__"}
        uc = cgrid.to_centres(
            u.rename({xdim: tmp["x"]}),
            tmp["x"],
            xdim,
            u.sizes[xdim],
            0,
            _face(u_mask, (ydim, tmp["x"])),
        )
        vc = cgrid.to_centres(
            v.rename({ydim: tmp["y"]}),
            tmp["y"],
            ydim,
            v.sizes[ydim],
            0,
            _face(v_mask, (tmp["y"], xdim)),
        )
        if water is not None:
            w = xr.DataArray(water, dims=hu)
            uc, vc = uc.where(w), vc.where(w)
        grid.mask = water
        note = "NEMO C grid: uo, vo averaged from the U / V points to the T points"
        self.summary.append(note)
        grid.notes.append(note)
        return grid, uc, vc

    def _tmask(self, dims, choice) -> np.ndarray | None:
        if "tmask" not in self.ds.variables:
            return None
        m = self.ds["tmask"]
        extra = [d for d in m.dims if d not in dims]
        index = {d: 0 for d in extra}
        if choice is not None and choice.levels:
            z = [d for d in extra if self.ds.sizes[d] > 1]
            if z:
                index[z[0]] = max(choice.levels)
        return np.asarray(m.isel(index).transpose(*dims).values) > 0.5

    def _collocated(self, u, dims, centre_names: bool = False) -> _Grid:
        """Positions of velocities given at the cell centres: 1-D lon/lat, 2-D lon/lat,
        projected x/y with a grid_mapping, or plain x/y."""
        meta, where = self.meta, self.where
        ydim, xdim = dims
        lons = [*meta.cf.coordinates.get("longitude", []), "nav_lon", "glamt", "lon", "longitude"]
        lats = [*meta.cf.coordinates.get("latitude", []), "nav_lat", "gphit", "lat", "latitude"]
        if centre_names:  # NEMO: T-point positions first
            lons = ["glamt", "nav_lon", *lons]
            lats = ["gphit", "nav_lat", *lats]
        mask = self._mask(dims)
        lon1 = self._coord1d(lons, xdim, "east")
        lat1 = self._coord1d(lats, ydim, "north")
        if lon1 is None or lat1 is None:  # y, x may be swapped in the file
            swapped = self._coord1d(lons, ydim, "east"), self._coord1d(lats, xdim, "north")
            if swapped[0] is not None and swapped[1] is not None:
                lon1, lat1 = swapped
                ydim, xdim = xdim, ydim
                mask = None if mask is None else mask.T
        if lon1 is not None and lat1 is not None:
            _check_lonlat(lon1, lat1, xdim, ydim, where)
            lon, lat = np.meshgrid(lon1, lat1)
            return _Grid("lonlat", ydim, xdim, lon, lat, mask=mask)
        lon = self._coord2d(lons, (ydim, xdim))
        lat = self._coord2d(lats, (ydim, xdim))
        if lon is not None and lat is not None:
            _check_lonlat(lon, lat, xdim, ydim, where)
            angle = self._coord2d(["angle"], (ydim, xdim))
            if angle is None:
                angle = _grid_angle(lon, lat)
            return _Grid("curvilinear", ydim, xdim, lon, lat, mask=mask, angle=angle)
        return self._projected(u, ydim, xdim, mask)

    def _projected(self, u, ydim, xdim, mask) -> _Grid:
        ds, where = self.ds, self.where
        for d in (xdim, ydim):
            if d not in ds.variables:
                raise FlowDataError(
                    f"{where}: '{u.name}' has horizontal dimensions ({ydim}, {xdim}) with no "
                    "lon/lat (1-D or 2-D) or x/y coordinate values"
                )
        x, y = ds[xdim], ds[ydim]
        cx = conversion(xdim, x.attrs.get("units"), "length", where, self.opts.length_units)
        cy = conversion(ydim, y.attrs.get("units"), "length", where, self.opts.length_units)
        if cx.dimensionless != cy.dimensionless:
            raise FlowDataError(f"{where}: '{xdim}' and '{ydim}' are not both lengths")
        xs = check_axis(xdim, np.asarray(x.values, dtype=float) * cx.factor, where)
        ys = check_axis(ydim, np.asarray(y.values, dtype=float) * cy.factor, where)
        if cx.factor != 1.0:
            self.summary.append(f"axes in {cx.units!r}, x {cx.factor:g} to m")
        self.info.setdefault("units", {})["axes"] = cx.describe()
        mapping = u.attrs.get("grid_mapping") or self.ds[u.name].attrs.get("grid_mapping")
        if not mapping or cx.dimensionless:
            kind = "plane"
            what = "domain units" if cx.dimensionless else "metres"
            self.summary.append(f"x / y in {what}, no grid_mapping: no geography")
            return _Grid(kind, ydim, xdim, x=xs, y=ys, mask=mask, dimensionless=cx.dimensionless)
        if mapping not in ds.variables:
            raise FlowDataError(
                f"{where}: '{u.name}' names grid_mapping '{mapping}', which is not in the file"
            )
        from pyproj import CRS
        from pyproj.exceptions import CRSError

        try:
            crs = CRS.from_cf(dict(ds[mapping].attrs))
        except CRSError as exc:
            raise FlowDataError(
                f"{where}: grid_mapping '{mapping}' is not a projection pyproj reads ({exc})"
            ) from None
        from pyproj import Transformer

        xx, yy = np.meshgrid(xs, ys)
        lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(xx, yy)
        name = ds[mapping].attrs.get("grid_mapping_name", mapping)
        outside = ~(np.isfinite(lon) & np.isfinite(lat))  # beyond the projection's domain
        if outside.all():
            raise FlowDataError(
                f"{where}: no point of the grid lies within its projection ({shown(name)})"
            )
        lon, lat = np.where(outside, np.nan, lon), np.where(outside, np.nan, lat)
        grid = _Grid("projected", ydim, xdim, lon, lat, x=xs, y=ys, crs=crs.to_wkt(), mask=mask)
        grid.notes.append(f"projected grid ({name})")
        self.summary.append(f"projected grid ({name})")
        return grid

    def _coord1d(self, names, dim, degrees: str) -> np.ndarray | None:
        """The 1-D coordinate along ``dim`` among ``names``, or ``dim``'s own coordinate when
        its units are degrees ``degrees`` ("east" or "north")."""
        for name in names:
            if name in self.ds.variables and self.ds[name].dims == (dim,):
                return np.asarray(self.ds[name].values, dtype=float)
        if dim in self.ds.variables:
            units = str(self.ds[dim].attrs.get("units", "")).lower()
            if is_degrees(units) and degrees in units:
                return np.asarray(self.ds[dim].values, dtype=float)
        return None

    def _mask(self, dims) -> np.ndarray | None:
        for name in ("mask", "mask_rho", "tmask", "land_mask", "sea_mask"):
            if name in self.ds.variables and self.ds[name].dims == tuple(dims):
                return np.asarray(self.ds[name].values) > 0.5
        return None

    # ------------------------------------------------------------------ region
    def _region(self, grid: _Grid, u, v):
        bbox = self.opts.bbox
        self.info["bbox"] = list(bbox) or None
        if not bbox:
            return grid, u, v
        if grid.lon is None:
            raise FlowDataError(
                f"{self.where}: flow.bbox is in lon/lat, but this file has no geography"
            )
        lon0, lon1, lat0, lat1 = bbox
        span = (lon1 - lon0) % 360 or 360.0
        inside = ((grid.lon - lon0) % 360 <= span) & (grid.lat >= lat0) & (grid.lat <= lat1)
        if not inside.any():
            raise FlowDataError(
                f"{self.where}: flow.bbox {list(bbox)} holds no grid point (the data spans "
                f"lon {np.nanmin(grid.lon):.4g}..{np.nanmax(grid.lon):.4g}, lat "
                f"{np.nanmin(grid.lat):.4g}..{np.nanmax(grid.lat):.4g})"
            )
        rows = np.flatnonzero(inside.any(axis=1))
        cols = np.flatnonzero(inside.any(axis=0))
        rs, cs = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)
        u = u.isel({grid.ydim: rs, grid.xdim: cs})
        v = v.isel({grid.ydim: rs, grid.xdim: cs})
        keep = inside[rs, cs]
        w = xr.DataArray(keep, dims=(grid.ydim, grid.xdim))
        u, v = u.where(w), v.where(w)
        grid.lon, grid.lat = grid.lon[rs, cs], grid.lat[rs, cs]
        if grid.x is not None:
            grid.x, grid.y = grid.x[cs], grid.y[rs]
        if grid.angle is not None:
            grid.angle = grid.angle[rs, cs]
        grid.mask = keep if grid.mask is None else grid.mask[rs, cs] & keep
        self.summary.append(f"region: bbox {list(bbox)}, {rows.size} x {cols.size} grid points")
        return grid, u, v

    # ------------------------------------------------------------------ directions
    def _east_north(self, grid: _Grid, u, v, axes: str, name: str):
        """Velocities along east and north (m/s) at the grid's points."""
        opts = self.opts
        if opts.velocity_axes != "auto":
            axes = opts.velocity_axes
        if grid.kind in ("lonlat", "plane") or axes == "east-north":
            self.info["velocity_axes"] = "east-north"
            return u, v
        if grid.kind == "projected":
            if axes == "auto":
                raise FlowDataError(
                    f"{self.where}: '{name}' has no standard_name saying whether it points east "
                    "or along the projected grid's x axis; set [flow] velocity_axes = "
                    '"grid" or "east-north"'
                )
            ex, ey = _grid_axes_on_ground(grid)
            self.info["velocity_axes"] = "grid (projection axes)"
            self.summary.append(
                "velocities along the projection's x / y axes, turned to east/north"
            )
            return u * ex[0] + v * ey[0], u * ex[1] + v * ey[1]
        a = grid.angle
        if axes == "auto":
            if np.nanmax(np.abs(a)) > UNROTATED:
                raise FlowDataError(
                    f"{self.where}: '{name}' has no standard_name saying whether it points east "
                    "or along the grid, and the grid turns by up to "
                    f"{np.degrees(np.nanmax(np.abs(a))):.1f} deg; set [flow] velocity_axes = "
                    '"grid" or "east-north"'
                )
            self.info["velocity_axes"] = "east-north (grid within 0.5 deg of east)"
            return u, v
        cos, sin = np.cos(a), np.sin(a)
        self.info["velocity_axes"] = "grid (rotated by the grid angle)"
        self.summary.append(
            f"velocities along the grid turned to east/north (grid angle "
            f"{np.degrees(np.nanmin(a)):.3g}..{np.degrees(np.nanmax(a)):.3g} deg)"
        )
        return u * cos - v * sin, u * sin + v * cos

    # ------------------------------------------------------------------ the plane
    def _flow(self, grid: _Grid, t, ue, vn, epoch, domain_units: bool) -> GriddedFlow:
        where = self.where
        common = dict(source=where, epoch=epoch)
        mask = grid.mask
        if mask is not None:
            ue = _where(mask, ue)
            vn = _where(mask, vn)
        if grid.kind == "plane":
            if domain_units != grid.dimensionless:
                raise FlowDataError(
                    f"{where}: the velocities and the x / y axes must both have units, or "
                    "both be '1' (domain units)"
                )
            units = "domain" if domain_units else "m"
            self.info["plane"] = {"crs": None, "regridded": False}
            return self._make(grid.x, grid.y, t, ue, vn, None, units, common)
        if domain_units:
            raise FlowDataError(
                f"{where}: velocities in '1' (domain units) need x / y in domain units too"
            )
        if grid.kind == "projected":
            frame = GeoFrame.projected(grid.crs, float(np.min(grid.x)), float(np.min(grid.y)))
            x, y = grid.x - np.min(grid.x), grid.y - np.min(grid.y)
            xx, yy = np.meshgrid(x, y)
            error = frame.scale_error(xx[::4, ::4], yy[::4, ::4])
            if error <= MAX_SCALE_ERROR:
                J = frame.jacobian(xx, yy)
                u = J[..., 0, 0] * ue + J[..., 0, 1] * vn
                v = J[..., 1, 0] * ue + J[..., 1, 1] * vn
                self.info["plane"] = {"crs": grid.crs, "regridded": False, "scale_error": error}
                self.summary.append(
                    f"plane: the file's projection, scale true to {100 * error:.2g} %"
                )
                return self._make(x, y, t, u, v, frame, "m", common)
            self.summary.append(
                f"the file's projection is off scale by {100 * error:.2g} % here: regridded"
            )
        return self._regrid(grid, t, ue, vn, common)

    def _regrid(self, grid: _Grid, t, ue, vn, common) -> GriddedFlow:
        lon, lat = grid.lon, grid.lat
        water = np.isfinite(lon) & np.isfinite(lat)
        if grid.mask is not None:
            water &= grid.mask
        if not water.any():
            raise FlowDataError(f"{self.where}: no water cell in the data (all masked)")
        clat = 0.5 * (np.min(lat[water]) + np.max(lat[water]))
        ang = np.deg2rad(lon[water])
        clon = float(np.rad2deg(np.arctan2(np.sin(ang).mean(), np.cos(ang).mean())))
        centred = GeoFrame.local(clat, clon, (clat, clon))
        px, py = centred.geodetic_to_domain(lat, lon)
        h_data = _spacing(px, py)
        if not h_data > 0:
            raise FlowDataError(
                f"{self.where}: the grid's spacing cannot be measured (its positions repeat or "
                "are missing)"
            )
        h = self.opts.resolution or h_data
        x0, x1 = np.min(px[water]), np.max(px[water])
        y0, y1 = np.min(py[water]), np.max(py[water])
        cells = ((x1 - x0) / h + 1) * ((y1 - y0) / h + 1)
        if cells > 10 * lon.size:
            raise FlowDataError(
                f"{self.where}: flow.resolution {h:g} m makes {cells:.3g} cells, more than 10x "
                f"the data's {lon.size}; choose a coarser one"
            )
        nx = int(np.floor((x1 - x0) / h)) + 1
        ny = int(np.floor((y1 - y0) / h)) + 1
        if nx < 2 or ny < 2:
            raise FlowDataError(
                f"{self.where}: the water area is {x1 - x0:.4g} m x {y1 - y0:.4g} m, less than "
                f"two cells of {h:.4g} m (set a finer [flow] resolution)"
            )
        xs, ys = x0 + h * np.arange(nx), y0 + h * np.arange(ny)
        placed = (np.isfinite(px) & np.isfinite(py)).ravel()  # points with a position
        from scipy.spatial import QhullError

        try:
            regridder = Regridder(xs, ys, max_edge=1.01 * _max_diagonal(px, py)).fit(
                np.column_stack([px.ravel(), py.ravel()])[placed]
            )
        except QhullError:
            raise FlowDataError(
                f"{self.where}: the grid's positions cannot be triangulated (they repeat or lie "
                "on a line)"
            ) from None
        T = t.size
        e = regridder.apply(ue.reshape(T, -1)[:, placed])
        n = regridder.apply(vn.reshape(T, -1)[:, placed])
        olat, olon = centred.domain_to_geodetic(x0, y0)
        frame = GeoFrame.local(float(olat), float(olon), (clat, clon))
        x, y = xs - x0, ys - y0
        xx, yy = np.meshgrid(x, y)
        J = frame.jacobian(xx, yy)
        u = J[..., 0, 0] * e + J[..., 0, 1] * n
        v = J[..., 1, 0] * e + J[..., 1, 1] * n
        error = frame.scale_error(xx[::4, ::4], yy[::4, ::4])
        self.info["plane"] = {
            "crs": frame.crs,
            "regridded": True,
            "resolution_m": float(h),
            "data_resolution_m": float(h_data),
            "scale_error": error,
        }
        self.summary.append(
            f"plane: azimuthal equidistant about ({clat:.4f}, {clon:.4f}), interpolated to "
            f"{h:.4g} m cells (data {h_data:.4g} m), scale true to {100 * error:.2g} %"
        )
        if error > MAX_SCALE_ERROR:
            self.info.setdefault("warnings", []).append(
                f"the domain is so large that its plane's scale is off by {100 * error:.2g} % "
                "at the edges: distances and times there are off by as much"
            )
        return self._make(x, y, t, u, v, frame, "m", common)

    def _make(self, x, y, t, u, v, frame, units, common) -> GriddedFlow:
        self.info["summary"] = self.summary
        flow = GriddedFlow(x, y, t, u, v, frame=frame, units=units, info=self.info, **common)
        cells = int(flow.valid.sum())
        self.summary.append(
            f"{cells} water cells of {flow.valid.size} ({flow.y.size} x "
            f"{flow.x.size}), {'lazy (dask)' if flow.lazy else 'in memory'}"
        )
        self.info["cells"] = {"water": cells, "grid": [int(flow.y.size), int(flow.x.size)]}
        said = {str(w.message).splitlines()[0][:200] for w in self.caught if str(w.message)}
        for text in sorted(said):
            self.info.setdefault("warnings", []).append(f"while reading the file: {text}")
        for warning in self.info.get("warnings", []):
            self.summary.append(f"warning: {warning}")
        return flow


def _face(mask, dims) -> xr.DataArray | None:
    return None if mask is None else xr.DataArray(np.asarray(mask) > 0.5, dims=dims)


def _where(mask: np.ndarray, a):
    if hasattr(a, "dask"):
        import dask.array as da

        return da.where(mask, a, np.nan)
    return np.where(mask, a, np.nan)


def _check_lonlat(lon, lat, xdim, ydim, where) -> None:
    """Latitudes within +-90 and longitudes within +-360 degrees (NaN: points without a
    position), some of them finite."""
    for name, values, limit in ((ydim, lat, 90.0), (xdim, lon, 360.0)):
        values = np.asarray(values, dtype=float)
        known = values[~np.isnan(values)]
        if not known.size or not np.abs(known).max() <= limit:
            what = f"values up to {np.abs(known).max():g}" if known.size else "no values"
            raise FlowDataError(
                f"{where}: '{ydim}' / '{xdim}' are not latitudes / longitudes ('{name}' has {what})"
            )


def _grid_angle(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Radians from east of the grid's x (second index) direction at every point, from the
    geodesic azimuth between the neighbours along x (pyproj)."""
    from pyproj import Geod

    i0 = np.clip(np.arange(lon.shape[1]) - 1, 0, lon.shape[1] - 1)
    i1 = np.clip(np.arange(lon.shape[1]) + 1, 0, lon.shape[1] - 1)
    az, _, _ = Geod(ellps="WGS84").inv(lon[:, i0], lat[:, i0], lon[:, i1], lat[:, i1])
    return np.deg2rad(90.0 - np.asarray(az))


def _grid_axes_on_ground(grid: _Grid) -> tuple[np.ndarray, np.ndarray]:
    """Unit (east, north) vectors ``(2, ny, nx)`` of a projected grid's x and y axes."""
    frame = GeoFrame.projected(grid.crs, float(grid.x[0]), float(grid.y[0]))
    xx, yy = np.meshgrid(grid.x - grid.x[0], grid.y - grid.y[0])
    J = frame.jacobian(xx, yy)
    Jinv = np.linalg.inv(J)
    out = []
    for k in (0, 1):
        axis = Jinv[..., :, k]
        out.append(np.moveaxis(axis / np.linalg.norm(axis, axis=-1, keepdims=True), -1, 0))
    return out[0], out[1]


def _spacing(px: np.ndarray, py: np.ndarray) -> float:
    """The data's resolution (m): the square root of its median cell area."""
    dxi = np.hypot(np.diff(px, axis=1), np.diff(py, axis=1))[:-1]
    dyj = np.hypot(np.diff(px, axis=0), np.diff(py, axis=0))[:, :-1]
    ok = np.isfinite(dxi) & np.isfinite(dyj)
    if not ok.any():
        return np.nan
    return float(np.sqrt(np.median(dxi[ok]) * np.median(dyj[ok])))


def _max_diagonal(px: np.ndarray, py: np.ndarray) -> float:
    d1 = np.hypot(px[1:, 1:] - px[:-1, :-1], py[1:, 1:] - py[:-1, :-1])
    d2 = np.hypot(px[1:, :-1] - px[:-1, 1:], py[1:, :-1] - py[:-1, 1:])
    return float(np.nanmax(np.maximum(d1, d2)))
