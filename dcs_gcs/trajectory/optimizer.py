"""Trajectory optimisation through ordered waypoints in a time-varying flow (CasADi + IPOPT).

The trajectory is the C1 cubic Hermite spline of :class:`dcs_gcs.plan.Trajectory`: the NLP's
unknowns are exactly that spline's node data, so what is optimised is what is saved.

NLP (built once per waypoint count, re-solved for each ordering)
----------------------------------------------------------------
Points ``g1, y_1, ..., y_m, g2`` split the path into ``S = m + 1`` segments of free
durations ``T_k``; each has ``n`` node intervals of equal length ``h_k = T_k / n``.

- Variables: interior node positions (``S (n - 1)`` x 2), ground velocities at every node
  (``S n + 1`` x 2), segment durations ``T`` (``S``). Segment-end nodes are *parameters*
  (start, waypoints, goal), so the path passes through them exactly. With
  ``rest_at_ends`` the first and last node velocities are bounded to zero.
- Parameters: the ``m + 2`` points, start time ``t0``, weights ``(a1, a2, a3)``, and per
  interval a speed margin, a keep-out margin and an acceleration margin (see below).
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
- Acceleration (``a_max``, over ground): on an interval the acceleration of a cubic is
  linear in time, so its norm is largest at an end; both ends of every interval are kept
  within ``a_max - margin_i`` (rows ``|h a|^2 <= (h (a_max - margin_i))^2``), which bounds
  it everywhere, exactly. (A C1 spline's acceleration jumps at the nodes, hence both ends.)
- Domain: every interval is a cubic Bezier curve whose control points
  ``p0, p0 + h v0 / 3, p1 - h v1 / 3, p1`` are kept in the domain box, so the whole spline
  is in the box (convex hull), exactly.
- Keep-out boxes (and masked cells): a smooth lower bound of the clearance
  (:mod:`dcs_gcs.trajectory.regions`) ``>= margin_i`` at ``CHECKS`` points of every interval.

Margins: after each solve the saved spline is checked densely (64 points per interval)
against the flow's own numpy velocity. Intervals whose speed exceeds ``v_max`` (and their
end node's interval), whose acceleration exceeds ``a_max`` (IPOPT's tolerance only: the
rows are exact; the initial margin is 1e-5 of it) or that enter a box get a larger margin
(twice the excess) and the problem is re-solved from the previous solution until the dense
check passes (at most ``MAX_ROUNDS`` solves; a result that still fails is marked
``success = False``).

Start: a cubic spline through the points, slowed down to ``a_max`` when it accelerates
harder; when it stays well within the limit, the problem without the acceleration rows is
solved first (see :meth:`TrajectoryOptimizer.solve`).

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
from scipy.interpolate import CubicSpline

from dcs_gcs.errors import InfeasibleError
from dcs_gcs.flow import FlowField
from dcs_gcs.plan import Trajectory
from dcs_gcs.trajectory import evaluate
from dcs_gcs.trajectory.evaluate import LOBATTO_S, LOBATTO_W
from dcs_gcs.trajectory.regions import (
    SHARPNESS,
    clearance,
    masked_boxes,
    sealed_to_edges,
    smooth_clearance,
)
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
#: When the initial guess's largest acceleration is below this fraction of ``a_max``, the
#: problem without the acceleration rows is solved first (see :meth:`TrajectoryOptimizer.solve`).
RELAX_BELOW = 0.8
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

    ``excess`` is the largest dense-checked ``speed - v_max``; ``acceleration`` the largest
    dense-checked acceleration over ground; ``clearance`` the smallest dense-checked
    distance to a keep-out box (``inf`` without boxes); ``rounds`` the number of IPOPT
    solves (1 + margin refinements); ``margins`` the speed, keep-out and acceleration
    margins per interval of the last solve.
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
    acceleration: float
    x: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    lam_x: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    lam_g: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    margins: tuple[np.ndarray, ...] = field(repr=False, default=(np.zeros(0),) * 3)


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
    a_max
        Largest acceleration over ground (``None``: no limit).
    rest_at_ends
        Ground velocity zero at the start and at the goal.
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
        a_max: float | None = None,
        rest_at_ends: bool = False,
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
        if a_max is not None and not a_max > 0:
            raise ValueError(f"a_max must be > 0 (or None: no limit), got {a_max}")
        self.a_max = None if a_max is None else float(a_max)
        self.rest_at_ends = bool(rest_at_ends)
        self.n = nodes
        self.speed_limit = speed_limit
        if error_model is not None and not sigma > 0:
            raise ValueError(f"the error model needs a noise sigma > 0, got {sigma}")
        self.error_model = error_model
        self.sigma = float(sigma)
        self.bounds = flow.bounds
        user = np.asarray(keep_out, dtype=float).reshape(-1, 4)
        self.boxes = sealed_to_edges(np.vstack([user, masked_boxes(flow)]), flow.bounds)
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
        self._solvers: dict[tuple[bool, bool], dict[str, Any]] = {}
        self._base_nlp: dict[bool, dict[str, Any]] = {}
        self.build_seconds = 0.0

    # ------------------------------------------------------------------ building
    def _interval_function(self, accel: bool = True) -> ca.Function:
        """Costs and constraints of one node interval (SX for analytic flows); ``accel``:
        with the acceleration rows (when there is an ``a_max``)."""
        Sym = ca.SX if self.symbolic.sx else ca.MX
        p0, v0, p1, v1 = (Sym.sym(name, 2) for name in ("p0", "v0", "p1", "v1"))
        ta, h, dv, dk, da = (Sym.sym(name) for name in ("ta", "h", "dv", "dk", "da"))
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
        # Acceleration is linear on an interval: the integral of its square is exact, and
        # its norm is largest at an end, so bounding both ends bounds it everywhere. The
        # rows are |h a|^2 <= (h (a_max - da))^2, in velocity units like the speed rows.
        hacc0 = 6 * (p1 - p0) / h - 4 * v0 - 2 * v1
        hacc1 = -6 * (p1 - p0) / h + 2 * v0 + 4 * v1
        smooth = (ca.sumsqr(hacc0) + ca.dot(hacc0, hacc1) + ca.sumsqr(hacc1)) / (3 * h)
        if self.a_max is None or not accel:
            acc = Sym(0, 1)
        else:
            bound = (h * (self.a_max - da)) ** 2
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

    def _base(self, accel: bool) -> dict[str, Any]:
        """Everything but ``E``: ``(X, P) -> (D, F, g, t, x, y)`` (nodes), SX when possible;
        the acceleration rows with ``accel``."""
        S, n, N, m = self.S, self.n, self.N, self.m
        mats = self._structure()
        n_int = S * (n - 1)
        n_var = 2 * n_int + 2 * (N + 1) + S
        n_par = 2 * (m + 2) + 1 + 3 + 3 * N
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
        dk = P[2 * (m + 2) + 4 + N : 2 * (m + 2) + 4 + 2 * N]
        da = P[2 * (m + 2) + 4 + 2 * N :]
        nx = ca.mtimes(ca.DM(mats["fix"]), px) + ca.mtimes(ca.DM(mats["free"]), ix)
        ny = ca.mtimes(ca.DM(mats["fix"]), py) + ca.mtimes(ca.DM(mats["free"]), iy)
        tn = t0 + ca.mtimes(ca.DM(mats["times"]), T)
        h = ca.mtimes(ca.DM(mats["steps"]), T)
        fn = self._interval_function(accel).map(N)
        node_data = (  # per interval: p0, v0, p1, v1, start time, length
            ca.horzcat(nx[:N], ny[:N]).T,
            ca.horzcat(vx[:N], vy[:N]).T,
            ca.horzcat(nx[1:], ny[1:]).T,
            ca.horzcat(vx[1:], vy[1:]).T,
            tn[:N].T,
            h.T,
        )
        f, smooth, speed, hull, acc, keep = fn(*node_data, dv.T, dk.T, da.T)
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
        g = ca.vertcat(speed, ca.vec(hull), ca.vec(acc), keep)
        a = P[2 * (m + 2) + 1 : 2 * (m + 2) + 4]
        lo = np.array([self.bounds.xmin, self.bounds.ymin] * 2)
        hi = np.array([self.bounds.xmax, self.bounds.ymax] * 2)
        n_acc = acc.numel()
        lbg = np.concatenate(
            [
                np.full(speed.numel(), -np.inf),
                np.tile(lo, N),
                np.full(n_acc, -np.inf),
                np.zeros(keep.numel()),
            ]
        )
        ubg = np.concatenate(
            [
                np.zeros(speed.numel()),
                np.tile(hi, N),
                np.zeros(n_acc),
                np.full(keep.numel(), np.inf),
            ]
        )
        return {
            "inputs": ca.vertcat(*node_data),
            "dv": dv,
            "dk": dk,
            "da": da,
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
            "accel": accel,
            "acc_rows": (speed.numel() + hull.numel(), n_acc),
        }

    def _build(self, with_error: bool, accel: bool) -> dict[str, Any]:
        started = time.perf_counter()
        if accel not in self._base_nlp:
            self._base_nlp[accel] = self._base(accel)
        b = self._base_nlp[accel]
        X, P, a, D, F, A, g = (b[k] for k in ("X", "P", "a", "D", "F", "A", "g"))
        if not with_error and self.symbolic.sx:
            nlp = {"x": X, "p": P, "f": a[0] * D + a[2] * F + A, "g": g}
            solver = ca.nlpsol("trajectory", "ipopt", nlp, IPOPT_OPTIONS)
            costs = ca.Function("costs", [X, P], [D, ca.DM(0), F])
        else:
            solver, costs = self._split_solver(b, with_error)
        self.build_seconds += time.perf_counter() - started
        return {
            "solver": solver,
            "costs": costs,
            "lbg": b["lbg"],
            "ubg": b["ubg"],
            "acc_rows": b["acc_rows"],
        }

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
        dvs, dks, das, a3s, lfs = (ca.MX.sym(k) for k in ("dv", "dk", "da", "a3", "lam_f"))
        f_i, sm_i, sp_i, hu_i, ac_i, ke_i = self._interval_function(b["accel"])(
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

        mr = [b["dv"].T, b["dk"].T, b["da"].T]
        a3r = ca.repmat(a[2], 1, N)
        gobj, jsp, jhu, jac_acc, jke = local(w, *mr, a3r)
        last = b["last"]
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

    def nlp(self, with_error: bool, accel: bool = True) -> dict[str, Any]:
        """The built NLP (built on first use); ``accel=False``: without the acceleration
        rows (the relaxed problem solved first when the limit may not bind)."""
        key = (bool(with_error and self.error_model is not None), bool(accel and self.a_max))
        if key not in self._solvers:
            self._solvers[key] = self._build(*key)
        return self._solvers[key]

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

    def check_rest(
        self, points: np.ndarray, t0: float = 0.0, labels: Sequence[str] | None = None
    ) -> None:
        """With ``rest_at_ends`` and the relative limit, raise :class:`InfeasibleError` when
        the vehicle cannot stay at rest at the start (flow faster than ``v_max`` at ``t0``)
        or at the goal (flow faster than ``v_max`` at every time it could arrive)."""
        if not self.rest_at_ends or self.speed_limit != "relative":
            return
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        labels = labels or _default_labels(len(points))
        ends = (0, t0 + np.zeros(1)), (-1, t0 + np.linspace(0, self.S * self.max_duration, 401))
        for i, times in ends:
            x, y = points[i]
            u, v = self.flow.velocity(np.full(times.size, x), np.full(times.size, y), times)
            speed = float(np.min(np.hypot(u, v)))
            if speed > self.v_max:
                when = f"at t = {times[0]:g}" if times.size == 1 else "at every arrival time"
                raise InfeasibleError(
                    f"{labels[i]} ({x:.4g}, {y:.4g}): the flow there ({speed:.4g}) is faster "
                    f"than v_max = {self.v_max:g} {when}, so the vehicle cannot be at rest "
                    "there (rest_at_ends)"
                )

    def initial_guess(
        self, points: np.ndarray, leg_times: np.ndarray | None = None, t0: float = 0.0
    ) -> np.ndarray:
        """A cubic spline through the points, as NLP variables (see :meth:`_guess`)."""
        return self._guess(points, leg_times)[0]

    def _guess(
        self, points: np.ndarray, leg_times: np.ndarray | None = None
    ) -> tuple[np.ndarray, float]:
        """The initial guess and its time stretch.

        A cubic spline through the points (clamped at rest with ``rest_at_ends``), legs
        timed by ``leg_times`` or distance / (0.8 v_max); when it accelerates harder than
        ``a_max``, all its legs are slowed by the stretch ``sqrt(max |a| / a_max)``, which
        brings its acceleration within the limit. The stretch is returned either way (< 1:
        the guess is within the limit; 1 without ``a_max``).
        """
        points = np.asarray(points, dtype=float)
        dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        T = dist / (0.8 * self.v_max) + 0.05 if leg_times is None else np.asarray(leg_times)
        bounds = self._duration_bounds(points)
        T = np.clip(T, *bounds)
        bc = "clamped" if self.rest_at_ends else "not-a-knot" if len(points) > 2 else "natural"
        curve = CubicSpline(np.concatenate([[0.0], np.cumsum(T)]), points, bc_type=bc)
        stretch = 1.0
        if self.a_max is not None:
            t = np.linspace(0.0, T.sum(), 50 * T.size)
            stretch = np.sqrt(np.linalg.norm(curve(t, 2), axis=1).max() / self.a_max)
            if stretch > 1:
                T = np.clip(T * stretch, *bounds)
                curve = CubicSpline(np.concatenate([[0.0], np.cumsum(T)]), points, bc_type=bc)
        times = np.concatenate([[0.0], np.cumsum(np.repeat(T / self.n, self.n))])
        xy, vel = curve(times), curve(times, 1)
        interior = np.delete(xy, np.arange(0, self.N + 1, self.n), axis=0)
        x = np.concatenate([interior[:, 0], interior[:, 1], vel[:, 0], vel[:, 1], T])
        return x, float(stretch)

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

        ``leg_times`` ``(m + 1,)`` seeds the segment durations of the spline initial guess
        (e.g. from a flow-aware estimate); ``warm`` starts from an earlier solution through
        the same points instead (its variables, multipliers and margins: how the problem
        with ``E`` starts from the one without); if that refinement fails, the warm start is
        returned, costed with ``weights``, and its ``status`` says so. Raises
        :class:`InfeasibleError` naming the point that cannot be reached.

        With ``a_max``: when the initial guess stays well within the limit (below
        ``RELAX_BELOW`` of it), the limit is likely to bind at a few sharp turns at most, and
        IPOPT converges slowly on the full problem from such a guess. The problem without the
        acceleration rows is then solved first; its solution is the answer if it keeps
        ``a_max`` (checked densely), else it is slowed down uniformly until it does and the
        full problem starts from there. Otherwise the full problem starts from the guess,
        slowed down to the limit.
        """
        started = time.perf_counter()
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if points.shape[0] != self.m + 2:
            raise ValueError(f"expected {self.m + 2} points, got {points.shape[0]}")
        labels = labels or _default_labels(len(points))
        self.check_points(points, labels)
        self.check_rest(points, t0, labels)
        weights = np.asarray(weights, dtype=float)
        lbx, ubx = self._variable_bounds(points)
        if warm is not None:
            start = (warm.x, warm.lam_x, warm.lam_g, *(m.copy() for m in warm.margins))
            return self._run(points, t0, weights, lbx, ubx, start, labels, started, warm=warm)
        guess, stretch = self._guess(points, leg_times)
        x = np.clip(guess, lbx, ubx)
        relaxed = None
        if self.a_max is not None and stretch**2 < RELAX_BELOW:
            relaxed = self._run(
                points, t0, weights, lbx, ubx, self._cold(x), labels, started, accel=False
            )
            if relaxed is not None:
                if relaxed.success and relaxed.acceleration <= self.a_max:
                    return relaxed
                slow = np.sqrt(max(relaxed.acceleration / self.a_max, 1.0))
                x = np.clip(_slowed(relaxed.x, slow, self.S, self.N), lbx, ubx)
        result = self._run(points, t0, weights, lbx, ubx, self._cold(x), labels, started)
        if relaxed is not None:
            result.iterations += relaxed.iterations
            result.rounds += relaxed.rounds
        return result

    def _variable_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the NLP variables: domain, velocities (zero at rest ends), durations."""
        n_int = self.S * (self.n - 1)
        lo_T, hi_T = self._duration_bounds(points)
        vbound = self.v_max + (self.flow_speed if self.speed_limit == "relative" else 0.0)
        b = self.bounds
        n_v = 2 * (self.N + 1)
        lbx = np.concatenate(
            [np.full(n_int, b.xmin), np.full(n_int, b.ymin), [-vbound] * n_v, lo_T]
        )
        ubx = np.concatenate([np.full(n_int, b.xmax), np.full(n_int, b.ymax), [vbound] * n_v, hi_T])
        if self.rest_at_ends:
            ends = 2 * n_int + np.array([0, self.N, self.N + 1, 2 * self.N + 1])
            lbx[ends] = ubx[ends] = 0.0
        return lbx, ubx

    def _cold(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """A start from ``x``: no multipliers (None: zeros), the initial margins."""
        b = self.bounds
        return (
            x,
            np.zeros(x.size),
            None,
            np.full(self.N, INITIAL_MARGIN * self.v_max),
            np.full(self.N, 1e-6 * max(b.width, b.height)),
            np.full(self.N, INITIAL_MARGIN * (self.a_max or 0.0)),
        )

    def _run(
        self,
        points: np.ndarray,
        t0: float,
        weights: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        start: tuple[np.ndarray, ...],
        labels: Sequence[str],
        started: float,
        warm: TrajectoryResult | None = None,
        accel: bool = True,
    ) -> TrajectoryResult | None:
        """Solve, check densely, tighten the margins and re-solve (at most ``MAX_ROUNDS``).

        ``start``: variables, multipliers (in the full problem's row layout) and margins.
        Without ``accel`` (the relaxed problem) a failure returns None instead of raising,
        and the dense check ignores the acceleration (the caller checks it).
        """
        nlp = self.nlp(with_error=weights[1] > 0, accel=accel)
        # Row multipliers are kept in the full problem's layout; the relaxed one lacks the
        # acceleration rows (2 per interval, after the speed and hull rows).
        first, count = nlp["acc_rows"]
        missing = 2 * self.N if self.a_max is not None and count == 0 else 0
        keep = np.ones(nlp["lbg"].size + missing, bool)
        keep[first : first + missing] = False
        x, lam_x, lam_g, dv, dk, da = start
        lam_g = np.zeros(keep.size) if lam_g is None else lam_g
        iterations, rounds, restarted = 0, 0, False
        while True:
            rounds += 1
            p = np.concatenate([points[:, 0], points[:, 1], [t0], weights, dv, dk, da])
            sol = nlp["solver"](
                x0=x,
                lam_x0=lam_x,
                lam_g0=lam_g[keep],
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
                if not accel:
                    return None
                if restarted:
                    self._raise_infeasible(x_new, points, t0, labels, status)
                # One restart from slower legs before giving up.
                restarted = True
                slow = 2 * self.initial_guess(points)[-self.S :]
                x = np.clip(self.initial_guess(points, slow), lbx, ubx)
                lam_x, lam_g = np.zeros(x.size), np.zeros(keep.size)
                continue
            x = x_new
            lam_x = np.asarray(sol["lam_x"]).ravel()
            lam_g = np.zeros(keep.size)
            lam_g[keep] = np.asarray(sol["lam_g"]).ravel()
            traj = self.trajectory(x, points, t0)
            excess, clear, acc = self._dense_check(traj)
            bad_v, bad_k = excess > 0, clear < 0
            bad_a = (
                acc > self.a_max if accel and self.a_max is not None else np.zeros(acc.size, bool)
            )
            ok = not (bad_v.any() or bad_k.any() or bad_a.any())
            if ok or rounds >= MAX_ROUNDS:
                break
            # An interval's end node is constrained by the next interval (or the goal's row).
            grow = 2 * np.where(bad_v, excess, 0) + 1e-7 * bad_v
            dv += grow + np.concatenate([[0], grow[:-1]])
            dk[bad_k] += 2 * -clear[bad_k] + 1e-6
            da[bad_a] += 2 * (acc[bad_a] - (self.a_max or 0.0)) + 1e-7 * (self.a_max or 0.0)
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
            acceleration=float(acc.max()),
            x=x,
            lam_x=lam_x,
            lam_g=lam_g,
            margins=(dv, dk, da),
        )

    def _dense_check(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per interval, densely: speed excess over ``v_max``, clearance, largest |acceleration|."""
        excess = evaluate.speed_excess(traj, self.flow, self.v_max, self.speed_limit)
        clear = clearance(evaluate.positions_dense(traj), self.boxes).min(axis=1)
        accel = np.linalg.norm(evaluate.accelerations(traj), axis=-1).max(axis=1)
        return excess, clear, accel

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
        """Name the point whose approach violates the constraints most (relative to each
        limit: speed over ``v_max``, acceleration over ``a_max``, depth in a box over the
        domain's size) and the limit it violates."""
        excess, clear, accel = self._dense_check(self.trajectory(x, points, t0))
        b = self.bounds
        what = {
            "speed": excess / self.v_max,
            "keep-out": -clear / max(b.width, b.height),
            "acceleration": (
                (accel - self.a_max) / self.a_max if self.a_max else np.full(self.N, -np.inf)
            ),
        }
        per_segment = {k: v.reshape(self.S, self.n).max(axis=1) for k, v in what.items()}
        worst = np.max(list(per_segment.values()), axis=0)
        k = int(np.argmax(worst))
        kind = max(per_segment, key=lambda name: per_segment[name][k])
        target = points[k + 1]
        limit = "relative to the flow" if self.speed_limit == "relative" else "over ground"
        limits = f"v_max = {self.v_max:g} {limit}"
        if self.a_max is not None:
            limits += f" and a_max = {self.a_max:g}"
        detail = {
            "speed": "the speed limit is exceeded most",
            "acceleration": "the acceleration limit is exceeded most",
            "keep-out": "a keep-out area is entered",
        }[kind]
        raise InfeasibleError(
            f"{labels[k + 1]} ({target[0]:.4g}, {target[1]:.4g}) cannot be reached from "
            f"{labels[k]} ({points[k][0]:.4g}, {points[k][1]:.4g}) with {limits} "
            f"in this flow ({detail}; IPOPT: {status})"
        )


def _slowed(x: np.ndarray, factor: float, S: int, N: int) -> np.ndarray:
    """NLP variables of the same path flown ``factor`` times slower (velocities divided,
    durations multiplied: accelerations divided by ``factor**2``)."""
    x = x.copy()
    n_int = x.size - 2 * (N + 1) - S
    x[n_int * 2 : -S] /= factor
    x[-S:] *= factor
    return x


def _default_labels(count: int) -> list[str]:
    return ["start", *(f"waypoint {i + 1}" for i in range(count - 2)), "goal"]
