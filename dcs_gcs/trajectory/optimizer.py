"""Trajectory optimisation through ordered waypoints in a time-varying flow (CasADi + IPOPT).

The trajectory is the C1 cubic Hermite spline of :class:`dcs_gcs.plan.Trajectory`: the NLP's
unknowns are exactly that spline's node data (:mod:`dcs_gcs.trajectory.layout`), so what is
optimised is what is saved. The NLP itself (costs, constraints, derivatives) is built by
:mod:`dcs_gcs.trajectory.nlp`, once per waypoint count, and re-solved for each ordering;
this module is the solve loop around it.

Margins: after each solve the saved spline is checked densely (64 points per interval)
against the flow's own numpy velocity. Intervals whose speed exceeds ``v_max`` (and their
end node's interval), whose acceleration exceeds ``a_max`` (IPOPT's tolerance only: the
rows are exact; the initial margin is 1e-5 of it) or that come closer to a box than
``keep_out_margin`` get a larger margin (twice the excess) and the problem is re-solved from
the previous solution until the dense check passes (at most ``MAX_ROUNDS`` solves; a result
that still fails is marked ``success = False``). The clearance between the dense samples is
bounded too: the distance to a box changes no faster than the path moves, so between two
samples it is at least their mean less half the path's length between them
(:func:`dense_clearance`).

Start: a cubic spline through the points, each leg routed around the keep-out boxes when
its straight line would cross one (:class:`~dcs_gcs.trajectory.routing.Router`, keeping the
margin and ``ROUTE_SLACK`` more), slowed down to ``a_max`` when it accelerates harder; when
it stays well within the limit, the problem without the acceleration rows is
solved first (see :meth:`TrajectoryOptimizer.solve`). The ``E`` problem is warm-started
(primal, multipliers, margins) from the solution without ``E``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np
from scipy.interpolate import CubicSpline

from dcs_gcs import interrupt
from dcs_gcs.errors import InfeasibleError
from dcs_gcs.flow import FlowField
from dcs_gcs.plan import Trajectory
from dcs_gcs.trajectory import evaluate
from dcs_gcs.trajectory.layout import Layout, Margins
from dcs_gcs.trajectory.monitor import Budget, Monitor
from dcs_gcs.trajectory.nlp import BuiltNLP, ErrorModel, Limits, NLPBuilder
from dcs_gcs.trajectory.regions import clearance, masked_boxes, sealed_to_edges
from dcs_gcs.trajectory.routing import Router
from dcs_gcs.trajectory.symbolic import SymbolicFlow

#: Most solves per request (the first plus margin refinements).
MAX_ROUNDS = 6
#: Speed margin every interval starts with, as a fraction of v_max.
INITIAL_MARGIN = 1e-5
#: When the initial guess's largest acceleration is below this fraction of ``a_max``, the
#: problem without the acceleration rows is solved first (see :meth:`TrajectoryOptimizer.solve`).
RELAX_BELOW = 0.8
#: How much more finely :func:`dense_clearance` samples an interval whose bound is in doubt.
REFINE = 16
#: How much farther than the keep-out margin the initial guess's routes keep from the boxes,
#: as a fraction of the domain's larger side.
ROUTE_SLACK = 0.02
#: IPOPT statuses accepted as solutions (the dense check still has the last word).
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class TrajectoryResult:
    """One solved trajectory: the spline, its costs and how the solve went.

    ``excess`` is the largest dense-checked ``speed - v_max``; ``acceleration`` the largest
    dense-checked acceleration over ground; ``clearance`` a lower bound of the smallest
    distance from the path to a keep-out box or masked cell, between the nodes too (domain
    units, see :func:`dense_clearance`; ``inf`` without boxes); ``rounds`` the number of IPOPT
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
    margins: Margins = field(
        repr=False, default_factory=lambda: Margins(np.zeros(0), np.zeros(0), np.zeros(0))
    )


@dataclass
class _Start:
    """Where a solve starts: variables, multipliers (rows in the full problem's layout;
    None: zeros) and margins."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray | None
    margins: Margins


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
    keep_out_margin
        Distance (domain units) the path keeps from every box, between the nodes too; the
        start, the waypoints and the goal must be at least that far from them.
    error_model, sigma
        Optional model providing ``E`` (see :class:`~dcs_gcs.trajectory.nlp.ErrorModel`)
        and the measurement noise it assumes; without a model ``E = 0``.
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
        keep_out_margin: float = 0.0,
        error_model: ErrorModel | None = None,
        sigma: float = 0.0,
        max_duration: float | None = None,
    ):
        if m < 0 or nodes < 2:
            raise ValueError(f"need m >= 0 and nodes >= 2, got m={m}, nodes={nodes}")
        if speed_limit not in ("relative", "ground"):
            raise ValueError(f"speed_limit must be 'relative' or 'ground', got {speed_limit!r}")
        if a_max is not None and not a_max > 0:
            raise ValueError(f"a_max must be > 0 (or None: no limit), got {a_max}")
        if not (np.isfinite(keep_out_margin) and keep_out_margin >= 0):
            raise ValueError(f"keep_out_margin must be >= 0, got {keep_out_margin}")
        if error_model is not None and not sigma > 0:
            raise ValueError(f"the error model needs a noise sigma > 0, got {sigma}")
        self.flow = flow
        self.m = m
        self.v_max = float(v_max)
        self.a_max = None if a_max is None else float(a_max)
        self.rest_at_ends = bool(rest_at_ends)
        self.n = nodes
        self.speed_limit = speed_limit
        self.error_model = error_model
        self.sigma = float(sigma)
        self.bounds = flow.bounds
        user = np.asarray(keep_out, dtype=float).reshape(-1, 4)
        self.boxes = sealed_to_edges(np.vstack([user, masked_boxes(flow)]), flow.bounds)
        self.keep_out_margin = float(keep_out_margin)
        size = max(flow.bounds.width, flow.bounds.height)
        self.router = Router(self.boxes, flow.bounds, self.keep_out_margin + ROUTE_SLACK * size)
        self.layout = Layout(m, nodes)
        self.S, self.N = self.layout.S, self.layout.N
        period = flow.period or 10.0
        self.max_duration = float(max_duration or max(2 * period, 20.0))
        self.flow_speed = _flow_speed(flow)
        limits = Limits(self.v_max, self.a_max, speed_limit, self.bounds, self.boxes)
        self.monitor = Monitor()
        self.builder = NLPBuilder(
            self.layout, limits, SymbolicFlow(flow), error_model, self.sigma, self.monitor
        )
        self._solvers: dict[tuple[bool, bool], BuiltNLP] = {}

    @property
    def build_seconds(self) -> float:
        """Seconds spent building NLPs so far."""
        return self.builder.build_seconds

    def nlp(self, with_error: bool, accel: bool = True) -> BuiltNLP:
        """The built NLP (built on first use); ``accel=False``: without the acceleration
        rows (the relaxed problem solved first when the limit may not bind)."""
        key = (bool(with_error and self.error_model is not None), bool(accel and self.a_max))
        if key not in self._solvers:
            self._solvers[key] = self.builder.build(*key)
        return self._solvers[key]

    # ------------------------------------------------------------------ checks
    def check_points(self, points: np.ndarray, labels: Sequence[str] | None = None) -> None:
        """Raise :class:`InfeasibleError` naming a point outside the domain, in a box or
        closer to one than ``keep_out_margin``."""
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
            if clear[i] < self.keep_out_margin:
                raise InfeasibleError(
                    f"{where} is {clear[i]:.4g} from a keep-out area or a masked cell, closer "
                    f"than the keep-out margin {self.keep_out_margin:.4g}"
                )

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

    # ------------------------------------------------------------------ start
    def initial_guess(
        self, points: np.ndarray, leg_times: np.ndarray | None = None, t0: float = 0.0
    ) -> np.ndarray:
        """A cubic spline through the points, as NLP variables (see :meth:`_guess`)."""
        return self._guess(points, leg_times)[0]

    def _guess(
        self, points: np.ndarray, leg_times: np.ndarray | None = None
    ) -> tuple[np.ndarray, float]:
        """The initial guess and its time stretch.

        A cubic spline through the points and the corners of each leg's route around the
        boxes (clamped at rest with ``rest_at_ends``), legs timed by ``leg_times`` (times
        the route's length over the straight one's) or the route's length / (0.8 v_max);
        when it accelerates harder than ``a_max``, all its legs are slowed by the stretch
        ``sqrt(max |a| / a_max)``, which brings its acceleration within the limit. The
        stretch is returned either way (< 1: the guess is within the limit; 1 without
        ``a_max``).
        """
        points = np.asarray(points, dtype=float)
        dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        routes = [self.router.route(a, b) for a, b in pairwise(points)]
        along = [np.concatenate([[0.0], np.cumsum(_lengths(r))]) for r in routes]
        length = np.array([s[-1] for s in along])
        if leg_times is None:
            T = length / (0.8 * self.v_max) + 0.05
        else:
            T = np.asarray(leg_times) * length / np.maximum(dist, 1e-300)
        bounds = self._duration_bounds(points)
        T = np.clip(T, *bounds)
        knots = np.vstack([points[:1], *(r[1:] for r in routes)])
        bc = "clamped" if self.rest_at_ends else "not-a-knot" if len(knots) > 2 else "natural"

        def spline(T: np.ndarray) -> CubicSpline:
            starts = np.concatenate([[0.0], np.cumsum(T)[:-1]])
            times = [s0 + Tk * s[1:] / s[-1] for s0, Tk, s in zip(starts, T, along, strict=True)]
            return CubicSpline(np.concatenate([[0.0], *times]), knots, bc_type=bc)

        curve = spline(T)
        stretch = 1.0
        if self.a_max is not None:
            t = np.linspace(0.0, T.sum(), 50 * T.size)
            stretch = np.sqrt(np.linalg.norm(curve(t, 2), axis=1).max() / self.a_max)
            if stretch > 1:
                T = np.clip(T * stretch, *bounds)
                curve = spline(T)
        times = np.concatenate([[0.0], np.cumsum(np.repeat(T / self.n, self.n))])
        return self.layout.pack(curve(times), curve(times, 1), T), float(stretch)

    def _duration_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        lo = np.maximum(0.5 * dist / (self.v_max + self.flow_speed), 1e-2)
        hi = np.maximum(np.full_like(dist, self.max_duration), 2 * lo)
        return lo, hi

    def _variable_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the NLP variables: domain, velocities (zero at rest ends), durations."""
        b = self.bounds
        speed = self.v_max + (self.flow_speed if self.speed_limit == "relative" else 0.0)
        return self.layout.bounds(
            (b.xmin, b.ymin),
            (b.xmax, b.ymax),
            speed,
            self._duration_bounds(points),
            self.rest_at_ends,
        )

    def _cold(self, x: np.ndarray) -> _Start:
        """A start from ``x``: no multipliers, the initial margins."""
        b = self.bounds
        margins = Margins(
            np.full(self.N, INITIAL_MARGIN * self.v_max),
            np.full(self.N, self.keep_out_margin + 1e-6 * max(b.width, b.height)),
            np.full(self.N, INITIAL_MARGIN * (self.a_max or 0.0)),
        )
        return _Start(x, np.zeros(x.size), None, margins)

    # ------------------------------------------------------------------ solving
    def solve(
        self,
        points: np.ndarray,
        *,
        t0: float = 0.0,
        weights: Sequence[float] = (1.0, 0.0, 1.0),
        leg_times: np.ndarray | None = None,
        warm: TrajectoryResult | None = None,
        labels: Sequence[str] | None = None,
        budget: Budget | None = None,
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

        ``budget`` caps the time and IPOPT iterations of these solves (shared with other
        solves of the same budget) and receives their progress: a spent budget raises
        :class:`~dcs_gcs.trajectory.monitor.SolveLimitReached`. An interrupt
        (:mod:`dcs_gcs.interrupt`) ends the solve and raises ``KeyboardInterrupt``.
        """
        self.monitor.budget = budget
        try:
            return self._solve(points, t0, weights, leg_times, warm, labels)
        finally:
            self.monitor.budget = None

    def _solve(self, points, t0, weights, leg_times, warm, labels) -> TrajectoryResult:
        started = time.perf_counter()
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if points.shape[0] != self.m + 2:
            raise ValueError(f"expected {self.m + 2} points, got {points.shape[0]}")
        labels = labels or _default_labels(len(points))
        self.check_points(points, labels)
        self.check_rest(points, t0, labels)
        weights = np.asarray(weights, dtype=float)
        box = self._variable_bounds(points)
        if warm is not None:
            start = _Start(warm.x, warm.lam_x, warm.lam_g, warm.margins.copy())
            return self._run(points, t0, weights, box, start, labels, started, warm=warm)
        guess, stretch = self._guess(points, leg_times)
        x = np.clip(guess, *box)
        relaxed = None
        if self.a_max is not None and stretch**2 < RELAX_BELOW:
            relaxed = self._run(
                points, t0, weights, box, self._cold(x), labels, started, accel=False
            )
            if relaxed is not None:
                if relaxed.success and relaxed.acceleration <= self.a_max:
                    return relaxed
                slow = np.sqrt(max(relaxed.acceleration / self.a_max, 1.0))
                x = np.clip(self.layout.slowed(relaxed.x, slow), *box)
        result = self._run(points, t0, weights, box, self._cold(x), labels, started)
        if relaxed is not None:
            result.iterations += relaxed.iterations
            result.rounds += relaxed.rounds
        return result

    def _run(
        self,
        points: np.ndarray,
        t0: float,
        weights: np.ndarray,
        box: tuple[np.ndarray, np.ndarray],
        start: _Start,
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
        # acceleration rows.
        keep = nlp.rows.within(self.builder.full_rows(nlp.rows))
        x, lam_x, margins = start.x, start.lam_x, start.margins
        lam_g = np.zeros(keep.size) if start.lam_g is None else start.lam_g
        lbx, ubx = box
        iterations, rounds, restarted = 0, 0, False
        while True:
            rounds += 1
            p = self.layout.pack_parameters(points, t0, weights, margins)
            with interrupt.deferred():  # a signal ends the solve at its next iteration
                sol = nlp.solver(
                    x0=x,
                    lam_x0=lam_x,
                    lam_g0=lam_g[keep],
                    p=p,
                    lbx=lbx,
                    ubx=ubx,
                    lbg=nlp.lbg,
                    ubg=nlp.ubg,
                )
            self.monitor.check()
            stats = nlp.solver.stats()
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
                slow = 2 * self.layout.variables(self.initial_guess(points)).T
                x = np.clip(self.initial_guess(points, slow), lbx, ubx)
                lam_x, lam_g = np.zeros(x.size), np.zeros(keep.size)
                continue
            x = x_new
            lam_x = np.asarray(sol["lam_x"]).ravel()
            lam_g = np.zeros(keep.size)
            lam_g[keep] = np.asarray(sol["lam_g"]).ravel()
            traj = self.trajectory(x, points, t0)
            excess, clear, acc = self._dense_check(traj)
            bad_v, bad_k = excess > 0, clear < self.keep_out_margin
            bad_a = (
                acc > self.a_max if accel and self.a_max is not None else np.zeros(acc.size, bool)
            )
            ok = not (bad_v.any() or bad_k.any() or bad_a.any())
            if ok or rounds >= MAX_ROUNDS:
                break
            # An interval's end node is constrained by the next interval (or the goal's row).
            grow = 2 * np.where(bad_v, excess, 0) + 1e-7 * bad_v
            margins.speed += grow + np.concatenate([[0], grow[:-1]])
            margins.keep[bad_k] += 2 * (self.keep_out_margin - clear[bad_k]) + 1e-6
            a_max = self.a_max or 0.0
            margins.accel[bad_a] += 2 * (acc[bad_a] - a_max) + 1e-7 * a_max
        if not ok and warm is not None and warm.success:
            return self._keep_warm(warm, weights, f"{status}, dense check", iterations, started)
        D, E, F = (float(c) for c in nlp.costs(x, p))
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
            margins=margins,
        )

    def _dense_check(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per interval, densely: speed excess over ``v_max``, clearance (a lower bound, see
        :func:`dense_clearance`), largest |acceleration|."""
        excess = evaluate.speed_excess(traj, self.flow, self.v_max, self.speed_limit)
        clear = dense_clearance(traj, self.boxes, above=self.keep_out_margin)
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
        return self.layout.trajectory(x, points, t0)

    def _raise_infeasible(self, x, points, t0, labels, status) -> None:
        """Name the point whose approach violates the constraints most (relative to each
        limit: speed over ``v_max``, acceleration over ``a_max``, depth in a box over the
        domain's size) and the limit it violates."""
        excess, clear, accel = self._dense_check(self.trajectory(x, points, t0))
        b = self.bounds
        what = {
            "speed": excess / self.v_max,
            "keep-out": (self.keep_out_margin - clear) / max(b.width, b.height),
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
            "keep-out": "a keep-out area is entered"
            if per_segment["keep-out"][k] > self.keep_out_margin / max(b.width, b.height)
            else f"the path comes closer than {self.keep_out_margin:.4g} to a keep-out area",
        }[kind]
        raise InfeasibleError(
            f"{labels[k + 1]} ({target[0]:.4g}, {target[1]:.4g}) cannot be reached from "
            f"{labels[k]} ({points[k][0]:.4g}, {points[k][1]:.4g}) with {limits} "
            f"in this flow ({detail}; IPOPT: {status})"
        )


def dense_clearance(
    traj: Trajectory, boxes: np.ndarray, above: float = 0.0, samples: int = 64
) -> np.ndarray:
    """Per node interval ``(N - 1,)``, a lower bound of the path's smallest distance to
    ``boxes`` (+inf without boxes), from ``samples`` points: the distance changes no faster
    than the path moves, so on a piece of length ``l`` between samples ``a`` and ``b`` it is
    at least ``(c_a + c_b - l) / 2``; ``l`` is bounded by the piece's Bezier control polygon
    (a cubic is no longer than it). An interval whose bound falls below ``above`` while no
    sample does is sampled ``REFINE`` times more finely (a bound that close to the samples'
    own minimum)."""
    c, length = _sampled_clearance(traj, boxes, np.arange(traj.t.size - 1), samples)
    if not np.isfinite(c).all():
        return c.min(axis=1)
    bound = (0.5 * (c[:, 1:] + c[:, :-1] - length)).min(axis=1)
    redo = np.flatnonzero((bound < above) & (c.min(axis=1) >= above))
    if redo.size:
        c, length = _sampled_clearance(traj, boxes, redo, REFINE * samples)
        bound[redo] = (0.5 * (c[:, 1:] + c[:, :-1] - length)).min(axis=1)
    return bound


def _sampled_clearance(
    traj: Trajectory, boxes: np.ndarray, intervals: np.ndarray, samples: int
) -> tuple[np.ndarray, np.ndarray]:
    """Clearance at ``samples`` points of each of ``intervals`` (ends included), and an
    upper bound of the path's length between consecutive ones (the control polygon of the
    piece: ``p_a``, ``p_a + v_a dt / 3``, ``p_b - v_b dt / 3``, ``p_b``)."""
    h = np.diff(traj.t)[intervals]
    t = traj.t[intervals, None] + h[:, None] * np.linspace(0.0, 1.0, samples)[None, :]
    pos, vel = traj.at(t)
    third = np.diff(t, axis=1)[..., None] / 3
    p0, p1 = pos[:, :-1], pos[:, 1:]
    q0, q1 = p0 + vel[:, :-1] * third, p1 - vel[:, 1:] * third
    polygon = [q0 - p0, q1 - q0, p1 - q1]
    return clearance(pos, boxes), sum(np.linalg.norm(side, axis=-1) for side in polygon)


def _flow_speed(flow: FlowField) -> float:
    """The flow's largest speed: over a gridded flow's data, else on its grid at 25 times
    (it bounds the variables and the shortest durations; it need not be tight)."""
    u, v = getattr(flow, "u", None), getattr(flow, "v", None)
    if u is None or v is None:
        grid = flow.grid()
        gx, gy = np.meshgrid(grid.x, grid.y)
        tt = np.linspace(grid.t[0], grid.t[-1], 25)[:, None, None]
        u, v = flow.velocity(gx[None], gy[None], tt)
    return float(np.nanmax(np.hypot(u, v)))


def _lengths(polyline: np.ndarray) -> np.ndarray:
    """Lengths of the pieces of a polyline ``(P, 2)``."""
    return np.linalg.norm(np.diff(polyline, axis=0), axis=1)


def _default_labels(count: int) -> list[str]:
    return ["start", *(f"waypoint {i + 1}" for i in range(count - 2)), "goal"]
