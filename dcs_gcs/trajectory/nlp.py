"""The trajectory NLP as CasADi functions: built once per waypoint count, solved many times.

Variables and parameters are laid out by :class:`~dcs_gcs.trajectory.layout.Layout`; the
path between nodes is the cubic Hermite spline of :mod:`dcs_gcs.hermite` (tangents
``m = h v`` on an interval of length ``h``).

- Cost ``J = a1 D + a2 E + a3 F``: ``D = sum T``; ``F`` the integral of
  ``|ground velocity - flow|^2`` by composite 5-point Gauss-Lobatto quadrature on every
  interval (see :mod:`dcs_gcs.trajectory.evaluate`); ``E`` the error model's expected
  relative reconstruction error from the information collected at the nodes, trapezoid
  weights in time. ``SMOOTHING`` times the integral of the squared acceleration (exact for
  the spline) is added to remove flat directions; reported costs exclude it.
- Speed (``speed_limit = "relative"``): on an interval the ground velocity (hodograph) is a
  quadratic Bezier curve with control points ``v0, 3 (p1 - p0) / h - v0 - v1, v1``. Minus
  the quadratic interpolant of the flow at ``s = 0, 1/2, 1`` it is again one; split at
  ``s = 1/2`` its five control points ``c`` bound it (convex hull), and the first four are
  kept within ``v_max - margin_i - 1.2 dev_i`` (the fifth is the next interval's first, the
  goal has its own row). ``dev_i`` estimates the flow's deviation from its interpolant at
  the two inner Lobatto points. With ``"ground"`` the same hull bounds the hodograph itself,
  exactly. The rows are ``|h c|^2 <= (h (v_max - ...))^2``: polynomial in the node data (no
  ``1 / h``, whose curvature at short intervals cost IPOPT many iterations).
- Acceleration (``a_max``, over ground): on an interval the acceleration of a cubic is
  linear in time, so its norm is largest at an end; both ends of every interval are kept
  within ``a_max - margin_i`` (rows ``|h^2 a|^2 <= (h^2 (a_max - margin_i))^2``), which
  bounds it everywhere, exactly. (A C1 spline's acceleration jumps at the nodes, hence both
  ends.)
- Domain: every interval's Bezier control points are kept in the domain box, so the whole
  spline is in the box (convex hull), exactly.
- Keep-out boxes (and masked cells): a smooth lower bound of the clearance
  (:mod:`dcs_gcs.trajectory.regions`) ``>= margin_i`` (the keep-out margin plus what the
  dense check added) at ``CHECKS`` points of every interval.

Constraint rows, in order: speed (``4 N + 1``), hull (``4 N``), acceleration (``2 N``, or
none without ``a_max`` or in the relaxed problem), keep-out (see :class:`Rows`).

Derivatives: everything but ``E`` is SX. An analytic flow is part of the SX expression; a
gridded flow enters through local models (:mod:`dcs_gcs.trajectory.symbolic`) that the
solver's functions recompute from the current variables at every evaluation. Without ``E``
and with an analytic flow the NLP is one SX problem (CasADi derives everything). Otherwise
gradient, constraint Jacobian and Lagrangian Hessian are supplied as functions: the SX
derivatives of the rest plus, with ``E`` (MX: the information matrix through the model's
B-spline modes), the exact Hessian of ``E`` with respect to the node data (linear in the
variables).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Protocol

import casadi as ca
import numpy as np

from dcs_gcs.flow import Bounds
from dcs_gcs.hermite import bezier, hermite
from dcs_gcs.trajectory.evaluate import LOBATTO_S, LOBATTO_W
from dcs_gcs.trajectory.layout import Layout
from dcs_gcs.trajectory.monitor import IterationCallback, Monitor
from dcs_gcs.trajectory.regions import SHARPNESS, smooth_clearance
from dcs_gcs.trajectory.symbolic import MODEL_SIZE, LocalModels, SymbolicFlow

#: Weight of the smoothing term (integral of the squared acceleration) in the NLP's
#: objective: it removes flat directions that slow IPOPT down; J is reported without it.
SMOOTHING = 1e-3
#: Keep-out check points per interval.
CHECKS = 4
#: Acceleration rows per interval (its two ends).
ACCEL_ROWS = 2

IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.sb": "yes",
    "ipopt.print_level": 0,
    "print_time": 0,
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 1000,
    "ipopt.mu_strategy": "adaptive",
    # Stop once the objective has stalled on a feasible point even if the dual residual
    # lingers (degenerate constraints, e.g. a waypoint in a corner); the dense check
    # still verifies the result.
    "ipopt.acceptable_tol": 1e-2,
    "ipopt.acceptable_iter": 5,
    "ipopt.acceptable_constr_viol_tol": 1e-8,
    # IPOPT's default (1e-4, unscaled) let solves end visibly outside the rows, which the
    # dense check then sent back for another round.
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.acceptable_obj_change_tol": 1e-9,
}

#: The NLP with E always starts from the solution without E, multipliers included.
WARM_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-4,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.max_iter": 200,
}


class ErrorModel(Protocol):
    """What the optimiser needs of a reconstruction-error model (the ``E`` term).

    :class:`dcs_gcs.reconstruct.HarmonicModel` is one: samples at times ``t`` and positions
    ``x, y`` (N,), noise ``sigma``, quadrature ``weights`` (N,) in flow time.
    """

    def expected_error_expr(self, t, x, y, sigma: float, weights): ...

    def expected_error(self, t, x, y, sigma: float, weights) -> float: ...


@dataclass(frozen=True)
class Limits:
    """What the vehicle may do and where it may go: ``v_max`` relative to the flow or over
    ground (``speed_limit``), ``a_max`` over ground (None: no limit), the domain ``bounds``
    and keep-out ``boxes`` ``(K, 4)``."""

    v_max: float
    a_max: float | None
    speed_limit: str
    bounds: Bounds
    boxes: np.ndarray


@dataclass(frozen=True)
class Rows:
    """Constraint row counts, in their order: speed, hull, acceleration, keep-out."""

    speed: int
    hull: int
    accel: int
    keep: int

    @property
    def total(self) -> int:
        return self.speed + self.hull + self.accel + self.keep

    @property
    def accel_rows(self) -> slice:
        start = self.speed + self.hull
        return slice(start, start + self.accel)

    def within(self, full: Rows) -> np.ndarray:
        """Which of ``full``'s rows (bool ``(full.total,)``) these rows are: all but the
        acceleration rows when this problem has none (the relaxed one)."""
        mask = np.ones(full.total, bool)
        if self.accel == 0:
            mask[full.accel_rows] = False
        return mask


@dataclass
class BuiltNLP:
    """A built NLP: the IPOPT ``solver``, ``costs(X, P) -> (D, E, F)``, row bounds, the
    row layout, and the Python callbacks the solver calls (kept alive here)."""

    solver: ca.Function
    costs: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    rows: Rows
    callbacks: list[ca.Callback]


@dataclass
class _Base:
    """Everything but ``E``, as expressions of the variables ``X`` and parameters ``P``."""

    X: Any
    P: Any
    weights: Any
    D: Any
    F: Any
    A: Any  # the smoothing term, weighted
    g: Any
    z: Any  # node times, x, y: what E depends on
    models: Any  # local flow models (MODEL_SIZE * 5, N), an input (empty for SX flows)
    points: Any  # (3, 5 N): where the local models are expanded (x, y, t)
    rows: Rows
    lbg: np.ndarray
    ubg: np.ndarray


class NLPBuilder:
    """Builds the NLP of one :class:`Layout` for a flow, vehicle limits and error model.

    Every solver built reports its iterations to ``monitor``; ``build_seconds`` adds up the
    time spent building.
    """

    def __init__(
        self,
        layout: Layout,
        limits: Limits,
        flow: SymbolicFlow,
        error_model: ErrorModel | None = None,
        sigma: float = 0.0,
        monitor: Monitor | None = None,
    ):
        self.monitor = monitor or Monitor()
        self.layout = layout
        self.limits = limits
        self.symbolic = flow
        self.error_model = error_model
        self.sigma = sigma
        self.build_seconds = 0.0
        self._base_nlp: dict[bool, _Base] = {}

    def full_rows(self, rows: Rows) -> Rows:
        """The row layout of the full problem (with the acceleration rows) of which
        ``rows`` (maybe the relaxed problem's) is part."""
        return replace(rows, accel=ACCEL_ROWS * self.layout.N if self.limits.a_max else 0)

    # ------------------------------------------------------------------ one interval
    def interval_function(self, accel: bool = True) -> ca.Function:
        """Costs and constraints of one node interval (SX); ``accel``: with the acceleration
        rows (when there is an ``a_max``). With local flow models (gridded flows) the input
        ``model`` holds one per Lobatto point (see :mod:`dcs_gcs.trajectory.symbolic`);
        the output ``points`` is where they are expanded, ``uv_end`` the flow at ``s = 1``."""
        lim, flow = self.limits, self.symbolic
        p0, v0, p1, v1 = (ca.SX.sym(name, 2) for name in ("p0", "v0", "p1", "v1"))
        ta, h, dv, dk, da = (ca.SX.sym(name) for name in ("ta", "h", "dv", "dk", "da"))
        model = ca.SX.sym("model", MODEL_SIZE * len(LOBATTO_S) if flow.local else 0)
        vm = lim.v_max - dv
        sharp = SHARPNESS / max(lim.bounds.width, lim.bounds.height)
        m0, m1 = h * v0, h * v1

        def position(s: float):
            return hermite(s, p0, m0, p1, m1)

        def flow_at_point(j: int, pos, t):
            if flow.local:
                return flow.model_velocity(model[MODEL_SIZE * j : MODEL_SIZE * (j + 1)], *pos, t)
            return flow.velocity(pos[0], pos[1], t)

        f = 0
        flow_at, points = {}, []
        for j, (s, w) in enumerate(zip(LOBATTO_S, LOBATTO_W, strict=True)):
            pos = position(float(s))
            vel = hermite(float(s), p0, m0, p1, m1, order=1) / h
            t = ta + float(s) * h
            uv = ca.vertcat(*flow_at_point(j, (pos[0], pos[1]), t))
            flow_at[float(s)] = uv
            points.append(ca.vertcat(pos, t))
            f += w * ca.sumsqr(vel - uv)
        # Speed: the hodograph is a quadratic Bezier curve (control points v0, b1, v1); minus
        # the quadratic interpolant L of the flow at s = 0, 1/2, 1 it is again one, and split
        # at s = 1/2 its five control points bound it (convex hull). The flow's deviation
        # from L, estimated at the two inner Lobatto points (near the extremes of a
        # quadratic interpolation error), is taken off the limit; the dense check and the
        # margin cover what is left. The rows are multiplied by h^2 (h c instead of c: no
        # 1 / h, whose curvature at short intervals made IPOPT take many more iterations).
        b1 = 3 * (p1 - p0) - m0 - m1  # h times the middle control point
        if lim.speed_limit == "relative":
            u0, um, u1 = flow_at[0.0], flow_at[0.5], flow_at[1.0]
            c0, c1, c2 = m0 - h * u0, b1 - h * (2 * um - (u0 + u1) / 2), m1 - h * u1
            dev = 0
            for s in (LOBATTO_S[1], LOBATTO_S[3]):
                lin = u0 * (2 * s - 1) * (s - 1) + um * 4 * s * (1 - s) + u1 * s * (2 * s - 1)
                dev += ca.sumsqr(lin - flow_at[float(s)])
            vm = vm - 1.2 * ca.sqrt(dev + 1e-16)
        else:
            c0, c1, c2 = m0, b1, m1
        hodograph = [c0, (c0 + c1) / 2, (c0 + 2 * c1 + c2) / 4, (c1 + c2) / 2]
        speed = [ca.sumsqr(c) - (h * vm) ** 2 for c in hodograph]
        keep = []
        for j in range(CHECKS):
            pos = position(j / CHECKS)
            keep.extend(smooth_clearance(pos[0], pos[1], b, sharp) - dk for b in lim.boxes)
        _, q1, q2, _ = bezier(p0, m0, p1, m1)
        hull = ca.vertcat(q1, q2)
        # Acceleration is linear on an interval: the integral of its square is exact, and
        # its norm is largest at an end, so bounding both ends bounds it everywhere. The
        # rows are |h^2 a|^2 <= (h^2 (a_max - da))^2: polynomial, like the speed rows.
        acc0 = hermite(0.0, p0, m0, p1, m1, order=2)  # h^2 a at s = 0
        acc1 = hermite(1.0, p0, m0, p1, m1, order=2)
        smooth = (ca.sumsqr(acc0) + ca.dot(acc0, acc1) + ca.sumsqr(acc1)) / (3 * h**3)
        if lim.a_max is None or not accel:
            acc = ca.SX(0, 1)
        else:
            bound = (h * h * (lim.a_max - da)) ** 2
            acc = ca.vertcat(ca.sumsqr(acc0) - bound, ca.sumsqr(acc1) - bound)
        names = ["p0", "v0", "p1", "v1", "ta", "h", "dv", "dk", "da", "model"]
        outputs = {
            "f": h * f,
            "smooth": smooth,
            "speed": ca.vertcat(*speed),
            "hull": hull,
            "acc": acc,
            "keep": ca.vertcat(*keep) if keep else ca.SX(0, 1),
            "points": ca.vertcat(*points),
            "uv_end": flow_at[1.0],
        }
        return ca.Function(
            "interval",
            [p0, v0, p1, v1, ta, h, dv, dk, da, model],
            list(outputs.values()),
            names,
            list(outputs),
        )

    # ------------------------------------------------------------------ whole path
    def _base(self, accel: bool) -> _Base:
        """Everything but ``E``, SX in the variables, the parameters and (gridded flows) the
        local flow models; the acceleration rows with ``accel``."""
        lay, lim = self.layout, self.limits
        n, N = lay.n, lay.N
        X = ca.SX.sym("X", lay.n_var)
        P = ca.SX.sym("P", lay.n_par)
        local = self.symbolic.local
        models = ca.SX.sym("models", MODEL_SIZE * len(LOBATTO_S) if local else 0, N)
        var, par = lay.variables(X), lay.parameters(P)
        nx, ny, tn, _ = lay.nodes(X, P)
        data = lay.node_data(X, P)
        dv, dk, da = par.speed, par.keep, par.accel
        fn = self.interval_function(accel).map(N)
        f, smooth, speed, hull, acc, keep, points, uv_end = fn(*data, dv.T, dk.T, da.T, models)
        # Keep-out rows at fixed nodes (s = 0 of a segment's first interval) do not depend
        # on the variables; those points are checked before solving instead.
        n_box = len(lim.boxes)
        rows = [
            i * CHECKS * n_box + r
            for i in range(N)
            for r in range(CHECKS * n_box)
            if not (i % n == 0 and r < n_box)
        ]
        keep = ca.vec(keep)[rows]
        # The goal's speed (every interval bounds only its s < 1 part).
        vN = ca.vertcat(var.vx[N], var.vy[N])
        vmN = lim.v_max - dv[N - 1]
        if lim.speed_limit == "relative":
            last = ca.sumsqr(vN - uv_end[:, N - 1]) - vmN**2
        else:
            last = ca.sumsqr(vN) - vmN**2
        speed = ca.vertcat(ca.vec(speed), last)
        g = ca.vertcat(speed, ca.vec(hull), ca.vec(acc), keep)
        layout_rows = Rows(speed.numel(), hull.numel(), acc.numel(), keep.numel())
        lo = np.array([lim.bounds.xmin, lim.bounds.ymin] * 2)
        hi = np.array([lim.bounds.xmax, lim.bounds.ymax] * 2)
        lbg = np.concatenate(
            [
                np.full(layout_rows.speed, -np.inf),
                np.tile(lo, N),
                np.full(layout_rows.accel, -np.inf),
                np.zeros(layout_rows.keep),
            ]
        )
        ubg = np.concatenate(
            [
                np.zeros(layout_rows.speed),
                np.tile(hi, N),
                np.zeros(layout_rows.accel),
                np.full(layout_rows.keep, np.inf),
            ]
        )
        return _Base(
            X=X,
            P=P,
            weights=par.weights,
            D=ca.sum1(var.T),
            F=ca.sum2(f),
            A=SMOOTHING * ca.sum2(smooth),
            g=g,
            z=ca.vertcat(tn, nx, ny),
            models=models,
            points=ca.reshape(points, 3, len(LOBATTO_S) * N),
            rows=layout_rows,
            lbg=lbg,
            ubg=ubg,
        )

    def build(self, with_error: bool, accel: bool) -> BuiltNLP:
        """The NLP with ``E`` (``with_error``) and with the acceleration rows (``accel``)."""
        started = time.perf_counter()
        if accel not in self._base_nlp:
            self._base_nlp[accel] = self._base(accel)
        b = self._base_nlp[accel]
        a = b.weights
        opts = dict(IPOPT_OPTIONS)
        callback = IterationCallback(self.monitor, b.X.numel(), b.g.numel(), b.P.numel())
        opts["iteration_callback"] = callback
        if not with_error and not self.symbolic.local:
            nlp = {"x": b.X, "p": b.P, "f": a[0] * b.D + a[2] * b.F + b.A, "g": b.g}
            solver = ca.nlpsol("trajectory", "ipopt", nlp, opts)
            costs = ca.Function("costs", [b.X, b.P], [b.D, ca.DM(0), b.F])
            keep = [callback]
        else:
            solver, costs, keep = self._split_solver(b, with_error, opts)
        self.build_seconds += time.perf_counter() - started
        return BuiltNLP(solver, costs, b.lbg, b.ubg, b.rows, keep)

    def _error_expr(self, z):
        """``E`` of node times and positions ``z = [t; x; y]`` (trapezoid weights in time)."""
        n1 = self.layout.N + 1
        return self.error_model.expected_error_expr(
            z[:n1], z[n1 : 2 * n1], z[2 * n1 :], self.sigma, None
        )

    def _split_solver(self, b: _Base, with_error: bool, opts: dict[str, Any]):
        """The NLP from separately derived parts: everything but ``E`` (SX in ``X``, ``P``
        and the local flow models) plus, ``with_error``, ``E`` in MX.

        The local models (gridded flows) are computed from the current ``X`` by
        :class:`~dcs_gcs.trajectory.symbolic.LocalModels` and enter the SX functions as
        inputs; their derivatives with respect to ``X`` are not taken (the models reproduce
        the flow's derivatives at their expansion points, see
        :mod:`dcs_gcs.trajectory.symbolic`). ``E`` depends on the variables only through
        the node data ``z``, which is linear in them (``z = Jz X + const``), so its Hessian
        is ``Jz^T (d2E/dz2) Jz``: the MX part is one dense ``(3(N + 1))^2`` Hessian, the
        rest stays sparse and cheap.

        Returns the solver, the costs function and the objects the solver calls back into
        (kept alive with it).
        """
        X, P, g, z, W = b.X, b.P, b.g, b.z, b.models
        a = b.weights
        f_rest = a[0] * b.D + a[2] * b.F + b.A
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
        lagrangian = lam_f * f_rest + ca.dot(lam_g, g)
        rest = {
            "f": f_rest,
            "grad": ca.gradient(f_rest, X),
            "g": g,
            "jac": ca.jacobian(g, X),
            "z": z,
            "a2": a[1],
            "D": b.D,
            "F": b.F,
        }
        Xm, Pm = ca.MX.sym("X", X.numel()), ca.MX.sym("P", P.numel())
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        keep = [opts["iteration_callback"]]
        if self.symbolic.local:
            models = LocalModels(self.symbolic, b.points.size2())
            keep.append(models)
            at = ca.Function("points", [X, P], [b.points])(Xm, Pm)
            Wm = ca.reshape(models(at), W.size1(), W.size2())
        else:
            Wm = ca.MX(W.size1(), W.size2())
        # One Function per output group, so that each callback evaluates only its part.
        fr, gr, gm, jg, zm, a2, Dm, Fm = (
            ca.Function(f"rest_{k}", [X, P, W], [rest[k]])(Xm, Pm, Wm) for k in rest
        )
        rest_hess = ca.Function(
            "rest_hess", [X, P, W, lam_f, lam_g], [ca.triu(ca.hessian(lagrangian, X)[0])]
        )
        hess = rest_hess(Xm, Pm, Wm, lf, lg)
        f, grad, Em = fr, gr, ca.MX(0)
        if with_error:
            Jz = ca.Function("Jz", [X, P], [ca.jacobian(z, X)])(0, 0)  # z is linear in X
            zs = ca.MX.sym("z", z.numel())
            E = self._error_expr(zs)
            hE, gE = ca.hessian(E, zs)
            Em = ca.Function("E", [zs], [E])(zm)
            Eg, gEm = ca.Function("E_grad", [zs], [E, gE])(zm)
            hEm = ca.Function("E_hess", [zs], [hE])(zm)
            f, grad = fr + a2 * Em, gr + a2 * ca.mtimes(Jz.T, gEm)
            hess = hess + ca.triu(lf * a2 * ca.mtimes(Jz.T, ca.mtimes(hEm, Jz)))
            fr = fr + a2 * Eg
            opts.update(WARM_OPTIONS)
        # nlp_grad (for the parameters' multipliers) would differentiate f and g, and the
        # local models have no derivatives of their own.
        opts.update({"no_nlp_grad": True, "calc_lam_p": False})
        opts["grad_f"] = ca.Function("grad_f", [Xm, Pm], [fr, grad])
        opts["jac_g"] = ca.Function("jac_g", [Xm, Pm], [gm, jg])
        opts["hess_lag"] = ca.Function("hess_lag", [Xm, Pm, lf, lg], [hess])
        solver = ca.nlpsol("trajectory", "ipopt", {"x": Xm, "p": Pm, "f": f, "g": gm}, opts)
        costs = ca.Function("costs", [Xm, Pm], [Dm, Em, Fm])
        return solver, costs, keep
