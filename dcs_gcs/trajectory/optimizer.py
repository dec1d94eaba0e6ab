"""Trajectory optimisation through ordered waypoints in a time-varying flow (CasADi + IPOPT).

The trajectory is the C1 cubic Hermite spline of :class:`dcs_gcs.plan.Trajectory`: the NLP's
unknowns are exactly that spline's node data, so what is optimised is what is saved.

NLP (built once per waypoint count, re-solved for each ordering)
----------------------------------------------------------------
Points ``g1, y_1, ..., y_m, g2`` split the path into ``S = m + 1`` segments of free
durations ``T_k``; each has ``n`` node intervals of equal length ``h_k = T_k / n``.

- Variables: interior node positions (``S (n - 1)`` x 2), ground velocities at every node
  (``S n + 1`` x 2), segment durations ``T`` (``S``). Segment-end nodes are *parameters*
  (start, waypoints, goal), so the path passes through them exactly.
- Parameters: the ``m + 2`` points, start time ``t0``, weights ``(a1, a2, a3)``, and per
  interval a speed margin and a keep-out margin (see below).
- Cost ``J = a1 D + a2 E + a3 F``: ``D = sum T``; ``F`` the integral of
  ``|ground velocity - flow|^2`` by composite 5-point Gauss-Lobatto quadrature on every
  interval (an integral, independent of the node count; see
  :mod:`dcs_gcs.trajectory.evaluate`); ``E`` the error model's expected relative
  reconstruction error from the information collected at the nodes, trapezoid weights in
  time (:meth:`dcs_gcs.reconstruct.HarmonicModel.expected_error`). The NLP adds
  ``SMOOTHING`` times the integral of the squared acceleration (exact for the spline) to
  remove flat directions; reported costs exclude it.
- Speed (``speed_limit = "relative"``): on an interval the ground velocity (hodograph) is a
  quadratic Bezier curve with control points ``v0, 3 (p1 - p0) / h - v0 - v1, v1``. Minus
  the quadratic interpolant of the flow at ``s = 0, 1/2, 1`` it is again one; split at
  ``s = 1/2`` its five control points bound it (convex hull), and the first four are kept
  within ``v_max - margin_i - 1.2 dev_i`` (the fifth is the next interval's first, the goal
  has its own row). ``dev_i`` estimates the flow's deviation from its interpolant at the two
  inner Lobatto points. With ``"ground"`` the same hull bounds the hodograph itself, exactly.
- Domain: every interval is a cubic Bezier curve whose control points
  ``p0, p0 + h v0 / 3, p1 - h v1 / 3, p1`` are kept in the domain box, so the whole spline
  is in the box (convex hull), exactly.
- Keep-out boxes (and masked cells): a smooth lower bound of the clearance
  (:mod:`dcs_gcs.trajectory.regions`) ``>= margin_i`` at ``CHECKS`` points of every interval.

Margins: after each solve the saved spline is checked densely (64 points per interval)
against the flow's own numpy velocity. Intervals whose speed exceeds ``v_max`` (and their
end node's interval) or that enter a box get a larger margin (twice the excess) and the
problem is re-solved from the previous solution until the dense check passes (at most
``MAX_ROUNDS`` solves; a result that still fails is marked ``success = False``).

Derivatives: without ``E`` the whole NLP is SX (analytic flows). With ``E`` the objective's
``E`` part is MX (the information matrix through the model's B-spline modes) and the rest
stays SX: gradient, constraint Jacobian and Lagrangian Hessian are supplied as functions that
add the exact MX Hessian of ``E`` with respect to the node data (linear in the variables) to
the sparse SX rest, and the ``E`` problem is warm-started (primal, multipliers, margins) from
the solution without ``E``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import casadi as ca
import numpy as np

from dcs_gcs.errors import InfeasibleError
from dcs_gcs.flow import FlowField
from dcs_gcs.plan import Trajectory
from dcs_gcs.trajectory import evaluate
from dcs_gcs.trajectory.evaluate import LOBATTO_S, LOBATTO_W
from dcs_gcs.trajectory.regions import SHARPNESS, clearance, masked_boxes, smooth_clearance
from dcs_gcs.trajectory.symbolic import SymbolicFlow

#: Most solves per request (the first plus margin refinements).
MAX_ROUNDS = 6
#: Weight of the smoothing term (integral of the squared acceleration) in the NLP's
#: objective: it removes flat directions that slow IPOPT down; J is reported without it.
SMOOTHING = 1e-3
#: Keep-out check points per interval.
CHECKS = 4
#: Speed margin every interval starts with, as a fraction of v_max.
INITIAL_MARGIN = 1e-5
#: IPOPT statuses accepted as solutions (the dense check still has the last word).
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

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


@dataclass
class TrajectoryResult:
    """One solved trajectory: the spline, its costs and how the solve went.

    ``excess`` is the largest dense-checked ``speed - v_max``; ``clearance`` the smallest
    dense-checked distance to a keep-out box (``inf`` without boxes); ``rounds`` the number
    of IPOPT solves (1 + margin refinements).
    """

    trajectory: Trajectory
    D: float
    E: float
    F: float
    J: float
    success: bool
    status: str
    iterations: int
    seconds: float
    rounds: int
    excess: float
    clearance: float
    x: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    lam_x: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    lam_g: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    margins: tuple[np.ndarray, np.ndarray] = field(repr=False, default=(np.zeros(0), np.zeros(0)))


class TrajectoryOptimizer:
    """The parametric trajectory NLP for ``m`` waypoints, built once, solved many times.

    Parameters
    ----------
    flow
        The flow field (analytic with ``velocity(..., xp=casadi)``, or gridded).
    m
        Number of sensing waypoints (segments: ``m + 1``).
    v_max
        Speed limit, relative to the flow or over ground (``speed_limit``).
    nodes
        Node intervals per segment.
    keep_out
        Boxes ``[xmin, xmax, ymin, ymax]`` the path must not enter; a gridded flow's masked
        cells are added.
    error_model, sigma
        Optional model providing ``E`` (see :class:`ErrorModel`) and the measurement noise
        it assumes; without a model ``E = 0``.
    max_duration
        Upper bound of each segment's duration (default: two flow periods or 20).
    """

    def __init__(
        self,
        flow: FlowField,
        m: int,
        *,
        v_max: float = 0.7,
        nodes: int = 10,
        speed_limit: str = "relative",
        keep_out: Sequence[Sequence[float]] = (),
        error_model: ErrorModel | None = None,
        sigma: float = 0.0,
        max_duration: float | None = None,
    ):
        if m < 0 or nodes < 2:
            raise ValueError(f"need m >= 0 and nodes >= 2, got m={m}, nodes={nodes}")
        if speed_limit not in ("relative", "ground"):
            raise ValueError(f"speed_limit must be 'relative' or 'ground', got {speed_limit!r}")
        self.flow = flow
        self.m = m
        self.v_max = float(v_max)
        self.n = nodes
        self.speed_limit = speed_limit
        if error_model is not None and not sigma > 0:
            raise ValueError(f"the error model needs a noise sigma > 0, got {sigma}")
        self.error_model = error_model
        self.sigma = float(sigma)
        self.bounds = flow.bounds
        user = np.asarray(keep_out, dtype=float).reshape(-1, 4)
        self.boxes = np.vstack([user, masked_boxes(flow)])
        self.symbolic = SymbolicFlow(flow)
        self.S = m + 1
        self.N = self.S * nodes
        period = flow.period or 10.0
        self.max_duration = float(max_duration or max(2 * period, 20.0))
        grid = flow.grid()
        gx, gy = np.meshgrid(grid.x, grid.y)
        tt = np.linspace(grid.t[0], grid.t[-1], 25)[:, None, None]
        u, v = flow.velocity(gx[None], gy[None], tt)
        self.flow_speed = float(np.nanmax(np.hypot(u, v)))
        self._solvers: dict[bool, dict[str, Any]] = {}
        self._base_nlp: dict[str, Any] | None = None
        self.build_seconds = 0.0

    # ------------------------------------------------------------------ building
    def _interval_function(self) -> ca.Function:
        """Costs and constraints of one node interval (SX for analytic flows)."""
        Sym = ca.SX if self.symbolic.sx else ca.MX
        p0, v0, p1, v1 = (Sym.sym(name, 2) for name in ("p0", "v0", "p1", "v1"))
        ta, h, dv, dk = (Sym.sym(name) for name in ("ta", "h", "dv", "dk"))
        vm = self.v_max - dv
        sharp = SHARPNESS / max(self.bounds.width, self.bounds.height)

        def state(s: float):
            pos = (
                (2 * s**3 - 3 * s**2 + 1) * p0
                + (s**3 - 2 * s**2 + s) * h * v0
                + (-2 * s**3 + 3 * s**2) * p1
                + (s**3 - s**2) * h * v1
            )
            vel = (
                ((6 * s**2 - 6 * s) * p0 + (-6 * s**2 + 6 * s) * p1) / h
                + (3 * s**2 - 4 * s + 1) * v0
                + (3 * s**2 - 2 * s) * v1
            )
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
        if self.speed_limit == "relative":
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
            keep.extend(smooth_clearance(pos[0], pos[1], b, sharp) - dk for b in self.boxes)
        hull = ca.vertcat(p0 + h * v0 / 3, p1 - h * v1 / 3)
        # Acceleration is linear on an interval: the integral of its square is exact.
        acc0 = (6 * (p1 - p0) / h - 4 * v0 - 2 * v1) / h
        acc1 = (-6 * (p1 - p0) / h + 2 * v0 + 4 * v1) / h
        smooth = h * (ca.sumsqr(acc0) + ca.dot(acc0, acc1) + ca.sumsqr(acc1)) / 3
        return ca.Function(
            "interval",
            [p0, v0, p1, v1, ta, h, dv, dk],
            [
                h * f,
                smooth,
                ca.vertcat(*speed),
                hull,
                ca.vertcat(*keep) if keep else Sym(0, 1),
            ],
            ["p0", "v0", "p1", "v1", "ta", "h", "dv", "dk"],
            ["f", "smooth", "speed", "hull", "keep"],
        )

    def _structure(self) -> dict[str, np.ndarray]:
        """Constant matrices mapping variables and parameters to node data."""
        S, n, N = self.S, self.n, self.N
        fix = np.zeros((N + 1, S + 1))
        free = np.zeros((N + 1, S * (n - 1)))
        times = np.zeros((N + 1, S))
        for k in range(S):
            for j in range(n):
                i = k * n + j
                if j == 0:
                    fix[i, k] = 1
                else:
                    free[i, k * (n - 1) + j - 1] = 1
                times[i, :k] = 1
                times[i, k] = j / n
        fix[N, S] = 1
        times[N, :] = 1
        steps = np.zeros((N, S))
        for k in range(S):
            steps[k * n : (k + 1) * n, k] = 1 / n
        return {"fix": fix, "free": free, "times": times, "steps": steps}

    def _base(self) -> dict[str, Any]:
        """Everything but ``E``: ``(X, P) -> (D, F, g, t, x, y)`` (nodes), SX when possible."""
        S, n, N, m = self.S, self.n, self.N, self.m
        mats = self._structure()
        n_int = S * (n - 1)
        n_var = 2 * n_int + 2 * (N + 1) + S
        n_par = 2 * (m + 2) + 1 + 3 + 2 * N
        Sym = ca.SX if self.symbolic.sx else ca.MX
        X = Sym.sym("X", n_var)
        P = Sym.sym("P", n_par)
        ix, iy = X[:n_int], X[n_int : 2 * n_int]
        vx = X[2 * n_int : 2 * n_int + N + 1]
        vy = X[2 * n_int + N + 1 : 2 * n_int + 2 * (N + 1)]
        T = X[n_var - S :]
        px, py = P[: m + 2], P[m + 2 : 2 * (m + 2)]
        t0 = P[2 * (m + 2)]
        dv = P[2 * (m + 2) + 4 : 2 * (m + 2) + 4 + N]
        dk = P[2 * (m + 2) + 4 + N :]
        nx = ca.mtimes(ca.DM(mats["fix"]), px) + ca.mtimes(ca.DM(mats["free"]), ix)
        ny = ca.mtimes(ca.DM(mats["fix"]), py) + ca.mtimes(ca.DM(mats["free"]), iy)
        tn = t0 + ca.mtimes(ca.DM(mats["times"]), T)
        h = ca.mtimes(ca.DM(mats["steps"]), T)
        fn = self._interval_function().map(N)
        f, smooth, speed, hull, keep = fn(
            ca.horzcat(nx[:N], ny[:N]).T,
            ca.horzcat(vx[:N], vy[:N]).T,
            ca.horzcat(nx[1:], ny[1:]).T,
            ca.horzcat(vx[1:], vy[1:]).T,
            tn[:N].T,
            h.T,
            dv.T,
            dk.T,
        )
        # Keep-out rows at fixed nodes (s = 0 of a segment's first interval) do not depend
        # on the variables; those points are checked before solving instead.
        n_box = len(self.boxes)
        rows = [
            i * CHECKS * n_box + r
            for i in range(N)
            for r in range(CHECKS * n_box)
            if not (i % n == 0 and r < n_box)
        ]
        keep_full = keep
        keep = ca.vec(keep)[rows]
        # The goal's speed (every interval bounds only its s < 1 part).
        vN = ca.vertcat(vx[N], vy[N])
        vmN = self.v_max - dv[N - 1]
        if self.speed_limit == "relative":
            uN, vNf = self.symbolic.velocity(nx[N], ny[N], tn[N])
            last = ca.sumsqr(vN - ca.vertcat(uN, vNf)) - vmN**2
        else:
            last = ca.sumsqr(vN) - vmN**2
        speed = ca.vertcat(ca.vec(speed), last)
        g = ca.vertcat(speed, ca.vec(hull), keep)
        a = P[2 * (m + 2) + 1 : 2 * (m + 2) + 4]
        lo = np.array([self.bounds.xmin, self.bounds.ymin] * 2)
        hi = np.array([self.bounds.xmax, self.bounds.ymax] * 2)
        lbg = np.concatenate(
            [np.full(speed.numel(), -np.inf), np.tile(lo, N), np.zeros(keep.numel())]
        )
        ubg = np.concatenate(
            [np.zeros(speed.numel()), np.tile(hi, N), np.full(keep.numel(), np.inf)]
        )
        inputs = ca.vertcat(
            ca.horzcat(nx[:N], ny[:N]).T,
            ca.horzcat(vx[:N], vy[:N]).T,
            ca.horzcat(nx[1:], ny[1:]).T,
            ca.horzcat(vx[1:], vy[1:]).T,
            tn[:N].T,
            h.T,
        )
        return {
            "inputs": inputs,
            "dv": dv,
            "dk": dk,
            "rows": rows,
            "n_keep": keep_full.size1(),
            "last": last,
            "X": X,
            "P": P,
            "a": a,
            "D": ca.sum1(T),
            "F": ca.sum2(f),
            "A": SMOOTHING * ca.sum2(smooth),
            "g": g,
            "z": ca.vertcat(tn, nx, ny),
            "lbg": lbg,
            "ubg": ubg,
        }

    def _build(self, with_error: bool) -> dict[str, Any]:
        started = time.perf_counter()
        if self._base_nlp is None:
            self._base_nlp = self._base()
        b = self._base_nlp
        X, P, a, D, F, A, g = (b[k] for k in ("X", "P", "a", "D", "F", "A", "g"))
        if not with_error and self.symbolic.sx:
            nlp = {"x": X, "p": P, "f": a[0] * D + a[2] * F + A, "g": g}
            solver = ca.nlpsol("trajectory", "ipopt", nlp, IPOPT_OPTIONS)
            costs = ca.Function("costs", [X, P], [D, ca.DM(0), F])
        else:
            solver, costs = self._split_solver(b, with_error)
        self.build_seconds += time.perf_counter() - started
        return {"solver": solver, "costs": costs, "lbg": b["lbg"], "ubg": b["ubg"]}

    def _error_expr(self, z):
        """``E`` of node times and positions ``z = [t; x; y]`` (trapezoid weights in time)."""
        n1 = self.N + 1
        return self.error_model.expected_error_expr(
            z[:n1], z[n1 : 2 * n1], z[2 * n1 :], self.sigma, None
        )

    def _split_solver(self, b: dict[str, Any], with_error: bool):
        """The NLP from separately derived parts: everything but ``E`` (SX, or per interval
        for MX flows, see :meth:`_rest_functions`) plus, ``with_error``, ``E`` in MX.

        ``E`` depends on the variables only through the node data ``z``, which is linear in
        them (``z = Jz X + const``), so its Hessian is ``Jz^T (d2E/dz2) Jz``: the MX part
        is one dense ``(3(N + 1))^2`` Hessian, the rest stays sparse and cheap.
        """
        X, P, g, z = b["X"], b["P"], b["g"], b["z"]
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

    def _rest_functions(self, b: dict[str, Any]) -> tuple[dict[str, Any], ca.Function]:
        """Value and derivatives of everything but ``E``.

        Expressions of ``X, P`` (``f``, ``grad`` of f, ``g``, ``jac`` of g, ``z``, ``a2``,
        ``D``, ``F``) and ``rest_hess(X, P, lam_f, lam_g) -> triu(Hessian of the
        Lagrangian)``. Analytic
        flows: one SX expression. Gridded flows (MX B-splines): every interval's costs and
        constraints depend on the variables only through its inputs ``w_i = Jw_i X + c``
        (positions, velocities, start time, step: linear), so derivatives are taken per
        interval with respect to its 10 inputs, mapped over the intervals, and assembled
        through the constant ``Jw`` (``H = Jw^T blockdiag(H_i) Jw``), which is far cheaper
        than differentiating the whole MX graph.
        """
        X, P, a, D, F, A, g, z = (b[k] for k in ("X", "P", "a", "D", "F", "A", "g", "z"))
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
        N, width = self.N, 10
        w, rows = b["inputs"], b["rows"]
        Jw = ca.Function("Jw", [X, P], [ca.jacobian(ca.vec(w), X)])(0, 0)
        ws = ca.MX.sym("w", width)
        dvs, dks, a3s, lfs = (ca.MX.sym(k) for k in ("dv", "dk", "a3", "lam_f"))
        f_i, sm_i, sp_i, hu_i, ke_i = self._interval_function()(
            ws[0:2], ws[2:4], ws[4:6], ws[6:8], ws[8], ws[9], dvs, dks
        )
        obj_i = a3s * f_i + SMOOTHING * sm_i
        local = ca.Function(
            "local",
            [ws, dvs, dks, a3s],
            [
                ca.gradient(obj_i, ws),
                ca.jacobian(sp_i, ws),
                ca.jacobian(hu_i, ws),
                ca.jacobian(ke_i, ws),
            ],
        ).map(N)
        lsp, lhu, lke = (
            ca.MX.sym(k, e.numel()) for k, e in (("ls", sp_i), ("lh", hu_i), ("lk", ke_i))
        )
        lag_i = lfs * obj_i + ca.dot(lsp, sp_i) + ca.dot(lhu, hu_i) + ca.dot(lke, ke_i)
        local_hess = ca.Function(
            "local_hess", [ws, dvs, dks, a3s, lfs, lsp, lhu, lke], [ca.hessian(lag_i, ws)[0]]
        ).map(N)

        def blocks(M):
            return ca.diagcat(*ca.horzsplit(M, list(range(0, width * N + 1, width))))

        dvr, dkr, a3r = b["dv"].T, b["dk"].T, ca.repmat(a[2], 1, N)
        gobj, jsp, jhu, jke = local(w, dvr, dkr, a3r)
        last = b["last"]
        d_grad = ca.jacobian(D, X).T  # constant: D is the sum of the durations
        jac_keep = ca.mtimes(blocks(jke), Jw)[rows, :] if rows else ca.MX(0, X.numel())
        jac = ca.vertcat(
            ca.mtimes(blocks(jsp), Jw),
            ca.jacobian(last, X),
            ca.mtimes(blocks(jhu), Jw),
            jac_keep,
        )
        grad = a[0] * d_grad + ca.mtimes(Jw.T, ca.vec(gobj))
        rest = {"f": f_rest, "grad": grad, "g": g, "jac": jac, "z": z, "a2": a[1], "D": D, "F": F}
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        n_sp, n_hu, n_ke = sp_i.numel(), hu_i.numel(), ke_i.numel()
        o1 = n_sp * N
        o2 = o1 + 1 + n_hu * N
        select = np.zeros((n_ke * N, len(rows)))
        select[rows, np.arange(len(rows))] = 1
        lke_full = ca.mtimes(ca.DM(select), lam_g[o2:]) if rows else ca.MX(n_ke * N, 1)
        H = local_hess(
            w,
            dvr,
            dkr,
            a3r,
            ca.repmat(lam_f, 1, N),
            ca.reshape(lam_g[:o1], n_sp, N),
            ca.reshape(lam_g[o1 + 1 : o2], n_hu, N),
            ca.reshape(lke_full, n_ke, N),
        )
        hess = ca.mtimes(Jw.T, ca.mtimes(blocks(H), Jw)) + lam_g[o1] * ca.hessian(last, X)[0]
        rest_hess = ca.Function("rest_hess", [X, P, lam_f, lam_g], [ca.triu(hess)])
        return rest, rest_hess

    def nlp(self, with_error: bool) -> dict[str, Any]:
        """The built NLP (built on first use)."""
        with_error = with_error and self.error_model is not None
        if with_error not in self._solvers:
            self._solvers[with_error] = self._build(with_error)
        return self._solvers[with_error]

    # ------------------------------------------------------------------ solving
    def check_points(self, points: np.ndarray, labels: Sequence[str] | None = None) -> None:
        """Raise :class:`InfeasibleError` naming a point outside the domain or in a box."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        labels = labels or _default_labels(len(points))
        inside = self.bounds.contains(points[:, 0], points[:, 1], tol=1e-12)
        clear = clearance(points, self.boxes)
        for i, p in enumerate(points):
            where = f"{labels[i]} ({p[0]:.4g}, {p[1]:.4g})"
            if not np.all(np.isfinite(p)) or not inside[i]:
                b = self.bounds
                raise InfeasibleError(
                    f"{where} is outside the domain "
                    f"[{b.xmin:g}, {b.xmax:g}] x [{b.ymin:g}, {b.ymax:g}]"
                )
            if clear[i] <= 0:
                raise InfeasibleError(f"{where} is inside a keep-out area or a masked cell")

    def initial_guess(self, points: np.ndarray, leg_times: np.ndarray | None = None) -> np.ndarray:
        """Straight legs at constant speed; durations ``leg_times`` or distance / (0.8 v_max)."""
        points = np.asarray(points, dtype=float)
        legs = np.diff(points, axis=0)
        dist = np.linalg.norm(legs, axis=1)
        T = dist / (0.8 * self.v_max) + 0.05 if leg_times is None else np.asarray(leg_times)
        T = np.clip(T, *self._duration_bounds(points))
        frac = np.arange(1, self.n) / self.n
        interior = points[:-1, None, :] + frac[None, :, None] * legs[:, None, :]
        interior = interior.reshape(-1, 2)
        vel = np.repeat(legs / T[:, None], self.n, axis=0)
        vel = np.vstack([vel, vel[-1:]])
        return np.concatenate([interior[:, 0], interior[:, 1], vel[:, 0], vel[:, 1], T])

    def _duration_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        lo = np.maximum(0.5 * dist / (self.v_max + self.flow_speed), 1e-2)
        hi = np.maximum(np.full_like(dist, self.max_duration), 2 * lo)
        return lo, hi

    def solve(
        self,
        points: np.ndarray,
        *,
        t0: float = 0.0,
        weights: Sequence[float] = (1.0, 0.0, 1.0),
        leg_times: np.ndarray | None = None,
        warm: TrajectoryResult | None = None,
        labels: Sequence[str] | None = None,
    ) -> TrajectoryResult:
        """Optimise the trajectory through ``points`` ``(m + 2, 2)`` (start, waypoints, goal).

        ``leg_times`` ``(m + 1,)`` seeds the segment durations of the straight-leg initial
        guess (e.g. from a flow-aware estimate); ``warm`` starts from an earlier solution
        through the same points instead (its variables, multipliers and margins: how the
        problem with ``E`` starts from the one without); if that refinement fails, the warm
        start is returned, costed with ``weights``, and its ``status`` says so. Raises
        :class:`InfeasibleError` naming the point that cannot be reached.
        """
        started = time.perf_counter()
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if points.shape[0] != self.m + 2:
            raise ValueError(f"expected {self.m + 2} points, got {points.shape[0]}")
        labels = labels or _default_labels(len(points))
        self.check_points(points, labels)
        weights = np.asarray(weights, dtype=float)
        nlp = self.nlp(with_error=weights[1] > 0)
        n_int = self.S * (self.n - 1)
        lo_T, hi_T = self._duration_bounds(points)
        vbound = self.v_max + (self.flow_speed if self.speed_limit == "relative" else 0.0)
        b = self.bounds
        lbx = np.concatenate(
            [
                np.full(n_int, b.xmin),
                np.full(n_int, b.ymin),
                np.full(2 * (self.N + 1), -vbound),
                lo_T,
            ]
        )
        ubx = np.concatenate(
            [
                np.full(n_int, b.xmax),
                np.full(n_int, b.ymax),
                np.full(2 * (self.N + 1), vbound),
                hi_T,
            ]
        )
        n_g = nlp["lbg"].size
        if warm is None:
            x = np.clip(self.initial_guess(points, leg_times), lbx, ubx)
            lam_x, lam_g = np.zeros(x.size), np.zeros(n_g)
            dv = np.full(self.N, INITIAL_MARGIN * self.v_max)
            dk = np.full(self.N, 1e-6 * max(b.width, b.height))
        else:
            x, lam_x, lam_g = warm.x, warm.lam_x, warm.lam_g
            dv, dk = warm.margins[0].copy(), warm.margins[1].copy()
        iterations, rounds, restarted = 0, 0, False
        while True:
            rounds += 1
            p = np.concatenate([points[:, 0], points[:, 1], [t0], weights, dv, dk])
            sol = nlp["solver"](
                x0=x,
                lam_x0=lam_x,
                lam_g0=lam_g,
                p=p,
                lbx=lbx,
                ubx=ubx,
                lbg=nlp["lbg"],
                ubg=nlp["ubg"],
            )
            stats = nlp["solver"].stats()
            iterations += int(stats.get("iter_count", 0))
            status = str(stats.get("return_status", ""))
            x_new = np.asarray(sol["x"]).ravel()
            if status not in ACCEPTED:
                if warm is not None and warm.success:
                    return self._keep_warm(warm, weights, status, iterations, started)
                if restarted:
                    self._raise_infeasible(x_new, points, t0, labels, status)
                # One restart from slower straight legs before giving up.
                restarted = True
                slow = 2 * self.initial_guess(points)[-self.S :]
                x = np.clip(self.initial_guess(points, slow), lbx, ubx)
                lam_x, lam_g = np.zeros(x.size), np.zeros(n_g)
                continue
            x = x_new
            lam_x = np.asarray(sol["lam_x"]).ravel()
            lam_g = np.asarray(sol["lam_g"]).ravel()
            traj = self.trajectory(x, points, t0)
            excess = evaluate.speed_excess(traj, self.flow, self.v_max, self.speed_limit)
            clear = clearance(evaluate.positions_dense(traj), self.boxes).min(axis=1)
            bad_v, bad_k = excess > 0, clear < 0
            ok = not (bad_v.any() or bad_k.any())
            if ok or rounds >= MAX_ROUNDS:
                break
            # An interval's end node is constrained by the next interval (or the goal's row).
            grow = 2 * np.where(bad_v, excess, 0) + 1e-7 * bad_v
            dv += grow + np.concatenate([[0], grow[:-1]])
            dk[bad_k] += 2 * -clear[bad_k] + 1e-6
        if not ok and warm is not None and warm.success:
            return self._keep_warm(warm, weights, f"{status}, dense check", iterations, started)
        D, E, F = (float(c) for c in nlp["costs"](x, p))
        if self.error_model is not None and weights[1] == 0:
            E = self.error_of(traj)
        return TrajectoryResult(
            trajectory=traj,
            D=D,
            E=E,
            F=F,
            J=float(weights[0] * D + weights[1] * E + weights[2] * F),
            success=ok,
            status=status if ok else f"{status}; dense check failed after {rounds} solves",
            iterations=iterations,
            seconds=time.perf_counter() - started,
            rounds=rounds,
            excess=float(excess.max()),
            clearance=float(clear.min()),
            x=x,
            lam_x=lam_x,
            lam_g=lam_g,
            margins=(dv, dk),
        )

    def _keep_warm(
        self,
        warm: TrajectoryResult,
        weights: np.ndarray,
        status: str,
        iterations: int,
        started: float,
    ) -> TrajectoryResult:
        """The warm start itself, costed with ``weights``, when its refinement failed."""
        E = self.error_of(warm.trajectory)
        return replace(
            warm,
            E=E,
            J=float(weights[0] * warm.D + weights[1] * E + weights[2] * warm.F),
            status=f"{warm.status}; refinement failed ({status}), kept the warm start",
            iterations=iterations,
            seconds=time.perf_counter() - started,
            rounds=1,
        )

    def error_of(self, traj: Trajectory) -> float:
        """``E`` of a trajectory by the model's numpy path (0 without a model)."""
        if self.error_model is None:
            return 0.0
        xy = traj.xy
        return float(self.error_model.expected_error(traj.t, xy[:, 0], xy[:, 1], self.sigma, None))

    def trajectory(self, x: np.ndarray, points: np.ndarray, t0: float) -> Trajectory:
        """The spline of an NLP solution ``x`` through ``points`` starting at ``t0``."""
        mats = self._structure()
        n_int, N, S = self.S * (self.n - 1), self.N, self.S
        ix, iy = x[:n_int], x[n_int : 2 * n_int]
        vx = x[2 * n_int : 2 * n_int + N + 1]
        vy = x[2 * n_int + N + 1 : 2 * n_int + 2 * (N + 1)]
        T = x[-S:]
        xy = np.column_stack(
            [
                mats["fix"] @ points[:, 0] + mats["free"] @ ix,
                mats["fix"] @ points[:, 1] + mats["free"] @ iy,
            ]
        )
        t = t0 + mats["times"] @ T
        return Trajectory(t, xy, np.column_stack([vx, vy]), np.arange(S + 1) * self.n)

    def _raise_infeasible(self, x, points, t0, labels, status) -> None:
        """Name the point whose approach violates the constraints most."""
        traj = self.trajectory(x, points, t0)
        excess = evaluate.speed_excess(traj, self.flow, self.v_max, self.speed_limit)
        clear = clearance(evaluate.positions_dense(traj), self.boxes).min(axis=1)
        worst = np.maximum(excess, -clear).reshape(self.S, self.n).max(axis=1)
        k = int(np.argmax(worst))
        target = points[k + 1]
        limit = "relative to the flow" if self.speed_limit == "relative" else "over ground"
        raise InfeasibleError(
            f"{labels[k + 1]} ({target[0]:.4g}, {target[1]:.4g}) cannot be reached from "
            f"{labels[k]} ({points[k][0]:.4g}, {points[k][1]:.4g}) with v_max = {self.v_max:g} "
            f"{limit} in this flow (IPOPT: {status})"
        )


def _default_labels(count: int) -> list[str]:
    return ["start", *(f"waypoint {i + 1}" for i in range(count - 2)), "goal"]
