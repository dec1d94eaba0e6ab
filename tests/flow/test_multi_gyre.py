"""The quasi-periodic multi-gyre test flow."""

import casadi as ca
import numpy as np

from dcs_gcs.flow import DoubleGyre, FlowField, MultiGyre, sample
from dcs_gcs.pod import POD


def test_interface_and_grid():
    g = MultiGyre()
    assert isinstance(g, FlowField) and g.period is None
    grid = g.grid()
    assert (grid.x.size, grid.y.size, grid.t.size) == (50, 25, 401)
    assert "multi-gyre" in g.source


def test_incompressible_and_no_flow_through_the_walls():
    g = MultiGyre()
    rng = np.random.default_rng(1)
    x, y, t = rng.uniform(0.1, 1.9, 40), rng.uniform(0.1, 0.9, 40), rng.uniform(0, 40, 40)
    h = 1e-5
    div = (g.velocity(x + h, y, t)[0] - g.velocity(x - h, y, t)[0]) / (2 * h) + (
        g.velocity(x, y + h, t)[1] - g.velocity(x, y - h, t)[1]
    ) / (2 * h)
    np.testing.assert_allclose(div, 0, atol=1e-7)
    s = np.linspace(0, 1, 9)
    for t in (0.0, 7.3):
        assert np.allclose(g.velocity(0.0, s, t)[0], 0) and np.allclose(g.velocity(2.0, s, t)[0], 0)
        assert np.allclose(g.velocity(2 * s, 0.0, t)[1], 0)
        assert np.allclose(g.velocity(2 * s, 1.0, t)[1], 0)


def test_reduces_to_the_double_gyre_without_extra_patterns():
    plain = MultiGyre(components=())
    p = (0.7, 0.4, 3.1)
    np.testing.assert_allclose(plain.velocity(*p), DoubleGyre().velocity(*p), atol=1e-15)


def test_not_periodic_and_much_richer_than_the_double_gyre():
    g = MultiGyre(nx=24, ny=12, dt=0.2)
    a = np.array(g.velocity(0.5, 0.5, 1.0))
    assert not np.allclose(a, g.velocity(0.5, 0.5, 11.0), atol=1e-3)  # not the gyre's period
    multi = POD(30).fit(sample(g))
    gyre = POD(30).fit(sample(DoubleGyre(nx=24, ny=12, dt=0.1)))
    assert gyre.modes_for(0.99) <= 2
    assert multi.modes_for(0.99) >= 8


def test_casadi_expression_matches_numpy():
    g = MultiGyre()
    x, y, t = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("t")
    f = ca.Function("uv", [x, y, t], list(g.velocity(x, y, t, xp=ca)))
    u, v = f(1.3, 0.2, 17.0)
    np.testing.assert_allclose([float(u), float(v)], g.velocity(1.3, 0.2, 17.0), atol=1e-14)
