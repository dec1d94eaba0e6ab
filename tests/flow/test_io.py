"""Loading flows: built-in names, .npz and CF NetCDF files (built here with xarray)."""

import ast
import io
import zipfile

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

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
from dcs_gcs.flow.gridded import MAX_VALUE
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


# --------------------------------------------------------------------------- the .npz reader
#: dtypes an array of a .npz may have: numbers of every width and byte order, and others.
DTYPES = ["<f8", ">f8", "<f4", "<f2", "<i8", ">i4", "|i1", "|u1", "|b1", "<c16", "<U3", "<M8[s]"]


@st.composite
def npz_files(draw):
    """The arrays of a small flow .npz, some of them replaced: another dtype, shape or
    values (NaN, infinities, 1e308), a period of any shape and value."""
    nt, ny, nx = draw(st.integers(3, 5)), draw(st.integers(2, 5)), draw(st.integers(2, 5))
    values = st.floats(-10, 10, allow_nan=False)
    arrays = {
        "x": np.linspace(0.0, 2.0, nx),
        "y": np.linspace(0.0, 1.0, ny),
        "t": np.arange(nt) * 0.5,
        "u": draw(hnp.arrays(float, (nt, ny, nx), elements=values)),
        "v": draw(hnp.arrays(float, (nt, ny, nx), elements=values)),
    }
    if draw(st.booleans()):
        arrays["period"] = np.float64(draw(st.floats(0.1, 100)))
    for name in draw(st.lists(st.sampled_from([*arrays, "period"]), max_size=2, unique=True)):
        shape = draw(
            st.one_of(
                st.just(np.shape(arrays.get(name, 0.0))),
                hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
            )
        )
        dtype = draw(st.sampled_from(DTYPES))
        arrays[name] = draw(hnp.arrays(dtype, shape))
    return arrays


@settings(max_examples=60)
@given(arrays=npz_files(), compressed=st.booleans())
def test_any_npz_is_a_checked_flow_or_a_named_error(tmp_path_factory, arrays, compressed):
    """Whatever the arrays' dtypes, shapes and values, the reader gives a flow whose axes
    increase and are finite, whose velocities are finite and bounded on its valid cells and
    equal to the file's there, or refuses naming the file."""
    path = tmp_path_factory.mktemp("npz") / "f.npz"
    (np.savez_compressed if compressed else np.savez)(path, **arrays)
    try:
        flow = load_npz(path)
    except FlowDataError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)
        return
    for axis in (flow.x, flow.y, flow.t):
        assert np.all(np.isfinite(axis)) and np.all(np.diff(axis) > 0)
    assert flow.u.shape == flow.v.shape == (flow.t.size, flow.y.size, flow.x.size)
    for c in (flow.u, flow.v):
        on_valid = c[:, flow.valid]
        assert np.all(np.isfinite(on_valid)) and np.abs(on_valid).max() <= MAX_VALUE
    assert np.array_equal(flow.valid, ~np.isnan(flow.u + flow.v).any(axis=0))
    if all(arrays[a][0] < arrays[a][-1] for a in "xyt"):  # not flipped: the file's values
        u = np.asarray(arrays["u"], float)
        assert np.array_equal(flow.u[:, flow.valid], u[:, flow.valid])
    assert flow.period is None or 0 < flow.period < np.inf


@settings(max_examples=60)
@given(data=st.data())
def test_a_damaged_npz_is_read_or_named(tmp_path_factory, data):
    """Any byte of a .npz changed, a run of bytes cut out, or the file truncated: read (a
    byte of the values) or refused naming the file, never a zip or zlib exception."""
    folder = tmp_path_factory.mktemp("npz")
    good = folder / "good.npz"
    compressed = data.draw(st.booleans())
    (save_npz if not compressed else _save_compressed)(good, DoubleGyre(nx=4, ny=3, dt=2.5))
    raw = bytearray(good.read_bytes())
    at = data.draw(st.integers(0, len(raw) - 1))
    how = data.draw(st.sampled_from(["byte", "cut", "truncate"]))
    if how == "byte":
        raw[at] = data.draw(st.integers(0, 255))
    elif how == "cut":
        del raw[at : at + data.draw(st.integers(1, 64))]
    else:
        del raw[at:]
    bad = folder / "bad.npz"
    bad.write_bytes(bytes(raw))
    try:
        load_npz(bad)
    except FlowDataError as exc:
        assert str(exc).startswith(f"{bad}: ")


def _save_compressed(path, flow):
    grid, snaps = flow.grid(), sample(flow)
    np.savez_compressed(path, x=grid.x, y=grid.y, t=grid.t, u=snaps.u, v=snaps.v)


@pytest.mark.parametrize(
    "header, problem",
    [
        (
            {"shape": (10**12,)},
            r"declares shape \(1000000000000,\) of float64 \(8000000000000 bytes",
        ),
        ({"shape": (201, 10, 20, 10**9)}, "declares shape"),
        ({"descr": "|O"}, r"holds Python objects \(a pickle\)"),
        ({"descr": "<U3"}, "has dtype <U3, not numbers"),
    ],
)
def test_an_npy_header_that_lies_is_named_before_anything_is_allocated(tmp_path, header, problem):
    """np.load allocates what a member's header declares (8 TB for a changed digit); the
    reader checks the header against the member's size first, and names the array."""
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.arange(20.0))
    data = buf.getvalue()
    length = int.from_bytes(data[8:10], "little")
    fields = {**ast.literal_eval(data[10 : 10 + length].decode("latin1")), **header}
    text = repr(fields).encode("latin1")
    text += b" " * (64 - (11 + len(text)) % 64) + b"\n"
    member = data[:8] + len(text).to_bytes(2, "little") + text + data[10 + length :]
    path = tmp_path / "lies.npz"
    with zipfile.ZipFile(path, "w") as z:
        for name in ("y", "t", "u", "v"):
            z.writestr(f"{name}.npy", data)
        z.writestr("x.npy", member)
    with pytest.raises(FlowDataError, match=problem) as err:
        load_npz(path)
    assert str(err.value).startswith(f"{path}: array 'x'")


def test_an_npz_larger_than_memory_is_refused(tmp_path, monkeypatch):
    from dcs_gcs.flow import io as flow_io

    path = tmp_path / "big.npz"
    save_npz(path, GYRE)
    monkeypatch.setattr(flow_io, "_memory_bytes", lambda: 100_000)
    with pytest.raises(FlowDataError, match="more than 50% of this machine's memory"):
        load_npz(path)


def test_a_period_must_be_one_positive_number(tmp_path):
    grid, snaps = GYRE.grid(), sample(GYRE)
    for period, problem in (([10.0, 20.0], r"one number, got shape \(2,\)"), (np.inf, "finite")):
        path = tmp_path / "p.npz"
        np.savez(path, x=grid.x, y=grid.y, t=grid.t, u=snaps.u, v=snaps.v, period=period)
        with pytest.raises(FlowDataError, match=problem):
            load_npz(path)
