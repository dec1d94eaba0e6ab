"""Loading flows: the built-in double gyre, ``.npz`` files and CF NetCDF files."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow.base import FlowField
from dcs_gcs.flow.double_gyre import DoubleGyre
from dcs_gcs.flow.gridded import GriddedFlow
from dcs_gcs.flow.multi_gyre import MultiGyre
from dcs_gcs.flow.options import LoadOptions
from dcs_gcs.flow.quasi_periodic import QuasiPeriodicFlow
from dcs_gcs.flow.snapshots import sample

#: The built-in analytic flows by name.
BUILTIN_FLOWS: dict[str, type] = {
    "double-gyre": DoubleGyre,
    "multi-gyre": MultiGyre,
    "quasi-periodic": QuasiPeriodicFlow,
}
#: Suffixes read as NetCDF.
NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")
#: The NetCDF loader's options (:class:`~dcs_gcs.flow.netcdf.LoadOptions`).
FILE_OPTIONS = tuple(f.name for f in dataclasses.fields(LoadOptions))


def load_flow(source: str | Path | list[str], **params: Any) -> FlowField:
    """The flow named by ``source``: a built-in name (``double-gyre``, ``multi-gyre``), a
    path to a ``.npz`` / ``.nc`` file, or several NetCDF files as one record (a list or a
    glob pattern such as ``"hycom_*.nc"``).

    Keyword arguments set the built-in flow's parameters (``A``, ``epsilon``, ``omega``,
    grid ``nx``, ``ny``, ``t_end``, ``dt``), or the NetCDF loader's options
    (:class:`~dcs_gcs.flow.netcdf.LoadOptions`: units, depth, time window, bbox, ...).
    Anything that cannot be loaded is a :class:`FlowDataError` naming the source.
    """
    if isinstance(source, list | tuple):
        return _netcdf(source, params)
    text = str(source)
    names = "', '".join(BUILTIN_FLOWS)
    if text in BUILTIN_FLOWS:
        kind = BUILTIN_FLOWS[text]
        given = {k: v for k, v in params.items() if k not in FILE_OPTIONS}
        if len(given) < len(params):
            keys = sorted(set(params) - set(given))
            raise FlowDataError(f"{text}: {', '.join(keys)} apply to flow files only")
        try:
            return kind(**params)
        except TypeError:
            known = ", ".join(f for f in kind.__dataclass_fields__ if f != "bounds")
            raise FlowDataError(
                f"{text}: unknown parameter(s) {', '.join(sorted(params))} (known: {known})"
            ) from None
    unknown = sorted(set(params) - set(FILE_OPTIONS))
    if unknown:
        raise FlowDataError(
            f"{text}: parameters {', '.join(unknown)} apply to the built-in flows only"
        )
    if any(c in text for c in "*?[") and not Path(text).exists():
        return _netcdf(text, params)  # a glob pattern: several files as one record
    path = Path(text)
    if not path.exists():
        raise FlowDataError(f"{path}: no such file (FLOW is '{names}' or a .npz / .nc file)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        if params:
            raise FlowDataError(
                f"{path}: {', '.join(sorted(params))} apply to NetCDF files (a .npz is in "
                "domain units, as saved)"
            )
        return _guard(path, load_npz, path)
    if suffix in NETCDF_SUFFIXES:
        return _netcdf(path, params)
    raise FlowDataError(f"{path}: unknown flow file type '{suffix}' (expected .npz or .nc)")


def load_netcdf(source, **options: Any) -> GriddedFlow:
    """A metric flow from NetCDF file(s): :func:`dcs_gcs.flow.netcdf.load_netcdf` (imported
    when first used: xarray takes a second or two to import)."""
    from dcs_gcs.flow import netcdf

    return netcdf.load_netcdf(source, **options)


def _netcdf(source, params: dict[str, Any]) -> GriddedFlow:
    where = source if isinstance(source, str | Path) else (list(source) or ["(no files)"])[0]
    return _guard(where, load_netcdf, source, **params)


def _guard(where, loader, *args, **kwargs):
    try:
        return loader(*args, **kwargs)
    except (OSError, ValueError) as exc:  # unreadable file, or values of the wrong kind
        raise FlowDataError(f"{where}: {exc}") from None


#: The first bytes of a zip archive (a ``.npz`` is one): a file, or an empty archive.
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def _check_zip(path: Path) -> None:
    """Raise :class:`FlowDataError` when ``path`` is not a zip archive, saying what it looks
    like (``np.load`` would take it for a pickle and talk of ``allow_pickle``)."""
    try:
        with path.open("rb") as f:
            head = f.read(512)
    except OSError as exc:
        raise FlowDataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(ZIP_MAGIC):
        return
    if not head:
        what = "it is empty"
    elif head.startswith(b"\x93NUMPY"):
        what = "it is a single .npy array (save the arrays with numpy.savez)"
    elif head.startswith(b"\x89HDF") or head.startswith(b"CDF"):
        what = "it is a NetCDF / HDF5 file (name it .nc)"
    else:
        try:
            head.decode("utf-8")
            text = True
        except UnicodeDecodeError as exc:  # text cut in the middle of a character is text
            text = exc.start >= len(head) - 3 and b"\x00" not in head
        what = "it is text" if text else f"it starts with the bytes {head[:8]!r}"
    raise FlowDataError(
        f"{path}: not a .npz file (a zip of arrays x, y, t, u, v written by numpy.savez): {what}"
    )


def load_npz(path: str | Path) -> GriddedFlow:
    """A flow from ``.npz``: 1-D ``x``, ``y``, ``t`` and ``u``, ``v`` shaped (t, y, x).

    An optional scalar ``period`` marks the flow as periodic.
    """
    path = Path(path)
    _check_zip(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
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
