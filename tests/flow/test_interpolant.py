"""The gridded-flow interpolant: cubic splines in space, local cubic Hermite in time; values
and derivatives exact for fields cubic in space and quadratic in time, agreeing with scipy's
splines at the snapshots, the same for a lazily loaded flow, land filled from the water."""

import numpy as np
import pytest
from scipy.interpolate import NdBSpline, make_interp_spline

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.flow.interpolant import GridSpline, fill_invalid


def _axes():
    """Non-uniform increasing axes (t, y, x)."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.5, 1.5, 9))
    y = np.cumsum(rng.uniform(0.05, 0.15, 8))
    x = np.cumsum(rng.uniform(0.1, 0.3, 11))
    return t, y, x


def _cubic(t, y, x):
    """A field cubic along x and y, quadratic along t."""
    return x**3 - 2 * x * y**2 + t**2 * y + 0.5 * t**2 - x * t + 1.0


def _cubic_derivatives(t, y, x):
    """Gradient ``(P, 3)`` and Hessian ``(P, 3, 3)`` of :func:`_cubic` in (t, y, x)."""
    one = np.ones_like(t)
    grad = np.column_stack([2 * t * y + t - x, -4 * x * y + t**2, 3 * x**2 - 2 * y**2 - t])
    hess = np.stack(
        [
            np.column_stack([2 * y + 1, 2 * t, -one]),
            np.column_stack([2 * t, -4 * x, -4 * y]),
            np.column_stack([-one, -4 * y, 6 * x]),
        ],
        axis=1,
    )
    return grad, hess


def _random_points(axes, n, rng):
    return np.column_stack([rng.uniform(a[0], a[-1], n) for a in axes])


def test_fields_cubic_in_space_quadratic_in_time_are_exact_with_derivatives():
    axes = _axes()
    T, Y, X = np.meshgrid(*axes, indexing="ij")
    spline = GridSpline.fit(axes, _cubic(T, Y, X)[..., None])
    pts = _random_points(axes, 200, np.random.default_rng(0))
    value, grad, hess = spline(pts, order=2)
    g, h = _cubic_derivatives(*pts.T)
    np.testing.assert_allclose(value[:, 0], _cubic(*pts.T), atol=1e-9)
    np.testing.assert_allclose(grad[:, 0], g, atol=1e-8)
    np.testing.assert_allclose(hess[:, 0], h, atol=1e-6)


def test_at_a_snapshot_the_spline_scipy_fits_to_it():
    axes = _axes()
    rng = np.random.default_rng(1)
    data = rng.standard_normal((*[a.size for a in axes], 2))
    interp = GridSpline.fit(axes, data)
    i = 4
    t, y, x = axes
    coef = make_interp_spline(x, make_interp_spline(y, data[i], axis=0).c, axis=1).c
    reference = NdBSpline(
        (make_interp_spline(y, y).t, make_interp_spline(x, x).t), np.moveaxis(coef, 0, 1), 3
    )
    pts = np.column_stack(
        [np.full(100, t[i]), rng.uniform(y[0], y[-1], 100), rng.uniform(x[0], x[-1], 100)]
    )
    value, grad, hess = interp(pts, order=2)
    np.testing.assert_allclose(value, reference(pts[:, 1:]), atol=1e-10)
    np.testing.assert_allclose(grad[..., 1], reference(pts[:, 1:], nu=(1, 0)), atol=1e-8)
    np.testing.assert_allclose(grad[..., 2], reference(pts[:, 1:], nu=(0, 1)), atol=1e-8)
    np.testing.assert_allclose(hess[..., 1, 2], reference(pts[:, 1:], nu=(1, 1)), atol=1e-6)
    # it interpolates every datum
    T, Y, X = np.meshgrid(*axes, indexing="ij")
    nodes = np.column_stack([T.ravel(), Y.ravel(), X.ravel()])
    np.testing.assert_allclose(interp(nodes)[0], data.reshape(-1, 2), atol=1e-10)


def test_outside_the_data_the_boundary_value_and_no_slope_across_it():
    axes = _axes()
    T, Y, X = np.meshgrid(*axes, indexing="ij")
    spline = GridSpline.fit(axes, _cubic(T, Y, X)[..., None])
    inside = np.array([[axes[0][3], axes[1][-1], axes[2][4]]])
    beyond = inside + np.array([0.0, 0.5, 0.0])  # past the last y
    v_in, g_in, _ = spline(inside, order=2)
    v_out, g_out, h_out = spline(beyond, order=2)
    np.testing.assert_allclose(v_out, v_in)
    assert g_out[0, 0, 1] == 0 and np.all(h_out[0, 0, 1, :] == 0)
    np.testing.assert_allclose(g_out[0, 0, [0, 2]], g_in[0, 0, [0, 2]])


def test_few_snapshots_lower_the_degree_in_time():
    axes = (np.array([0.0, 1.0, 3.0]), *_axes()[1:])  # 3 snapshots: quadratic in t
    T, Y, X = np.meshgrid(*axes, indexing="ij")
    spline = GridSpline.fit(axes, (T**2 * Y + X)[..., None])
    assert spline.axes[0].k == 2  # three snapshots per span
    pts = _random_points(axes, 50, np.random.default_rng(2))
    value, grad = spline(pts, order=1)
    np.testing.assert_allclose(value[:, 0], pts[:, 0] ** 2 * pts[:, 1] + pts[:, 2], atol=1e-10)
    np.testing.assert_allclose(grad[:, 0, 0], 2 * pts[:, 0] * pts[:, 1], atol=1e-9)


def test_land_is_filled_from_the_water_not_with_zero():
    ny, nx = 9, 12
    yy, xx = np.mgrid[0:ny, 0:nx].astype(float)
    field = np.stack([2.0 + 0.3 * xx - 0.2 * yy, 1.0 + 0.1 * xx])  # linear: harmonic
    valid = np.ones((ny, nx), bool)
    valid[3:6, 4:8] = False  # an island
    holes = np.where(valid, field, np.nan)
    filled = fill_invalid(holes, valid)
    np.testing.assert_allclose(filled, field, atol=1e-12)  # the harmonic extension
    # a cell at the grid's edge: the mean of its neighbours
    valid2 = np.ones((ny, nx), bool)
    valid2[0, 0] = False
    out = fill_invalid(np.where(valid2, field[0], np.nan), valid2)
    assert out[0, 0] == pytest.approx((field[0][0, 1] + field[0][1, 0]) / 2)


def test_a_gridded_flow_near_its_coast_keeps_the_waters_velocity():
    x, y, t = np.linspace(0, 2, 21), np.linspace(0, 1, 11), np.linspace(0, 4, 5)
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    u, v = 0.5 + 0.2 * X + 0.1 * T, -0.3 + 0.1 * Y
    land = np.zeros((11, 21), bool)
    land[4:7, 9:12] = True
    flow = GriddedFlow(x, y, t, np.where(land, np.nan, u), np.where(land, np.nan, v))
    # half a cell from the island, in the water a path may reach
    px, py, pt = np.array([0.85, 1.15, 1.0]), np.array([0.5, 0.5, 0.35]), np.array([1.0, 2.5, 3.0])
    uu, vv = flow.velocity(px, py, pt)
    np.testing.assert_allclose(uu, 0.5 + 0.2 * px + 0.1 * pt, atol=1e-9)
    np.testing.assert_allclose(vv, -0.3 + 0.1 * py, atol=1e-9)


def test_derivatives_of_a_gridded_flow_are_those_of_its_velocity():
    gyre = DoubleGyre(nx=30, ny=15, dt=0.05)
    g = gyre.grid()
    u, v = gyre.velocity(g.x[None, None, :], g.y[None, :, None], g.t[:, None, None])
    flow = GriddedFlow(g.x, g.y, g.t, u, v, period=gyre.period)
    rng = np.random.default_rng(4)
    x, y, t = rng.uniform(0.1, 1.9, 40), rng.uniform(0.1, 0.9, 40), rng.uniform(0, 30, 40)
    uv, jac, hess = flow.velocity_derivatives(x, y, t, order=2)
    np.testing.assert_allclose(uv, np.column_stack(flow.velocity(x, y, t)))
    step = 1e-5
    for a, (dx, dy, dt) in enumerate(np.eye(3) * step):
        hi = np.column_stack(flow.velocity(x + dx, y + dy, t + dt))
        lo = np.column_stack(flow.velocity(x - dx, y - dy, t - dt))
        np.testing.assert_allclose(jac[:, :, a], (hi - lo) / (2 * step), atol=1e-6)
        d_hi = flow.velocity_derivatives(x + dx, y + dy, t + dt, order=1)[1]
        d_lo = flow.velocity_derivatives(x - dx, y - dy, t - dt, order=1)[1]
        np.testing.assert_allclose(hess[:, :, :, a], (d_hi - d_lo) / (2 * step), atol=1e-4)
    # periodic: a period later, the same velocity and derivatives
    later = flow.velocity_derivatives(x, y, t + gyre.period, order=2)
    for a, b in zip(later, (uv, jac, hess), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_a_lazy_flow_interpolates_as_the_same_flow_in_memory():
    """A flow read lazily (dask) fits only the snapshots it reads, with the same result."""
    da = pytest.importorskip("dask.array")
    x, y, t = np.linspace(0, 2, 17), np.linspace(0, 1, 9), np.linspace(0, 6, 25)
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    u, v = np.sin(X + T) * np.cos(Y), np.cos(2 * X - T) * Y
    u[:, 3:5, 6:9] = np.nan  # an island
    v[:, 3:5, 6:9] = np.nan
    eager = GriddedFlow(x, y, t, u, v)
    lazy = GriddedFlow(x, y, t, da.from_array(u, chunks=(5, 9, 17)), da.from_array(v, chunks=5))
    assert lazy.lazy and not eager.lazy
    rng = np.random.default_rng(5)
    px, py, pt = rng.uniform(0, 2, 60), rng.uniform(0, 1, 60), rng.uniform(0, 6, 60)
    for a, b in zip(
        lazy.velocity_derivatives(px, py, pt), eager.velocity_derivatives(px, py, pt), strict=True
    ):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_a_lazy_flow_reads_a_long_query_a_part_at_a_time(monkeypatch):
    """Times over the whole record with a frame cache of 6 snapshots: evaluated in groups
    that each need at most 6, never the record at once, with the same values."""
    da = pytest.importorskip("dask.array")
    from dcs_gcs.flow import gridded

    x, y, t = np.linspace(0, 2, 17), np.linspace(0, 1, 9), np.linspace(0, 6, 25)
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    u, v = np.sin(X + T) * np.cos(Y), np.cos(2 * X - T) * Y
    eager = GriddedFlow(x, y, t, u, v)
    lazy = GriddedFlow(x, y, t, da.from_array(u, chunks=5), da.from_array(v, chunks=5))
    monkeypatch.setattr(gridded, "FRAME_CACHE_BYTES", 6 * 16 * x.size * y.size)
    read = []
    frames = lazy._coefficients
    monkeypatch.setattr(lazy, "_coefficients", lambda need: read.append(need.size) or frames(need))
    rng = np.random.default_rng(6)
    px, py, pt = rng.uniform(0, 2, 200), rng.uniform(0, 1, 200), rng.uniform(-1, 7, 200)
    for a, b in zip(
        lazy.velocity_derivatives(px, py, pt), eager.velocity_derivatives(px, py, pt), strict=True
    ):
        np.testing.assert_allclose(a, b, atol=1e-12)
    assert len(read) > 4 and max(read) <= 6
    assert len(lazy._frames) <= 6
