"""Choosing the depth of a 3-D flow file: a z-level (CMEMS, HYCOM, NEMO) or, on ROMS'
terrain-following s-levels, a depth per water column.

Depths are metres below the surface (positive down). Without a requested depth the
surface level is used (the shallowest z-level; ROMS' last s-level, ``s_rho`` nearest 0).
With one, ``method = "nearest"`` takes the nearest level (per column on s-levels) and
``"interpolate"`` interpolates linearly between the two levels around it; a column whose
bottom is above the requested depth (ROMS' ``h``; NaN below the sea floor in z-level
files) has no value there and is dropped as land is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow.options import DEPTH_METHODS
from dcs_gcs.flow.units import conversion

METHODS = DEPTH_METHODS
#: Names of s-coordinate dimensions (ROMS).
S_DIMS = ("s_rho",)


@dataclass(frozen=True)
class DepthChoice:
    """What depth was used: the request, the method and the level(s) taken."""

    requested: float | None
    method: str
    used: str  #: readable, e.g. "level 3 at 10.0 m" or "surface level (0.494 m)"
    levels: tuple[int, ...] = ()  #: indices of the z-levels taken (none for s-levels)
    distance: float = 0.0  #: metres between the requested depth and the level taken

    def to_dict(self) -> dict:
        return {"requested": self.requested, "method": self.method, "used": self.used}


def is_s_coordinate(ds: xr.Dataset, dim: str) -> bool:
    """True for a ROMS terrain-following coordinate."""
    std = str(ds[dim].attrs.get("standard_name", "")) if dim in ds.variables else ""
    return dim in S_DIMS or std.startswith("ocean_s_coordinate")


def z_depths(ds: xr.Dataset, dim: str, where: str, need_units: bool) -> np.ndarray:
    """Depths (m below the surface, or the file's numbers when it has no units and
    ``need_units`` is False) of the levels along 1-D vertical coordinate ``dim``."""
    if dim not in ds.variables:
        values = np.arange(ds.sizes[dim], dtype=float)
        if need_units:
            raise FlowDataError(f"{where}: vertical dimension '{dim}' has no coordinate values")
        return values
    coord = ds[dim]
    values = np.asarray(coord.values, dtype=float)
    units = coord.attrs.get("units")
    if units or need_units:
        values = values * conversion(dim, units, "length", where).factor
    positive = str(coord.attrs.get("positive", "")).lower()
    std = str(coord.attrs.get("standard_name", ""))
    up = positive == "up" or (
        positive != "down"
        and not std.startswith("depth")
        and not dim.lower().startswith("depth")
        and np.all(values <= 0)
    )
    return -values if up else values


def select_z(
    var: xr.DataArray,
    dim: str,
    depths: np.ndarray,
    depth: float | None,
    method: str,
    where: str,
) -> tuple[xr.DataArray, DepthChoice]:
    """``var`` at one depth along the 1-D vertical dimension ``dim`` of level ``depths``."""
    if depth is None:
        k = int(np.argmin(depths))
        used = f"surface level {k} ({depths[k] + 0.0:g})"
        return var.isel({dim: k}), DepthChoice(None, "surface", used, (k,))
    if method == "nearest":
        k = int(np.argmin(np.abs(depths - depth)))
        used = f"nearest level {k} at {depths[k]:g} m (requested {depth:g} m)"
        distance = float(abs(depths[k] - depth))
        return var.isel({dim: k}), DepthChoice(depth, method, used, (k,), distance)
    order = np.argsort(depths)
    d = depths[order]
    if not d[0] <= depth <= d[-1]:
        raise FlowDataError(
            f"{where}: flow.depth {depth:g} m is outside the levels' range [{d[0]:g}, "
            f"{d[-1]:g}] m; interpolation needs a level above and below "
            '(depth_method = "nearest" takes the nearest)'
        )
    j = int(min(np.searchsorted(d, depth, side="right"), d.size - 1))
    i = j - 1 if j > 0 else 0
    w = 0.0 if d[j] == d[i] else (depth - d[i]) / (d[j] - d[i])
    a, b = var.isel({dim: int(order[i])}), var.isel({dim: int(order[j])})
    used = f"{depth:g} m interpolated between levels at {d[i]:g} m and {d[j]:g} m"
    levels = (int(order[i]), int(order[j]))
    return (1 - w) * a + w * b, DepthChoice(depth, method, used, levels)


def roms_depths(ds: xr.Dataset, dim: str, where: str) -> xr.DataArray:
    """Depths (m below the surface) of ROMS s-levels at the rho points, with ``zeta = 0``
    (the free surface at rest): ``Vtransform`` 1 or 2 with ``h``, ``hc``, ``Cs_r``."""
    missing = [k for k in ("h", "hc", "Cs_r") if k not in ds.variables]
    if missing:
        raise FlowDataError(
            f"{where}: depth by value on s-levels needs {', '.join(missing)} (ROMS' "
            "h, hc, Cs_r); without flow.depth the surface level is used"
        )
    s = ds[dim].astype(float)
    cs = ds["Cs_r"].astype(float).rename({ds["Cs_r"].dims[0]: dim})
    h = ds["h"].astype(float)
    hc = float(ds["hc"])
    vt = int(ds["Vtransform"]) if "Vtransform" in ds.variables else 1
    if vt == 2:
        z = h * (hc * s + h * cs) / (hc + h)
    elif vt == 1:
        z = hc * (s - cs) + h * cs
    else:
        raise FlowDataError(f"{where}: Vtransform = {vt}; this loader knows 1 and 2")
    return (-z).transpose(dim, *h.dims).load()


def select_columns(
    var: xr.DataArray,
    dim: str,
    depths: xr.DataArray,
    bottom: xr.DataArray,
    depth: float,
    method: str,
) -> tuple[xr.DataArray, DepthChoice]:
    """``var`` at ``depth`` in every water column (s-levels: level depths vary by column)."""
    d = np.asarray(depths)  # (s, eta, xi)
    horizontal = depths.dims[1:]
    deep_enough = xr.DataArray(np.asarray(bottom) >= depth, dims=horizontal)
    if method == "nearest":
        k = np.argmin(np.abs(d - depth), axis=0)
        out = var.isel({dim: xr.DataArray(k, dims=horizontal)})
        used = np.take_along_axis(d, k[None], 0)[0]
        text = (
            f"nearest s-level per column to {depth:g} m (levels at {np.min(used):.3g}-"
            f"{np.max(used):.3g} m)"
        )
        wet = np.asarray(bottom) >= depth
        distance = float(np.max(np.abs(used - depth)[wet])) if wet.any() else 0.0
    else:
        order = np.argsort(d, axis=0)
        ds_ = np.take_along_axis(d, order, 0)
        j = np.clip((ds_ <= depth).sum(axis=0), 1, d.shape[0] - 1)
        lo = np.take_along_axis(order, (j - 1)[None], 0)[0]
        hi = np.take_along_axis(order, j[None], 0)[0]
        d_lo = np.take_along_axis(ds_, (j - 1)[None], 0)[0]
        d_hi = np.take_along_axis(ds_, j[None], 0)[0]
        w = np.clip((depth - d_lo) / np.where(d_hi > d_lo, d_hi - d_lo, 1.0), 0.0, 1.0)
        a = var.isel({dim: xr.DataArray(lo, dims=horizontal)})
        b = var.isel({dim: xr.DataArray(hi, dims=horizontal)})
        out = (1 - xr.DataArray(w, dims=horizontal)) * a + xr.DataArray(w, dims=horizontal) * b
        text = (
            f"{depth:g} m interpolated between the s-levels around it in each column "
            "(constant above the top level's centre and below the bottom level's)"
        )
        distance = 0.0
    return out.where(deep_enough), DepthChoice(depth, method, text, distance=distance)
