"""Flow fields as CasADi expressions, for the trajectory NLP.

The analytic double gyre (any flow whose ``velocity`` takes ``xp=casadi``) becomes an SX
expression. A :class:`~dcs_gcs.flow.GriddedFlow` becomes a tensor-product cubic B-spline
interpolating its snapshots (coefficients fitted by scipy, evaluated by ``casadi.bspline``),
an MX-only node: the NLP then builds its per-interval function in MX.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import casadi as ca
import numpy as np
from scipy.interpolate import make_interp_spline

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import FlowField

#: Most snapshots the B-spline keeps (longer records are subsampled evenly in time).
MAX_SPLINE_SNAPSHOTS = 400

SymbolicVelocity = Callable[[object, object, object], tuple[object, object]]


class SymbolicFlow:
    """``velocity(x, y, t) -> (u, v)`` for CasADi symbols, and whether SX may be used.

    Parameters
    ----------
    flow
        A flow whose ``velocity`` accepts ``xp=casadi`` (analytic, SX), or a gridded flow
        with axes ``x, y, t`` and snapshots ``u, v`` shaped ``(t, y, x)`` (B-spline, MX).
    """

    def __init__(self, flow: FlowField):
        self.flow = flow
        if "xp" in inspect.signature(flow.velocity).parameters:
            self.sx = True
            self._velocity: SymbolicVelocity = lambda x, y, t: flow.velocity(x, y, t, xp=ca)
        elif all(hasattr(flow, k) for k in ("x", "y", "t", "u", "v")):
            self.sx = False
            self._velocity = _spline_velocity(flow)
        else:
            raise FlowDataError(
                f"{flow.source}: flow offers neither a symbolic velocity nor gridded data"
            )

    def velocity(self, x, y, t):
        return self._velocity(x, y, t)


def _spline_velocity(flow) -> SymbolicVelocity:
    """Cubic B-spline through the gridded snapshots (NaN cells read as zero, like numpy)."""
    x, y, t = (np.asarray(a, dtype=float) for a in (flow.x, flow.y, flow.t))
    take = np.unique(np.linspace(0, t.size - 1, min(t.size, MAX_SPLINE_SNAPSHOTS)).round())
    take = take.astype(int)
    t = t[take]
    degree = [min(3, n - 1) for n in (x.size, y.size, t.size)]
    coefs, knots = [], None
    for comp in (flow.u, flow.v):
        # (t, y, x) -> (x, y, t), the column-major order casadi.bspline expects.
        c = np.nan_to_num(np.asarray(comp, dtype=float)[take], nan=0.0).transpose(2, 1, 0)
        knots = []
        for axis, (grid, k) in enumerate(zip((x, y, t), degree, strict=True)):
            spline = make_interp_spline(grid, c, k=k, axis=axis)
            c = np.moveaxis(spline.c, 0, axis)
            knots.append(list(spline.t))
        coefs.append(c)
    # One Function for every call, so CasADi derives (and caches) its derivatives once.
    spline = ca.Function.bspline(
        "flow_uv", knots, np.stack(coefs, 0).ravel(order="F").tolist(), degree, 2, {}
    )
    period = flow.period
    lo = [x[0], y[0], t[0]]
    hi = [x[-1], y[-1], t[-1]]

    def velocity(xs, ys, ts):
        if period is not None:
            ts = lo[2] + ca.fmod(ts - lo[2], period)
        pt = ca.vertcat(
            ca.fmin(ca.fmax(xs, lo[0]), hi[0]),
            ca.fmin(ca.fmax(ys, lo[1]), hi[1]),
            ca.fmin(ca.fmax(ts, lo[2]), hi[2]),
        )
        uv = spline(pt)
        return uv[0], uv[1]

    return velocity
