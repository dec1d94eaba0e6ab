"""GriddedFlow: validation with clear errors, NaN cells, flipped axes, interpolation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import Grid, GriddedFlow, sample


def _data(nt=4, ny=3, nx=5):
    x, y, t = np.linspace(0, 2, nx), np.linspace(0, 1, ny), np.linspace(0, 3, nt)
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    return x, y, t, X + 2 * Y + 3 * T, X * Y - T  # both linear in each axis


def test_shapes_axes_and_bounds():
    x, y, t, u, v = _data()
    flow = GriddedFlow(x, y, t, u, v, period=3.0)
    assert (flow.bounds.xmin, flow.bounds.xmax, flow.bounds.ymax) == (0, 2, 1)
    assert flow.valid.all() and flow.period == 3.0
    g = flow.grid()
    assert g.x is flow.x and g.t.size == 4


def test_trilinear_interpolation_in_space_and_time():
    x, y, t, u, v = _data()
    flow = GriddedFlow(x, y, t, u, v)
    xs, ys, ts = np.array([0.3, 1.7]), np.array([0.25, 0.9]), np.array([0.4, 2.6])
    uu, vv = flow.velocity(xs, ys, ts)
    np.testing.assert_allclose(uu, xs + 2 * ys + 3 * ts)  # exact for a linear field
    # u is linear; v = x*y - t is bilinear: exact too at any point
    np.testing.assert_allclose(vv, xs * ys - ts)


def test_interpolation_broadcasts_and_clamps():
    x, y, t, u, v = _data()
    flow = GriddedFlow(x, y, t, u, v)
    uu, _ = flow.velocity(np.array([[0.5], [1.0]]), 0.5, np.array([0.0, 1.0, 2.0]))
    assert uu.shape == (2, 3)
    outside, _ = flow.velocity(5.0, -1.0, 10.0)  # beyond x, y and t: nearest boundary
    assert outside == pytest.approx(2 + 0 + 9)


def test_periodic_time_wraps():
    x, y, t, u, v = _data(nt=4)
    flow = GriddedFlow(x, y, t, u, v, period=3.0)
    a, _ = flow.velocity(0.5, 0.5, 1.25)
    b, _ = flow.velocity(0.5, 0.5, 1.25 + 3.0)
    assert a == pytest.approx(b)


def test_decreasing_axes_are_flipped():
    x, y, t, u, v = _data()
    flow = GriddedFlow(x[::-1], y[::-1], t[::-1], u[::-1, ::-1, ::-1], v[::-1, ::-1, ::-1])
    ref = GriddedFlow(x, y, t, u, v)
    np.testing.assert_array_equal(flow.x, x)
    np.testing.assert_array_equal(flow.t, t)
    np.testing.assert_array_equal(flow.u, ref.u)
    np.testing.assert_array_equal(flow.v, ref.v)


def test_nan_cells_are_dropped_from_the_candidates():
    x, y, t, u, v = _data()
    u[2, 1, 3] = np.nan  # missing in one snapshot only
    v[:, 0, 0] = np.nan  # land
    flow = GriddedFlow(x, y, t, u, v)
    assert not flow.valid[1, 3] and not flow.valid[0, 0] and flow.valid.sum() == 13
    snaps = sample(flow)
    assert snaps.n_locations == 13
    assert np.isfinite(snaps.matrix()).all()
    assert not any((p == [x[3], y[1]]).all() for p in snaps.points)
    assert np.isnan(snaps.u[:, 1, 3]).all()  # the whole cell, not just the NaN snapshot


def test_resampling_marks_points_near_invalid_cells_invalid():
    x, y, t, u, v = _data()
    u[:, 0, 0] = np.nan
    flow = GriddedFlow(x, y, t, u, v)
    fine = Grid(np.linspace(0, 2, 9), np.linspace(0, 1, 5), t)
    snaps = sample(flow, fine)
    # cell (0, 0) touches fine points with x <= 0.5 and y <= 0.5
    expected = ~((fine.x[None, :] < 0.5) & (fine.y[:, None] < 0.5))
    np.testing.assert_array_equal(snaps.valid, expected)
    assert np.isfinite(snaps.matrix()).all()


def test_all_nan_fails():
    x, y, t, u, v = _data()
    u[0] = np.nan  # every cell is NaN in the first snapshot
    with pytest.raises(FlowDataError, match="every cell is NaN"):
        GriddedFlow(x, y, t, u, v, source="f.npz")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: {**d, "u": d["u"][:, :, :4]}, r"'u' has shape \(4, 3, 4\), expected"),
        (lambda d: {**d, "v": d["v"].T}, "'v' has shape"),
        (lambda d: {**d, "t": d["t"][:2], "u": d["u"][:2], "v": d["v"][:2]}, "2 snapshots"),
        (lambda d: {**d, "x": np.array([0, 1, 0.5, 1.5, 2.0])}, "axis 'x' is not monotonic"),
        (lambda d: {**d, "y": np.array([0.0, 0.0, 1.0])}, "axis 'y' is not monotonic"),
        (lambda d: {**d, "t": np.array([0, 1, np.nan, 3])}, "axis 't' has a non-finite"),
        (lambda d: {**d, "x": np.zeros((5, 1))}, "axis 'x' must be 1-D"),
        (lambda d: {**d, "u": np.where(d["u"] > 8, np.inf, d["u"])}, "'u' has an infinite"),
    ],
)
def test_bad_data_names_the_problem(change, message):
    x, y, t, u, v = _data()
    d = change({"x": x, "y": y, "t": t, "u": u, "v": v})
    with pytest.raises(FlowDataError, match=message) as info:
        GriddedFlow(d["x"], d["y"], d["t"], d["u"], d["v"], source="flow.npz")
    assert str(info.value).startswith("flow.npz: ")
    assert "\n" not in str(info.value)


def test_bad_period():
    x, y, t, u, v = _data()
    with pytest.raises(FlowDataError, match="period must be positive"):
        GriddedFlow(x, y, t, u, v, period=0.0)


@settings(max_examples=60)
@given(
    where=st.tuples(st.integers(0, 3), st.integers(0, 2), st.integers(0, 4)),
    value=st.one_of(st.floats(min_value=1.0000001e12), st.floats(max_value=-1.0000001e12)),
    name=st.sampled_from(["u", "v"]),
    nan_elsewhere=st.booleans(),
)
def test_a_value_no_flow_has_is_named_where_it_is(where, value, name, nan_elsewhere):
    """An infinity or a velocity beyond MAX_VALUE anywhere (NaN cells beside it or not) is
    refused, naming the component and its (t, y, x) index."""
    d = dict(zip("xytuv", _data(), strict=True))
    d[name] = d[name].copy()
    d[name][where] = value
    if nan_elsewhere:
        d["u" if name == "v" else "v"][:, 0, 0] = np.nan
    with pytest.raises(FlowDataError) as err:
        GriddedFlow(d["x"], d["y"], d["t"], d["u"], d["v"], source="f.npz")
    assert f"'{name}' has " in str(err.value) and str(where) in str(err.value)


@pytest.mark.parametrize(
    ("axis", "values", "message"),
    [
        ("x", np.array([0, 1, 2, 3, 1e13]), r"axis 'x' has 1e\+13 at index 4, beyond"),
        ("x", np.array([0, 1e-300, 2e-300, 3e-300, 4e-300]), "spans 4e-300"),
        ("t", np.array([0, 1e-9, 1, 2]), "steps down to 1e-09"),
        ("y", np.array(["a", "b", "c"]), "not numbers"),
    ],
)
def test_axes_the_interpolant_cannot_take_are_named(axis, values, message):
    d = dict(zip("xytuv", _data(), strict=True))
    d[axis] = values
    with pytest.raises(FlowDataError, match=message):
        GriddedFlow(d["x"], d["y"], d["t"], d["u"], d["v"], source="f.npz")


def test_an_all_nan_snapshot_is_named():
    x, y, t, u, v = _data()
    v[2] = np.nan
    with pytest.raises(FlowDataError, match=r"snapshot 2, t = 2, is NaN everywhere"):
        GriddedFlow(x, y, t, u, v, source="f.npz")


def test_an_infinite_period_is_refused():
    x, y, t, u, v = _data()
    with pytest.raises(FlowDataError, match="period must be positive and finite"):
        GriddedFlow(x, y, t, u, v, period=np.inf)
