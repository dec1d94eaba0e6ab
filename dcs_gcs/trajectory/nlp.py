"""The trajectory NLP as CasADi functions: built once per waypoint count, solved many times.

Variables and parameters are laid out by :class:`~dcs_gcs.trajectory.layout.Layout`; the
path between nodes is the cubic Hermite spline of :mod:`dcs_gcs.hermite`.

- Cost ``J = a1 D + a2 E + a3 F``: ``D = sum T``; ``F`` the integral of
  ``|ground velocity - flow|^2`` by composite 5-point Gauss-Lobatto quadrature on every
  interval (see :mod:`dcs_gcs.trajectory.evaluate`); ``E`` the error model's expected
  relative reconstruction error from the information collected at the nodes, trapezoid
  weights in time. ``SMOOTHING`` times the integral of the squared acceleration (exact for
  the spline) is added to remove flat directions; reported costs exclude it.
- Speed (``speed_limit = "relative"``): on an interval the ground velocity (hodograph) is a
  quadratic Bezier curve with control points ``v0, 3 (p1 - p0) / h - v0 - v1, v1``. Minus
  the quadratic interpolant of the flow at ``s = 0, 1/2, 1`` it is again one; split at
  ``s = 1/2`` its five control points bound it (convex hull), and the first four are kept
  within ``v_max - margin_i - 1.2 dev_i`` (the fifth is the next interval's first, the goal
  has its own row). ``dev_i`` estimates the flow's deviation from its interpolant at the two
  inner Lobatto points. With ``"ground"`` the same hull bounds the hodograph itself, exactly.
- Acceleration (``a_max``, over ground): on an interval the acceleration of a cubic is
  linear in time, so its norm is largest at an end; both ends of every interval are kept
  within ``a_max - margin_i`` (rows ``|h a|^2 <= (h (a_max - margin_i))^2``), which bounds
  it everywhere, exactly. (A C1 spline's acceleration jumps at the nodes, hence both ends.)
- Domain: every interval's Bezier control points are kept in the domain box, so the whole
  spline is in the box (convex hull), exactly.
- Keep-out boxes (and masked cells): a smooth lower bound of the clearance
  (:mod:`dcs_gcs.trajectory.regions`) ``>= margin_i`` at ``CHECKS`` points of every interval.

Constraint rows, in order: speed (``4 N + 1``), hull (``4 N``), acceleration (``2 N``, or
none without ``a_max`` or in the relaxed problem), keep-out (see :class:`Rows`).

Derivatives: without ``E`` the whole NLP is SX (analytic flows). With ``E`` the objective's
``E`` part is MX (the information matrix through the model's B-spline modes) and the rest
stays SX: gradient, constraint Jacobian and Lagrangian Hessian are supplied as functions that
add the exact MX Hessian of ``E`` with respect to the node data (linear in the variables) to
the sparse SX rest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

from dcs_gcs.flow import Bounds
from dcs_gcs.hermite import bezier, hermite
from dcs_gcs.trajectory.evaluate import LOBATTO_S, LOBATTO_W
from dcs_gcs.trajectory.layout import Layout
from dcs_gcs.trajectory.regions import SHARPNESS, smooth_clearance
from dcs_gcs.trajectory.symbolic import SymbolicFlow

#: Weight of the smoothing term (integral of the squared acceleration) in the NLP's
#: objective: it removes flat directions that slow IPOPT down; J is reported without it.
SMOOTHING = 1e-3
#: Keep-out check points per interval.
CHECKS = 4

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
    """A built NLP: the IPOPT ``solver``, ``costs(X, P) -> (D, E, F)``, row bounds and
    the row layout."""

    solver: ca.Function
    costs: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    rows: Rows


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
    inputs: Any  # per-interval node data (10, N)
    margins: tuple[Any, Any, Any]  # (1, N) rows: speed, keep-out, acceleration
    keep_rows: list[int]
    last: Any  # the goal's speed row
    accel: bool
    rows: Rows
    lbg: np.ndarray
    ubg: np.ndarray


class NLPBuilder:
    """Builds the NLP of one :class:`Layout` for a flow, vehicle limits and error model.

    ``build_seconds`` adds up the time spent building.
    """

    def __init__(
        self,
        layout: Layout,
        limits: Limits,
        flow: SymbolicFlow,
        error_model: ErrorModel | None = None,
        sigma: float = 0.0,
    ):
        self.layout = layout
        self.limits = limits
        self.symbolic = flow
        self.error_model = error_model
        self.sigma = sigma
        self.build_seconds = 0.0
        self._base_nlp: dict[bool, _Base] = {}

    # ------------------------------------------------------------------ one interval
    def interval_function(self, accel: bool = True) -> ca.Function:
        """Costs and constraints of one node interval (SX for analytic flows); ``accel``:
        with the acceleration rows (when there is an ``a_max``)."""
        lim = self.limits
        Sym = ca.SX if self.symbolic.sx else ca.MX
        p0, v0, p1, v1 = (Sym.sym(name, 2) for name in ("p0", "v0", "p1", "v1"))
        ta, h, dv, dk, da = (Sym.sym(name) for name in ("ta", "h", "dv", "dk", "da"))
        vm = lim.v_max - dv
        sharp = SHARPNESS / max(lim.bounds.width, lim.bounds.height)
        m0, m1 = h * v0, h * v1

        def state(s: float):
            pos = hermite(s, p0, m0, p1, m1)
            vel = hermite(s, p0, m0, p1, m1, order=1) / h
            u, v = self.symbolic.velocity(pos[0], pos[1], ta + s * h)
            return pos, vel, ca.vertcat(u, v)

        f = 0
        flow_at = {}
        for s, w in zip(LOBATTO_S, LOBATTO_W, strict=True):
            _, vel, uv = state(float(s))
            flow_at[float(s)] = uv
            f += w * ca.sumsqr(vel - uv)
        # Speed: the hodograph is a quadratic Bezier curve (control points v0, b1, v1); minus
        # the quadratic interpolant L of the flow at s = 0, 1/2, 1 it is again one, and split
        # at s = 1/2 its five control points bound it (convex hull). The flow's deviation
        # from L, estimated at the two inner Lobatto points (near the extremes of a
        # quadratic interpolation error), is taken off the limit; the dense check and the
        # margin cover what is left.
        b1 = 3 * (p1 - p0) / h - v0 - v1
        if lim.speed_limit == "relative":
            u0, um, u1 = flow_at[0.0], flow_at[0.5], flow_at[1.0]
            c0, c1, c2 = v0 - u0, b1 - (2 * um - (u0 + u1) / 2), v1 - u1
            dev = 0
            for s in (LOBATTO_S[1], LOBATTO_S[3]):
                lin = u0 * (2 * s - 1) * (s - 1) + um * 4 * s * (1 - s) + u1 * s * (2 * s - 1)
                dev += ca.sumsqr(lin - flow_at[float(s)])
            vm = vm - 1.2 * ca.sqrt(dev + 1e-16)
        else:
            c0, c1, c2 = v0, b1, v1
        hodograph = [c0, (c0 + c1) / 2, (c0 + 2 * c1 + c2) / 4, (c1 + c2) / 2]
        speed = [ca.sumsqr(c) - vm**2 for c in hodograph]
        keep = []
        for j in range(CHECKS):
            pos, _, _ = state(j / CHECKS)
            keep.extend(smooth_clearance(pos[0], pos[1], b, sharp) - dk for b in lim.boxes)
        _, q1, q2, _ = bezier(p0, m0, p1, m1)
        hull = ca.vertcat(q1, q2)
        # Acceleration is linear on an interval: the integral of its square is exact, and
        # its norm is largest at an end, so bounding both ends bounds it everywhere. The
        # rows are |h a|^2 <= (h (a_max - da))^2, in velocity units like the speed rows.
        hacc0 = hermite(0.0, p0, m0, p1, m1, order=2) / h
        hacc1 = hermite(1.0, p0, m0, p1, m1, order=2) / h
        smooth = (ca.sumsqr(hacc0) + ca.dot(hacc0, hacc1) + ca.sumsqr(hacc1)) / (3 * h)
        if lim.a_max is None or not accel:
            acc = Sym(0, 1)
        else:
            bound = (h * (lim.a_max - da)) ** 2
            acc = ca.vertcat(ca.sumsqr(hacc0) - bound, ca.sumsqr(hacc1) - bound)
        return ca.Function(
            "interval",
            [p0, v0, p1, v1, ta, h, dv, dk, da],
            [
                h * f,
                smooth,
                ca.vertcat(*speed),
                hull,
                acc,
                ca.vertcat(*keep) if keep else Sym(0, 1),
            ],
            ["p0", "v0", "p1", "v1", "ta", "h", "dv", "dk", "da"],
            ["f", "smooth", "speed", "hull", "acc", "keep"],
        )

    # ------------------------------------------------------------------ whole path
    def _base(self, accel: bool) -> _Base:
        """Everything but ``E`` (SX when the flow allows); the acceleration rows with
        ``accel``."""
        lay, lim = self.layout, self.limits
        n, N = lay.n, lay.N
        Sym = ca.SX if self.symbolic.sx else ca.MX
        X = Sym.sym("X", lay.n_var)
        P = Sym.sym("P", lay.n_par)
        var, par = lay.variables(X), lay.parameters(P)
        nx, ny, tn, _ = lay.nodes(X, P)
        data = lay.node_data(X, P)
        dv, dk, da = par.speed, par.keep, par.accel
        fn = self.interval_function(accel).map(N)
        f, smooth, speed, hull, acc, keep = fn(*data, dv.T, dk.T, da.T)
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
            uN, vNf = self.symbolic.velocity(nx[N], ny[N], tn[N])
            last = ca.sumsqr(vN - ca.vertcat(uN, vNf)) - vmN**2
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
            inputs=ca.vertcat(*data),
            margins=(dv.T, dk.T, da.T),
            keep_rows=rows,
            last=last,
            accel=accel,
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
        if not with_error and self.symbolic.sx:
            nlp = {"x": b.X, "p": b.P, "f": a[0] * b.D + a[2] * b.F + b.A, "g": b.g}
            solver = ca.nlpsol("trajectory", "ipopt", nlp, IPOPT_OPTIONS)
            costs = ca.Function("costs", [b.X, b.P], [b.D, ca.DM(0), b.F])
        else:
            solver, costs = self._split_solver(b, with_error)
        self.build_seconds += time.perf_counter() - started
        return BuiltNLP(solver, costs, b.lbg, b.ubg, b.rows)

    def _error_expr(self, z):
        """``E`` of node times and positions ``z = [t; x; y]`` (trapezoid weights in time)."""
        n1 = self.layout.N + 1
        return self.error_model.expected_error_expr(
            z[:n1], z[n1 : 2 * n1], z[2 * n1 :], self.sigma, None
        )

    def _split_solver(self, b: _Base, with_error: bool):
        """The NLP from separately derived parts: everything but ``E`` (SX, or per interval
        for MX flows, see :meth:`_rest_functions`) plus, ``with_error``, ``E`` in MX.

        ``E`` depends on the variables only through the node data ``z``, which is linear in
        them (``z = Jz X + const``), so its Hessian is ``Jz^T (d2E/dz2) Jz``: the MX part
        is one dense ``(3(N + 1))^2`` Hessian, the rest stays sparse and cheap.
        """
        X, P, g, z = b.X, b.P, b.g, b.z
        rest, rest_hess = self._rest_functions(b)
        Xm, Pm = ca.MX.sym("X", X.numel()), ca.MX.sym("P", P.numel())
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        # One Function per output group, so that each callback evaluates only its part.
        names = ("f", "grad", "g", "jac", "z", "a2", "D", "F")
        fr, gr, gm, jg, zm, a2, Dm, Fm = (
            ca.Function(f"rest_{k}", [X, P], [rest[k]])(Xm, Pm) for k in names
        )
        hess = rest_hess(Xm, Pm, lf, lg)
        f, grad, Em, opts = fr, gr, ca.MX(0), dict(IPOPT_OPTIONS)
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
        opts["grad_f"] = ca.Function("grad_f", [Xm, Pm], [fr, grad])
        opts["jac_g"] = ca.Function("jac_g", [Xm, Pm], [gm, jg])
        opts["hess_lag"] = ca.Function("hess_lag", [Xm, Pm, lf, lg], [hess])
        solver = ca.nlpsol("trajectory", "ipopt", {"x": Xm, "p": Pm, "f": f, "g": gm}, opts)
        costs = ca.Function("costs", [Xm, Pm], [Dm, Em, Fm])
        return solver, costs

    def _rest_functions(self, b: _Base) -> tuple[dict[str, Any], ca.Function]:
        """Value and derivatives of everything but ``E``.

        Expressions of ``X, P`` (``f``, ``grad`` of f, ``g``, ``jac`` of g, ``z``, ``a2``,
        ``D``, ``F``) and ``rest_hess(X, P, lam_f, lam_g) -> triu(Hessian of the
        Lagrangian)``. Analytic flows: one SX expression. Gridded flows (MX B-splines):
        every interval's costs and constraints depend on the variables only through its
        inputs ``w_i = Jw_i X + c`` (positions, velocities, start time, step: linear), so
        derivatives are taken per interval with respect to its 10 inputs, mapped over the
        intervals, and assembled through the constant ``Jw`` (``H = Jw^T blockdiag(H_i)
        Jw``), which is far cheaper than differentiating the whole MX graph.
        """
        X, P, a, D, F, A, g, z = b.X, b.P, b.weights, b.D, b.F, b.A, b.g, b.z
        f_rest = a[0] * D + a[2] * F + A
        if self.symbolic.sx:
            lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
            rest_hess = ca.Function(
                "rest_hess",
                [X, P, lam_f, lam_g],
                [ca.triu(ca.hessian(lam_f * f_rest + ca.dot(lam_g, g), X)[0])],
            )
            rest = {"grad": ca.gradient(f_rest, X), "jac": ca.jacobian(g, X)}
            return {**rest, "f": f_rest, "g": g, "z": z, "a2": a[1], "D": D, "F": F}, rest_hess
        N, width = self.layout.N, 10
        w, rows = b.inputs, b.keep_rows
        Jw = ca.Function("Jw", [X, P], [ca.jacobian(ca.vec(w), X)])(0, 0)
        ws = ca.MX.sym("w", width)
        dvs, dks, das, a3s, lfs = (ca.MX.sym(k) for k in ("dv", "dk", "da", "a3", "lam_f"))
        f_i, sm_i, sp_i, hu_i, ac_i, ke_i = self.interval_function(b.accel)(
            ws[0:2], ws[2:4], ws[4:6], ws[6:8], ws[8], ws[9], dvs, dks, das
        )
        obj_i = a3s * f_i + SMOOTHING * sm_i
        margins = [dvs, dks, das]
        local = ca.Function(
            "local",
            [ws, *margins, a3s],
            [ca.gradient(obj_i, ws), *(ca.jacobian(c, ws) for c in (sp_i, hu_i, ac_i, ke_i))],
        ).map(N)
        parts = (("ls", sp_i), ("lh", hu_i), ("la", ac_i), ("lk", ke_i))
        lsp, lhu, lac, lke = (ca.MX.sym(k, e.numel()) for k, e in parts)
        lag_i = lfs * obj_i + sum(
            ca.dot(lam, c) for lam, c in ((lsp, sp_i), (lhu, hu_i), (lac, ac_i), (lke, ke_i))
        )
        local_hess = ca.Function(
            "local_hess",
            [ws, *margins, a3s, lfs, lsp, lhu, lac, lke],
            [ca.hessian(lag_i, ws)[0]],
        ).map(N)

        def blocks(M):
            return ca.diagcat(*ca.horzsplit(M, list(range(0, width * N + 1, width))))

        def assemble(J_local):
            return ca.mtimes(blocks(J_local), Jw) if J_local.numel() else ca.MX(0, X.numel())

        mr = list(b.margins)
        a3r = ca.repmat(a[2], 1, N)
        gobj, jsp, jhu, jac_acc, jke = local(w, *mr, a3r)
        last = b.last
        d_grad = ca.jacobian(D, X).T  # constant: D is the sum of the durations
        jac_keep = assemble(jke)[rows, :] if rows else ca.MX(0, X.numel())
        jac = ca.vertcat(
            assemble(jsp),
            ca.jacobian(last, X),
            assemble(jhu),
            assemble(jac_acc),
            jac_keep,
        )
        grad = a[0] * d_grad + ca.mtimes(Jw.T, ca.vec(gobj))
        rest = {"f": f_rest, "grad": grad, "g": g, "jac": jac, "z": z, "a2": a[1], "D": D, "F": F}
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        n_sp, n_hu, n_ac, n_ke = sp_i.numel(), hu_i.numel(), ac_i.numel(), ke_i.numel()
        o1 = n_sp * N
        o2 = o1 + 1 + n_hu * N
        o3 = o2 + n_ac * N
        select = np.zeros((n_ke * N, len(rows)))
        select[rows, np.arange(len(rows))] = 1
        lke_full = ca.mtimes(ca.DM(select), lam_g[o3:]) if rows else ca.MX(n_ke * N, 1)
        H = local_hess(
            w,
            *mr,
            a3r,
            ca.repmat(lam_f, 1, N),
            ca.reshape(lam_g[:o1], n_sp, N),
            ca.reshape(lam_g[o1 + 1 : o2], n_hu, N),
            ca.reshape(lam_g[o2:o3], n_ac, N),
            ca.reshape(lke_full, n_ke, N),
        )
        hess = ca.mtimes(Jw.T, ca.mtimes(blocks(H), Jw)) + lam_g[o1] * ca.hessian(last, X)[0]
        rest_hess = ca.Function("rest_hess", [X, P, lam_f, lam_g], [ca.triu(hess)])
        return rest, rest_hess
