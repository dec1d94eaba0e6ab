"""Loading flows: the built-in double gyre, ``.npz`` files and CF NetCDF files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow.base import FlowField
from dcs_gcs.flow.double_gyre import DoubleGyre
from dcs_gcs.flow.gridded import GriddedFlow, check_axis
from dcs_gcs.flow.multi_gyre import MultiGyre
from dcs_gcs.flow.snapshots import sample

#: The built-in analytic flows by name.
BUILTIN_FLOWS: dict[str, type] = {"double-gyre": DoubleGyre, "multi-gyre": MultiGyre}

_EAST_NAMES = ("eastward_sea_water_velocity", "surface_eastward_sea_water_velocity")
_NORTH_NAMES = ("northward_sea_water_velocity", "surface_northward_sea_water_velocity")


def load_flow(source: str | Path, **params: float) -> FlowField:
    """The flow named by ``source``: a built-in name (``double-gyre``, ``multi-gyre``) or a
    path to a ``.npz`` / ``.nc`` file.

    Keyword arguments set the built-in flow's parameters (``A``, ``epsilon``, ``omega``,
    grid ``nx``, ``ny``, ``t_end``, ``dt``); they are an error for files. Anything that
    cannot be loaded is a :class:`FlowDataError` naming the source.
    """
    text = str(source)
    names = "', '".join(BUILTIN_FLOWS)
    if text in BUILTIN_FLOWS:
        kind = BUILTIN_FLOWS[text]
        try:
            return kind(**params)
        except TypeError:
            known = ", ".join(f for f in kind.__dataclass_fields__ if f != "bounds")
            raise FlowDataError(
                f"{text}: unknown parameter(s) {', '.join(sorted(params))} (known: {known})"
            ) from None
    if params:
        raise FlowDataError(
            f"{text}: parameters {', '.join(sorted(params))} apply to the built-in flows only"
        )
    path = Path(text)
    if not path.exists():
        raise FlowDataError(f"{path}: no such file (FLOW is '{names}' or a .npz / .nc file)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        loader = load_npz
    elif suffix in (".nc", ".nc4", ".netcdf", ".cdf"):
        loader = load_netcdf
    else:
        raise FlowDataError(f"{path}: unknown flow file type '{suffix}' (expected .npz or .nc)")
    try:
        return loader(path)
    except (OSError, ValueError) as exc:  # unreadable file, or values of the wrong kind
        raise FlowDataError(f"{path}: {exc}") from None


def load_npz(path: str | Path) -> GriddedFlow:
    """A flow from ``.npz``: 1-D ``x``, ``y``, ``t`` and ``u``, ``v`` shaped (t, y, x).

    An optional scalar ``period`` marks the flow as periodic.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise FlowDataError(f"{path}: not a readable .npz file ({exc})") from None
    missing = [k for k in ("x", "y", "t", "u", "v") if k not in arrays]
    if missing:
        raise FlowDataError(
            f"{path}: missing array(s) {', '.join(missing)}; found {sorted(arrays) or 'none'}"
        )
    period = float(arrays["period"]) if "period" in arrays else None
    return GriddedFlow(
        arrays["x"],
        arrays["y"],
        arrays["t"],
        arrays["u"],
        arrays["v"],
        period=period,
        source=str(path),
    )


def save_npz(path: str | Path, flow: FlowField) -> None:
    """Sample ``flow`` on its grid and write it in the ``.npz`` layout :func:`load_npz` reads."""
    grid = flow.grid()
    snaps = sample(flow, grid)
    u, v = snaps.u, snaps.v
    extra = {} if flow.period is None else {"period": np.float64(flow.period)}
    np.savez(path, x=grid.x, y=grid.y, t=grid.t, u=u, v=v, **extra)


def _find_velocity(ds, path: Path) -> tuple[str, str]:
    """Names of the eastward and northward velocity variables: CF standard_name, else u/v."""
    by_standard = {}
    for name, var in ds.data_vars.items():
        std = var.attrs.get("standard_name")
        if std in _EAST_NAMES:
            by_standard.setdefault("east", name)
        elif std in _NORTH_NAMES:
            by_standard.setdefault("north", name)
    if "east" in by_standard and "north" in by_standard:
        return by_standard["east"], by_standard["north"]
    if "u" in ds.data_vars and "v" in ds.data_vars:
        return "u", "v"
    raise FlowDataError(
        f"{path}: no velocity variables: expected standard_name "
        f"'{_EAST_NAMES[0]}' / '{_NORTH_NAMES[0]}' or variables 'u' / 'v'; "
        f"found {sorted(ds.data_vars) or 'none'}"
    )


def _find_coord(ds, var, standard: tuple[str, ...], names: tuple[str, ...]):
    """The dimension of ``var`` that is the coordinate named by standard_name or by name."""
    for dim in var.dims:
        coord = ds[dim] if dim in ds.variables else None
        std = coord.attrs.get("standard_name") if coord is not None else None
        if std in standard or dim.lower() in names:
            return dim
    return None


def load_netcdf(path: str | Path, depth_index: int = 0) -> GriddedFlow:
    """A flow from a CF NetCDF file (CMEMS ``uo``/``vo``, HYCOM ``water_u``/``water_v``, ...).

    Velocity variables are found by CF ``standard_name`` or, failing that, named ``u``/``v``.
    Horizontal axes are ``lon``/``lat`` (``longitude``/``latitude`` or by standard_name),
    converted to metres east/north of the grid's south-west corner by
    :class:`dcs_gcs.geo.GeoFrame` (longitudes along the corner's parallel, latitudes along its
    meridian), so the domain is in metres and ``origin`` holds the corner's (lat, lon); or
    ``x``/``y`` as they are. A depth axis is reduced to level ``depth_index``. Times become
    seconds since the first snapshot (datetimes) or stay as given (numbers). Cells that are
    NaN or fill values in any snapshot (land) are dropped from the candidates.
    """
    import xarray as xr

    path = Path(path)
    try:
        ds = xr.open_dataset(path)
    except Exception as exc:  # xarray raises many types for unreadable files
        raise FlowDataError(f"{path}: not a readable NetCDF file ({exc})") from None
    with ds:
        east, north = _find_velocity(ds, path)
        u_var, v_var = ds[east], ds[north]
        if u_var.dims != v_var.dims:
            raise FlowDataError(
                f"{path}: '{east}' has dimensions {u_var.dims} but '{north}' has {v_var.dims}"
            )
        tdim = _find_coord(ds, u_var, ("time",), ("time", "t"))
        londim = _find_coord(ds, u_var, ("longitude",), ("lon", "longitude"))
        latdim = _find_coord(ds, u_var, ("latitude",), ("lat", "latitude"))
        xdim = _find_coord(ds, u_var, ("projection_x_coordinate",), ("x",))
        ydim = _find_coord(ds, u_var, ("projection_y_coordinate",), ("y",))
        geographic = londim is not None and latdim is not None
        hx, hy = (londim, latdim) if geographic else (xdim, ydim)
        if tdim is None or hx is None or hy is None:
            raise FlowDataError(
                f"{path}: '{east}' has dimensions {u_var.dims}; expected time and lon/lat or x/y"
            )
        others = [d for d in u_var.dims if d not in (tdim, hy, hx)]
        if others:
            if len(others) > 1 or u_var.sizes[others[0]] <= depth_index:
                raise FlowDataError(
                    f"{path}: cannot reduce extra dimension(s) {others} of '{east}'"
                )
            u_var = u_var.isel({others[0]: depth_index})
            v_var = v_var.isel({others[0]: depth_index})
        u = u_var.transpose(tdim, hy, hx).values.astype(float)
        v = v_var.transpose(tdim, hy, hx).values.astype(float)
        t = _seconds(ds[tdim].values, path)
        ax = ds[hx].values.astype(float)
        ay = ds[hy].values.astype(float)
    origin = None
    units = "domain"
    if geographic:
        from dcs_gcs.geo import GeoFrame

        ax = check_axis(hx, ax, str(path))
        ay = check_axis(hy, ay, str(path))
        lat0, lon0 = float(np.min(ay)), float(np.min(ax))
        if not (lat0 >= -90 and np.max(ay) <= 90 and lon0 >= -180 and np.max(ax) <= 360):
            raise FlowDataError(f"{path}: '{hy}' / '{hx}' are not latitudes / longitudes")
        lon0 = (lon0 + 180) % 360 - 180
        frame = GeoFrame(lat=lat0, lon=lon0, length_scale=1.0, time_scale=1.0)
        x, _ = frame.geodetic_to_domain(np.full_like(ax, lat0), ax)
        _, y = frame.geodetic_to_domain(ay, np.full_like(ay, lon0))
        origin, units = (lat0, lon0), "m"
    else:
        x, y = ax, ay
    return GriddedFlow(x, y, t, u, v, source=str(path), origin=origin, units=units)


def _seconds(values: np.ndarray, path: Path) -> np.ndarray:
    """Time axis as float seconds since its first value (datetimes) or as given (numbers)."""
    if np.issubdtype(values.dtype, np.datetime64):
        return (values - values[0]) / np.timedelta64(1, "s")
    if values.dtype == object:
        try:
            return np.array([(v - values[0]).total_seconds() for v in values])
        except (TypeError, AttributeError):
            raise FlowDataError(f"{path}: time axis is not numeric or datetime") from None
    return values.astype(float)
