"""Snapshot matrices: row layout, candidate points, grids back."""

import numpy as np

from dcs_gcs.flow import DoubleGyre, Grid, sample


def test_row_layout_and_points():
    g = DoubleGyre(nx=4, ny=3, dt=1.0, t_end=2.0)
    snaps = sample(g)
    X = snaps.matrix()
    n = snaps.n_locations
    assert X.shape == (2 * n, 3) and n == 12 and snaps.n_snapshots == 3
    i = 7  # row-major (y, x): iy = 1, ix = 3
    x, y = snaps.points[i]
    assert (x, y) == (snaps.x[3], snaps.y[1])
    u, v = g.velocity(x, y, snaps.t)
    np.testing.assert_allclose(X[i], u)
    np.testing.assert_allclose(X[n + i], v)
    np.testing.assert_array_equal(snaps.rows([7, 2]), [7, 2, n + 7, n + 2])


def test_to_grid_inverts_matrix():
    snaps = sample(DoubleGyre(nx=5, ny=4, dt=0.5, t_end=1.0))
    u, v = snaps.to_grid(snaps.matrix())
    np.testing.assert_array_equal(u, snaps.u)
    np.testing.assert_array_equal(v, snaps.v)
    u0, _ = snaps.to_grid(snaps.matrix()[:, 0])
    assert u0.shape == (4, 5)


def test_sample_on_another_grid():
    g = DoubleGyre()
    grid = Grid(np.linspace(0, 2, 7), np.linspace(0, 1, 3), np.array([0.0, 0.5]))
    snaps = sample(g, grid)
    assert snaps.u.shape == (2, 3, 7) and snaps.valid.all()
    np.testing.assert_allclose(snaps.u[1, 1, 2], g.velocity(grid.x[2], 0.5, 0.5)[0])
