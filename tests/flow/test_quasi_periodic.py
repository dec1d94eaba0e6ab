"""The quasi-periodic test flow: two incommensurate frequencies, a travelling wave, an island."""

import casadi as ca
import numpy as np
import pytest

from dcs_gcs.flow import BUILTIN_FLOWS, FlowField, QuasiPeriodicFlow, load_flow, sample
from dcs_gcs.trajectory import masked_boxes


def test_interface_and_registration():
    f = load_flow("quasi-periodic")
    assert isinstance(f, QuasiPeriodicFlow) and isinstance(f, FlowField)
    assert "quasi-periodic" in BUILTIN_FLOWS and f.period is None
    wa, wb, wc = f.frequencies
    assert wb / wa == pytest.approx(np.sqrt(2)) and wc / wa == pytest.approx((1 + 5**0.5) / 2)
    g = f.grid()
    assert (g.x.size, g.y.size, g.t.size) == (50, 25, 401)


def test_incompressible_walls_and_coast():
    f = QuasiPeriodicFlow()
    rng = np.random.default_rng(2)
    x, y, t = rng.uniform(0.05, 1.95, 60), rng.uniform(0.05, 0.95, 60), rng.uniform(0, 40, 60)
    h = 1e-6
    du = (f.velocity(x + h, y, t)[0] - f.velocity(x - h, y, t)[0]) / (2 * h)
    dv = (f.velocity(x, y + h, t)[1] - f.velocity(x, y - h, t)[1]) / (2 * h)
    np.testing.assert_allclose(du + dv, 0, atol=1e-7)
    s = np.linspace(0, 1, 9)
    for tt in (0.0, 13.7):
        assert np.allclose(f.velocity(0.0, s, tt)[0], 0) and np.allclose(
            f.velocity(2.0, s, tt)[0], 0
        )
        assert np.allclose(f.velocity(2 * s, 0.0, tt)[1], 0) and np.allclose(
            f.velocity(2 * s, 1.0, tt)[1], 0
        )
    # the water is still on the island's edge and inside it
    x0, x1, y0, y1 = f.island
    edge_x, edge_y = (
        np.array([x0, x1, 0.5 * (x0 + x1), 0.5 * (x0 + x1)]),
        np.array([0.4, 0.4, y0, y1]),
    )
    u, v = f.velocity(edge_x, edge_y, 5.0)
    np.testing.assert_allclose(np.hypot(u, v), 0, atol=1e-15)


def test_casadi_matches_numpy():
    f = QuasiPeriodicFlow()
    X, Y, T = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("t")
    fn = ca.Function("v", [X, Y, T], [ca.vertcat(*f.velocity(X, Y, T, xp=ca))])
    for point in ((0.3, 0.2, 1.0), (1.0, 0.8, 17.0), (1.5, 0.45, 33.3)):
        got = np.asarray(fn(*point)).ravel()
        np.testing.assert_allclose(got, np.ravel(f.velocity(*point)), atol=1e-14)


def test_land_is_masked_in_the_data_and_kept_out():
    f = QuasiPeriodicFlow()
    snaps = sample(f)
    assert not snaps.valid.all() and np.isnan(snaps.u[:, ~snaps.valid]).all()
    assert np.isfinite(snaps.u[:, snaps.valid]).all()
    assert not f.valid_at(1.0, 0.4) and f.valid_at(0.5, 0.5)
    boxes = masked_boxes(f)
    assert len(boxes) >= 1
    x0, x1, y0, y1 = boxes[0]
    assert x0 <= 0.9 and x1 >= 1.1 and y0 <= 0.35 and y1 >= 0.5
