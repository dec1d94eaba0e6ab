"""Mutations of flow files (``.npz`` and NetCDF) as replayable recipes.

Like :mod:`mutate`, a mutation is a list of JSON operations applied to a seed; here the seed
is a set of arrays (``.npz``) or an xarray Dataset read raw (NetCDF: ``decode_cf=False``, so
units, fill values and calendars are plain attributes to mutate), and the file is written
again after the operations, then optionally mutated byte by byte (:func:`mutate.apply_bytes`).

Array operations (``.npz``; ``name`` an array) and their NetCDF counterparts (``name`` a
variable, ``dim`` a dimension):

- ``["drop", name]``, ``["rename", name, new]``, ``["extra", name, value]`` (a new array);
- ``["dtype", name, dtype]`` (``object`` pickles the array in a ``.npz``);
- ``["set", name, where, value]`` (one element, ``where`` a fraction of the size),
  ``["fill", name, value]`` (a constant array: a uniform or zero flow),
  ``["slab", name, axis, where, value]`` (one index along an axis: a whole snapshot, a row);
- ``["shape", name, kind]`` with kind ``T`` (transposed), ``ravel``, ``scalar``, ``empty``,
  ``newaxis``, ``first`` (one index along axis 0), ``two``, ``droplast`` (the last index
  along the last axis), ``tile`` (axis 0 twice);
- ``["order", name, kind, where]`` with kind ``reverse``, ``swap`` (two neighbours along
  axis 0), ``repeat`` (an index the same as the one before);
- ``["scale", name, factor]``;
- ``.npz`` only: ``["header", name, fields]`` (the member's ``.npy`` header declares other
  ``shape``, ``descr`` or ``fortran_order`` than its data: a huge shape, a pickle, another
  byte order), ``["twice", name]`` (the member written twice in the zip), ``["crop",
  [nt, ny, nx]]`` (axes and velocities cut together: a tiny but consistent grid);
- NetCDF only: ``["attr", name, attribute, value]`` (``None`` deletes; ``name`` ``""`` is the
  file's own attributes), ``["isel", dim, kind]`` (``empty``, ``one``, ``two``, ``head``:
  the dimension cut to 0, 1, 2 or half its length), ``["flip", dim]`` (data and coordinate
  reversed together), ``["transpose", name]``, ``["squeeze", name, dim]`` (one index of a
  dimension of one variable only), ``["expand", name]`` (a new dimension of length 2),
  ``["rename_dim", dim, new]``, ``["grow", n]`` (a record of ``n`` snapshots of which only
  the first ones and the last are written: a huge dimension in a small file).
"""

from __future__ import annotations

import ast
import contextlib
import io
import random
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any

import mutate
import numpy as np

#: Values written into arrays (``{"$": ...}`` as in :data:`mutate.PALETTE`).
FLOATS: list[Any] = [
    {"$": "nan"}, {"$": "inf"}, {"$": "-inf"}, 1e308, -1e308, 1e300, 1e30, 1e13, 0.0, -0.0,
    1e-300, 5e-324, -1.0, 1.0, 1e6, 3.4e38,
]  # fmt: skip
DTYPES = [
    "float32", "float16", "int8", "int16", "int64", "uint8", "complex128", "bool", "U8", "S4",
    "object", "datetime64[s]", "timedelta64[s]", "V8",
]  # fmt: skip
NC_DTYPES = ["float32", "int8", "int16", "int32", "int64", "uint8", "S1", "str", "float64"]
SHAPES = ["T", "ravel", "scalar", "empty", "newaxis", "first", "two", "droplast", "tile"]
ORDERS = ["reverse", "swap", "repeat"]
#: Grids ``(nt, ny, nx)`` a ``.npz`` is cropped to: degenerate but consistent flows.
CROPS = [[3, 2, 2], [3, 1, 3], [2, 3, 3], [3, 2, 3], [201, 2, 2], [4, 2, 20], [3, 10, 2]]
FACTORS = [-1.0, 0.0, 1e-300, 1e300, 1e6, 1e-6, 1e308, 1e-12, 1e12]
#: What an ``.npy`` header may be made to declare.
HEADERS: list[dict[str, Any]] = [
    {"shape": [10**12]}, {"shape": [2**62, 2]}, {"shape": [201, 10, 20, 10**9]}, {"shape": []},
    {"shape": [0]}, {"shape": [3]}, {"shape": [-1]}, {"descr": "|O"}, {"descr": ">f8"},
    {"descr": "<i2"}, {"descr": "<U3"}, {"descr": "bogus"}, {"descr": "<c16"},
    {"fortran_order": True}, {"shape": "x"},
]  # fmt: skip
#: Attribute values tried on NetCDF variables.
ATTRIBUTES: dict[str, list[Any]] = {
    "units": [
        None, "", "m/s", "cm/s", "knots", "furlongs/fortnight", "m", "degrees", "1", "s", "km",
        "days since 1900-01-01", "hours since 2016-02-31", "seconds since 0000-00-00",
        "weeks since 2016", "bogus since bogus", "m s-1 s-1", "degrees_east", "degrees_north",
        5, 1e308, [1, 2], "\u0000",
    ],
    "calendar": [None, "noleap", "360_day", "bogus", "", "julian", "all_leap"],
    "standard_name": [
        None, "", "eastward_sea_water_velocity", "northward_sea_water_velocity",
        "sea_water_x_velocity", "upward_sea_water_velocity", "time", "latitude", "longitude",
    ],
    "grid_mapping": [None, "nowhere", "crs", "uo", ""],
    "_FillValue": [None, 0.0, 1e20, {"$": "nan"}, -1.0],
    "scale_factor": [0.0, {"$": "nan"}, 1e300, -1.0, 1e-30, "x"],
    "add_offset": [{"$": "inf"}, 1e30, -1.0, "x"],
    "positive": [None, "down", "up", "sideways"],
    "axis": [None, "T", "X", "Y", "Z", "Q"],
    "grid_mapping_name": [None, "bogus", "polar_stereographic", "latitude_longitude"],
    "coordinates": ["nav_lon nav_lat", "nowhere", ""],
}  # fmt: skip
NC_FORMATS = ["NETCDF4", "NETCDF3_64BIT"]
NC_KINDS = ["empty", "one", "two", "head"]


def _where(size: int, fraction: float) -> int:
    return min(int(fraction * size), max(size - 1, 0))


# --------------------------------------------------------------------------- arrays
def random_array_ops(
    rng: random.Random, names: list[str], count: int, netcdf: bool = False, dims: list[str] = ()
) -> list[list[Any]]:
    """``count`` operations on the arrays (variables) ``names`` (and dimensions ``dims``)."""
    ops: list[list[Any]] = []
    kinds = ["set", "set", "fill", "slab", "dtype", "shape", "order", "order", "scale"]
    kinds += ["drop", "rename", "extra"]
    if netcdf:
        kinds += ["attr"] * 6 + ["isel", "flip", "transpose", "squeeze", "expand", "rename_dim"]
        kinds += ["grow"]
    else:
        kinds += ["header", "header", "twice", "crop", "crop"]
    for _ in range(count):
        kind = rng.choice(kinds)
        name = rng.choice(names)
        frac = round(rng.random(), 3)
        if kind == "set":
            ops.append(["set", name, frac, rng.choice(FLOATS)])
        elif kind == "fill":
            ops.append(["fill", name, rng.choice([*FLOATS, 0.5, 0.5])])
        elif kind == "slab":
            ops.append(["slab", name, rng.choice([0, 1, 2, -1]), frac, rng.choice(FLOATS)])
        elif kind == "dtype":
            ops.append(["dtype", name, rng.choice(NC_DTYPES if netcdf else DTYPES)])
        elif kind == "shape":
            ops.append(["shape", name, rng.choice(SHAPES)])
        elif kind == "order":
            ops.append(["order", name, rng.choice(ORDERS), frac])
        elif kind == "scale":
            ops.append(["scale", name, rng.choice(FACTORS)])
        elif kind == "drop":
            ops.append(["drop", name])
        elif kind == "rename":
            ops.append(["rename", name, rng.choice(["U", "x ", "", "uo", "t", "u", "time"])])
        elif kind == "extra":
            ops.append(["extra", rng.choice(["w", "period", "mask", "angle"]), rng.choice(FLOATS)])
        elif kind == "header":
            ops.append(["header", name, rng.choice(HEADERS)])
        elif kind == "twice":
            ops.append(["twice", name])
        elif kind == "crop":
            ops.append(["crop", rng.choice(CROPS)])
        elif kind == "attr":
            attribute = rng.choice(sorted(ATTRIBUTES))
            target = rng.choice([*names, ""]) if rng.random() < 0.9 else ""
            ops.append(["attr", target, attribute, rng.choice(ATTRIBUTES[attribute])])
        elif kind in ("isel", "flip", "rename_dim") and dims:
            dim = rng.choice(dims)
            if kind == "isel":
                ops.append(["isel", dim, rng.choice(NC_KINDS)])
            elif kind == "flip":
                ops.append(["flip", dim])
            else:
                ops.append(["rename_dim", dim, rng.choice(["time", "t", "x", "lat", "depth", "z"])])
        elif kind in ("transpose", "expand"):
            ops.append([kind, name])
        elif kind == "grow":
            ops.append(["grow", rng.choice(GROW)])
        elif kind == "squeeze" and dims:
            ops.append(["squeeze", name, rng.choice(dims)])
    return ops


def _value(v: Any) -> float:
    return float(mutate.value_of(v))


def change_array(a: np.ndarray, op: list[Any]) -> np.ndarray:
    """``a`` after one of the operations on values, shapes and order (a new array)."""
    kind = op[0]
    a = np.array(a)
    if kind in ("set", "fill", "slab", "scale") and a.dtype.kind not in "biuf":
        return a  # values of a number into strings, dates or objects: not this operation
    with np.errstate(all="ignore"):
        if kind == "set" and a.size:
            flat = a.astype(float).ravel() if a.dtype.kind in "iub" else a.ravel().copy()
            flat[_where(a.size, op[2])] = _value(op[3])
            return flat.reshape(a.shape)
        if kind == "fill":
            return np.full(a.shape, _value(op[2]))
        if kind == "slab" and a.ndim:
            axis = op[2] % a.ndim
            out = a.astype(float)
            index = [slice(None)] * a.ndim
            index[axis] = _where(a.shape[axis], op[3])
            if a.shape[axis]:
                out[tuple(index)] = _value(op[4])
            return out
        if kind == "dtype":
            if op[2] == "object":
                return a.astype(object)
            try:
                return a.astype(op[2])
            except (TypeError, ValueError):
                return a
        if kind == "shape":
            return _reshape(a, op[2])
        if kind == "order" and a.ndim and a.shape[0] >= 2:
            i = max(_where(a.shape[0], op[3]), 1)
            if op[2] == "reverse":
                return a[::-1].copy()
            out = a.copy()
            if op[2] == "swap":
                out[[i - 1, i]] = out[[i, i - 1]]
            else:
                out[i] = out[i - 1]
            return out
        if kind == "scale" and a.dtype.kind in "iuf":
            return a * op[2]
    return a


def _reshape(a: np.ndarray, kind: str) -> np.ndarray:
    if kind == "T":
        return a.T.copy()
    if kind == "ravel":
        return a.ravel()
    if kind == "scalar":
        return np.array(a.flat[0] if a.size else 0.0)
    if kind == "newaxis":
        return a[None]
    if not a.ndim:
        return a
    if kind == "empty":
        return a[:0]
    if kind == "first":
        return a[:1]
    if kind == "two":
        return a[:2]
    if kind == "droplast":
        return a[..., :-1]
    if kind == "tile":
        return np.concatenate([a, a])
    return a


def apply_arrays(arrays: dict[str, np.ndarray], ops: list[list[Any]]):
    """The arrays after the operations, the header overrides and the names written twice."""
    arrays = {k: np.array(v) for k, v in arrays.items()}
    headers: dict[str, dict[str, Any]] = {}
    twice: list[str] = []
    for op in ops:
        kind, name = op[0], op[1]
        if kind == "crop":  # every array of the grid cut to (nt, ny, nx) together
            nt, ny, nx = op[1]
            cuts = {"t": (slice(nt),), "y": (slice(ny),), "x": (slice(nx),)}
            cuts.update(u=(slice(nt), slice(ny), slice(nx)), v=(slice(nt), slice(ny), slice(nx)))
            for key, cut in cuts.items():
                if key in arrays and arrays[key].ndim == len(cut):
                    arrays[key] = arrays[key][cut]
            continue
        if kind == "extra":
            arrays[name] = np.array(_value(op[2]))
        elif name not in arrays:
            continue
        elif kind == "drop":
            del arrays[name]
        elif kind == "rename":
            arrays[op[2]] = arrays.pop(name)
        elif kind == "header":
            headers.setdefault(name, {}).update(op[2])
        elif kind == "twice":
            twice.append(name)
        else:
            arrays[name] = change_array(arrays[name], op)
    return arrays, headers, twice


#: A fixed time stamp for zip members, so that a recipe rebuilds its file byte for byte.
_STAMP = (2020, 1, 1, 0, 0, 0)


def _npy(a: np.ndarray, header: dict[str, Any] | None) -> bytes:
    buf = io.BytesIO()
    if a.dtype.hasobject:
        np.lib.format.write_array(buf, a, allow_pickle=True)
        if not header:
            return buf.getvalue()
        data = buf.getvalue()
        return _with_header(data, header)
    np.lib.format.write_array(buf, a, allow_pickle=False)
    data = buf.getvalue()
    return _with_header(data, header) if header else data


def _with_header(data: bytes, header: dict[str, Any]) -> bytes:
    """The ``.npy`` bytes ``data`` (format 1.0) with header fields replaced, data unchanged."""
    length = int.from_bytes(data[8:10], "little")
    fields = ast.literal_eval(data[10 : 10 + length].decode("latin1"))
    fields.update({k: tuple(v) if k == "shape" and isinstance(v, list) else v
                   for k, v in header.items()})  # fmt: skip
    text = repr(fields).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text += b" " * pad + b"\n"
    return data[:8] + len(text).to_bytes(2, "little") + text + data[10 + length :]


def write_npz(
    arrays: dict[str, np.ndarray],
    compressed: bool,
    headers: dict[str, dict[str, Any]] | None = None,
    twice: list[str] = (),
) -> bytes:
    """The ``.npz`` (a zip of ``NAME.npy``) of ``arrays``, as :func:`numpy.savez` writes it
    but with fixed time stamps."""
    headers = headers or {}
    out = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    with zipfile.ZipFile(out, "w", method) as z, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a name twice, when asked for
        for name, a in arrays.items():
            for _ in range(1 + twice.count(name)):
                info = zipfile.ZipInfo(f"{name}.npy", _STAMP)
                info.compress_type = method
                z.writestr(info, _npy(a, headers.get(name)))
    return out.getvalue()


def npz_recipe(rng: random.Random, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    mode = rng.choices(["arrays", "bytes", "both"], weights=[70, 20, 10])[0]
    recipe: dict[str, Any] = {"arrays": [], "bytes": [], "compressed": rng.random() < 0.4}
    if mode in ("arrays", "both"):
        names = sorted(arrays)
        recipe["arrays"] = random_array_ops(rng, names, rng.choice([1, 1, 1, 2, 3]))
    if mode in ("bytes", "both"):
        size = len(write_npz(arrays, recipe["compressed"]))
        recipe["bytes"] = mutate.random_byte_ops(rng, size, rng.choice([1, 1, 2, 8]))
    return recipe


def npz_bytes(arrays: dict[str, np.ndarray], recipe: dict[str, Any]) -> bytes:
    changed, headers, twice = apply_arrays(arrays, recipe["arrays"])
    data = write_npz(changed, recipe["compressed"], headers, twice)
    return mutate.apply_bytes(data, recipe["bytes"])


# --------------------------------------------------------------------------- NetCDF
def open_raw(path: str | Path):
    """A NetCDF file as an in-memory Dataset of its raw values and attributes."""
    import xarray as xr

    with xr.open_dataset(path, decode_cf=False, decode_timedelta=False) as ds:
        ds = ds.load()
    for var in ds.variables.values():
        var.encoding = {}
    return ds


def nc_recipe(rng: random.Random, ds) -> dict[str, Any]:
    mode = rng.choices(["ds", "bytes", "both"], weights=[75, 15, 10])[0]
    recipe: dict[str, Any] = {"ds": [], "bytes": [], "format": rng.choice(NC_FORMATS)}
    if mode in ("ds", "both"):
        names = sorted(str(n) for n in ds.variables)
        dims = sorted(str(d) for d in ds.dims)
        recipe["ds"] = random_array_ops(rng, names, rng.choice([1, 1, 1, 2, 3]), True, dims)
    if mode in ("bytes", "both"):
        size = len(write_nc(ds, recipe["format"]))
        recipe["bytes"] = mutate.random_byte_ops(rng, size, rng.choice([1, 1, 2, 8]))
    return recipe


def apply_dataset(ds, op: list[Any]):
    """``ds`` after one operation (a new Dataset; an operation that does not apply is
    skipped)."""
    import xarray as xr

    kind, name = op[0], op[1]
    if kind == "attr":
        attrs = (
            dict(ds.attrs if name == "" else ds[name].attrs)
            if (name == "" or name in ds.variables)
            else None
        )
        if attrs is None:
            return ds
        value = op[3] if op[3] is None else mutate.value_of(op[3])
        if value is None:
            attrs.pop(op[2], None)
        else:
            attrs[op[2]] = value
        ds = ds.copy()
        if name == "":
            ds.attrs = attrs
        else:
            ds[name].attrs = attrs
        return ds
    if kind in ("isel", "flip", "rename_dim"):
        if name not in ds.dims:
            return ds
        n = ds.sizes[name]
        if kind == "isel":
            stop = {"empty": 0, "one": 1, "two": 2, "head": n // 2}[op[2]]
            return ds.isel({name: slice(0, stop)})
        if kind == "flip":
            return ds.isel({name: slice(None, None, -1)})
        if op[2] in ds.dims or op[2] in ds.variables:
            return ds
        return (
            ds.swap_dims({name: op[2]}) if name in ds.variables else ds.rename_dims({name: op[2]})
        )
    if kind == "extra":
        return ds.assign({name: ((), _value(op[2]))}) if name not in ds.variables else ds
    if name not in ds.variables:
        return ds
    var = ds[name].variable
    if kind == "drop":
        return ds.drop_vars(name)
    if kind == "rename":
        if not op[2] or op[2] in ds.variables or op[2] in ds.dims:
            return ds
        return ds.rename_vars({name: op[2]})
    if kind == "transpose":
        return ds.assign({name: var.transpose(*var.dims[::-1])}) if name not in ds.dims else ds
    if kind == "squeeze":
        if op[2] not in var.dims or name in ds.dims:
            return ds
        return ds.assign({name: var.isel({op[2]: 0})})
    if kind == "expand":
        if name in ds.dims:
            return ds
        return ds.assign({name: var.set_dims({"extra": 2, **var.sizes})})
    if kind == "dtype" and op[2] == "str":
        values = np.asarray(var.values).astype(str).astype(object)
    else:
        values = change_array(np.asarray(var.values), op)
    if values.ndim != var.ndim or (name in ds.dims and values.shape != var.shape):
        if name in ds.dims:
            return ds
        dims = tuple(f"{name}_{k}" for k in range(values.ndim))
        return ds.assign({name: xr.Variable(dims, values, var.attrs)})
    if values.shape != var.shape:
        dims = tuple(f"{name}_{k}" for k in range(values.ndim))
        return ds.assign({name: xr.Variable(dims, values, var.attrs)})
    return ds.assign({name: xr.Variable(var.dims, values, var.attrs)})


#: Names of record (time) dimensions: written unlimited, so that a byte operation can
#: reach a NetCDF-3 file's record count and ``grow`` can lengthen the record.
RECORD_DIMS = ("time", "time_counter", "ocean_time", "t")
#: Record lengths ``["grow", n]`` makes (NetCDF-4: the new records are never written, so the
#: file stays small while it declares up to 10**5 snapshots).
GROW = [10**3, 10**4, 10**5]


def write_nc(ds, fmt: str, grow: int = 0) -> bytes:
    """The NetCDF bytes of ``ds`` (raw values and attributes) in format ``fmt``; ``grow``
    (NetCDF-4) lengthens the record dimension to that many entries, its coordinate
    continued in equal steps and only the last record of the other variables written."""
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NaN cast to an integer type, when asked for
        path = Path(tmp) / "f.nc"
        record = [d for d in ds.dims if d in RECORD_DIMS][:1]
        ds.to_netcdf(path, format=fmt, engine="netcdf4", unlimited_dims=record)
        if grow and record and fmt == "NETCDF4":
            _grow(path, record[0], grow)
        return path.read_bytes()


def _grow(path: Path, dim: str, n: int) -> None:
    import netCDF4

    with netCDF4.Dataset(path, "a") as f:
        size = f.dimensions[dim].size
        if size < 2 or n <= size:
            return
        coord = f.variables.get(dim)
        if coord is not None and coord.ndim == 1 and coord.dtype.kind in "iuf":
            old = np.asarray(coord[:size], dtype=float)
            step = (old[-1] - old[0]) / (size - 1)
            coord[size:n] = old[-1] + step * np.arange(1, n - size + 1)
        for name, var in f.variables.items():
            if var.dimensions[:1] == (dim,) and name != dim:
                var[n - 1] = var[0]


def nc_bytes(ds, recipe: dict[str, Any]) -> bytes:
    """The mutated file: the dataset operations (each skipped if the file with it cannot be
    written, so that a recipe always makes a file), a longer record, then the byte
    operations."""
    grow = max([op[1] for op in recipe["ds"] if op[0] == "grow"], default=0)
    data = write_nc(ds, recipe["format"])
    for op in recipe["ds"]:
        if op[0] == "grow":
            continue
        try:
            changed = apply_dataset(ds, op)
            data = write_nc(changed, recipe["format"])
        except Exception:  # an operation whose file cannot be written is skipped
            continue
        ds = changed
    if grow:
        with contextlib.suppress(Exception):  # a record that cannot be lengthened: as it is
            data = write_nc(ds, recipe["format"], grow)
    return mutate.apply_bytes(data, recipe["bytes"])
