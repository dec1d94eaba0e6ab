"""Snapshot matrices: row layout, candidate points, grids back."""

import numpy as np

from dcs_gcs.flow import DoubleGyre, Grid, Snapshots, sample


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


def _lazy(snaps, chunk):
    import dask.array as da

    u, v = (da.from_array(a, chunks=(chunk, -1, -1)) for a in (snaps.u, snaps.v))
    return Snapshots(snaps.x, snaps.y, snaps.t, u, v, snaps.valid)


def test_partial_reads_are_the_matrix_lazily_or_not():
    """Blocks of columns (one pass, in time order), a few snapshots, a few rows: the same
    values from a lazy record (dask) as from the matrix in memory, land cells left out."""
    s = sample(DoubleGyre(nx=9, ny=5, dt=0.25, t_end=6.0))  # 25 snapshots
    valid = np.ones(s.valid.shape, bool)
    valid[1:3, 4] = False
    u, v = (np.where(valid, a, np.nan) for a in (s.u, s.v))
    eager = Snapshots(s.x, s.y, s.t, u, v, valid)
    X = eager.matrix()
    for snaps in (eager, _lazy(eager, 7)):
        for size in (4, 256):
            blocks = list(snaps.column_blocks(size))
            covered = np.concatenate([np.arange(25)[cols] for cols, _ in blocks])
            np.testing.assert_array_equal(covered, np.arange(25))  # each snapshot once, in order
            assert max(b.shape[1] for _, b in blocks) <= size
            np.testing.assert_array_equal(np.hstack([b for _, b in blocks]), X)
        np.testing.assert_array_equal(snaps.columns([3, 20]), X[:, [3, 20]])
        fu, fv = snaps.frames([20, 3])
        np.testing.assert_array_equal(fu, u[[20, 3]])
        np.testing.assert_array_equal(fv, v[[20, 3]])
        rows = snaps.rows([5, 0])
        np.testing.assert_array_equal(snaps.matrix_rows(rows), X[rows])
    lazy = _lazy(eager, 7)
    assert [b.shape[1] for _, b in lazy.column_blocks(4)] == [4, 3] * 3 + [4]  # chunks of 7
    assert "_matrix" not in lazy.__dict__  # none of it built the whole matrix


def test_blocks_of_a_large_grid_hold_at_most_their_bytes(monkeypatch):
    from dcs_gcs.flow import snapshots as module

    s = sample(DoubleGyre(nx=9, ny=5, dt=0.25, t_end=6.0))
    monkeypatch.setattr(module, "BLOCK_BYTES", 3 * 8 * 2 * s.n_locations)  # 3 snapshots
    for snaps in (s, _lazy(s, 7)):
        blocks = list(snaps.column_blocks())
        assert max(b.shape[1] for _, b in blocks) == 3
        np.testing.assert_array_equal(np.hstack([b for _, b in blocks]), s.matrix())
