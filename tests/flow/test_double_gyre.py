"""The analytic double gyre: Shadden's defaults, the stream function, CasADi evaluation."""

import casadi as ca
import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, FlowField


def _stream(g: DoubleGyre, x, y, t):
    s = np.sin(g.omega * t)
    f = g.epsilon * s * x**2 + (1 - 2 * g.epsilon * s) * x
    return g.A * np.sin(np.pi * f) * np.sin(np.pi * y)


def test_defaults_and_grid():
    g = DoubleGyre()
    assert isinstance(g, FlowField)
    assert (g.A, g.epsilon, g.period) == (0.1, 0.25, pytest.approx(10.0))
    grid = g.grid()
    assert (grid.x.size, grid.y.size, grid.t.size) == (50, 25, 2001)
    assert grid.t[1] == pytest.approx(0.01) and grid.x[-1] == 2.0


@pytest.mark.parametrize("g", [DoubleGyre(), DoubleGyre(A=0.3, epsilon=0.1, omega=1.3)])
def test_velocity_is_the_curl_of_the_stream_function(g):
    rng = np.random.default_rng(0)
    x, y, t = rng.uniform(0, 2, 50), rng.uniform(0, 1, 50), rng.uniform(0, 20, 50)
    h = 1e-6
    u, v = g.velocity(x, y, t)
    du = -(_stream(g, x, y + h, t) - _stream(g, x, y - h, t)) / (2 * h)
    dv = (_stream(g, x + h, y, t) - _stream(g, x - h, y, t)) / (2 * h)
    np.testing.assert_allclose(u, du, atol=1e-8)
    np.testing.assert_allclose(v, dv, atol=1e-8)


def test_no_flow_through_the_walls_and_periodic():
    g = DoubleGyre()
    s = np.linspace(0, 1, 11)
    t = 3.7
    assert np.allclose(g.velocity(0.0, s, t)[0], 0) and np.allclose(g.velocity(2.0, s, t)[0], 0)
    assert np.allclose(g.velocity(2 * s, 0.0, t)[1], 0) and np.allclose(
        g.velocity(2 * s, 1.0, t)[1], 0
    )
    a = np.array(g.velocity(0.3, 0.6, 1.1))
    np.testing.assert_allclose(a, g.velocity(0.3, 0.6, 1.1 + g.period), atol=1e-12)


def test_casadi_expression_matches_numpy():
    g = DoubleGyre()
    x, y, t = ca.MX.sym("x"), ca.MX.sym("y"), ca.MX.sym("t")
    f = ca.Function("uv", [x, y, t], list(g.velocity(x, y, t, xp=ca)))
    for p in [(0.2, 0.3, 0.0), (1.7, 0.9, 12.3)]:
        u, v = f(*p)
        np.testing.assert_allclose([float(u), float(v)], g.velocity(*p), atol=1e-14)
