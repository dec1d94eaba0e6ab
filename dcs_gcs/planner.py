"""Algorithm 1 end to end: POD, waypoint selection, orderings, the best trajectory -> Plan.

:func:`plan_mission` is the entry point of the CLI, the TUI and the ground station::

    plan = plan_mission(MissionSpec.load("missions/double_gyre.toml"), progress=bar)

Steps (the paper's Algorithm 1, with its gaps filled):

1. The flow's reference (:class:`dcs_gcs.analysis.Reference`): sampled on its grid,
   decomposed by POD, the temporal model of the POD coefficients chosen by the data
   (:func:`dcs_gcs.reconstruct.fit_temporal_model`: the flow's frequencies, or the harmonics
   of the period when known, sized by cross-validation); it gives the term ``E`` of the
   trajectory cost, the expected reconstruction error over the reference record, the model's
   floor included, with noise ``planner.noise`` (or 1 % of the flow's RMS velocity when that
   is 0). The plan's ``selection`` holds the model (``temporal_model``), ``E`` over the
   record and the sampled window with its floor and estimation parts (``expected_error``)
   and the ``warnings``.
2. ``m`` waypoints are selected by ``planner.method`` (``c1`` trials for the randomised
   methods ``cs`` and ``random``) among the valid cells farther than the keep-out margin
   (:meth:`~dcs_gcs.spec.MissionSpec.keep_out_margin`, metres) from the keep-out areas and
   the masked cells.
3. Orderings: ``c2`` seeded random shuffles (the paper's) and, with
   ``planner.ordering = "search"``, the ``planner.candidates`` best orders of the flow-aware
   search (:mod:`dcs_gcs.ordering`).
4. Each ordering is optimised by the trajectory NLP (built once, re-solved per ordering;
   the vehicle's ``v_max`` and ``a_max``, at rest at the ends with ``rest_at_ends``, the
   keep-out margin from every box and masked cell, checked densely between the nodes):
   first without ``E`` from straight legs timed by the leg estimate, then, when ``a2 > 0``,
   with ``E`` warm-started from that solution. The trajectory of least ``J`` wins.
   An ordering whose solves reach ``planner.max_seconds_per_order`` or
   ``planner.max_iterations`` is skipped (the plan names it and why); progress is reported
   at every IPOPT iteration (the ordering's iterations and elapsed time).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from dcs_gcs.analysis import Reference, reference_flow
from dcs_gcs.errors import InfeasibleError, SpecError
from dcs_gcs.flow import FlowField, GriddedFlow
from dcs_gcs.flow.clock import FlowClock
from dcs_gcs.flow.defaults import fit_to_flow
from dcs_gcs.ordering import LegEstimator, random_orders, search_orders
from dcs_gcs.plan import Costs, OrderingResult, Plan
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing import select_waypoints
from dcs_gcs.spec import MissionSpec
from dcs_gcs.trajectory import (
    Budget,
    SolveLimitReached,
    TrajectoryOptimizer,
    TrajectoryResult,
    clearance,
    grown,
    masked_boxes,
)

#: IPOPT iterations at which the progress within an ordering shows half of its step.
ITERATION_SCALE = 100


def build_reference(spec: MissionSpec, flow: FlowField | None = None) -> Reference:
    """The reference of the spec's flow (or of ``flow``), after fitting the spec's unset
    flow-dependent keys to it in place (start, goal, v_max, a_max, a flow file's geo frame:
    :func:`dcs_gcs.flow.defaults.fit_to_flow`) and checking that the start and the goal are
    inside it (named errors before the slow part)."""
    flow = flow or reference_flow(spec)
    fit_to_flow(spec, flow)
    _check_endpoints(spec, flow)
    return Reference.build(spec, flow)


def keep_out_boxes(spec: MissionSpec) -> list[list[float]]:
    """The spec's keep-out rectangles."""
    return [list(map(float, b)) for b in spec.planner.keep_out]


def keep_out_margin(spec: MissionSpec) -> float:
    """The keep-out margin in domain units (the spec's metres through the geo frame)."""
    return spec.keep_out_margin() / spec.geo.length_scale


def avoided_boxes(spec: MissionSpec, flow: FlowField) -> np.ndarray:
    """The boxes ``(K, 4)`` the path avoids: the spec's keep-outs and the flow's masked cells."""
    user = np.asarray(keep_out_boxes(spec), dtype=float).reshape(-1, 4)
    return np.vstack([user, masked_boxes(flow)])


def make_optimizer(spec: MissionSpec, ctx: Reference, m: int) -> TrajectoryOptimizer:
    """The trajectory NLP for ``m`` waypoints of this spec (not built until first solved)."""
    t = spec.trajectory
    return TrajectoryOptimizer(
        ctx.flow,
        m,
        v_max=t.v_max,
        a_max=t.a_max,
        rest_at_ends=t.rest_at_ends,
        nodes=t.nodes,
        speed_limit=t.speed_limit,
        keep_out=keep_out_boxes(spec),
        keep_out_margin=keep_out_margin(spec),
        error_model=ctx.model,
        sigma=ctx.sigma,
        max_duration=record_left(ctx.flow, t.t0),
    )


def record_left(flow: FlowField, t0: float) -> float | None:
    """Flow time left in a finite record after ``t0`` (None for periodic or analytic flows,
    which have no end)."""
    if isinstance(flow, GriddedFlow) and flow.period is None:
        return float(flow.t[-1] - t0)
    return None


def select(spec: MissionSpec, ctx: Reference, seed: int | None = None, progress=None):
    """Waypoint selection of the spec (``seed`` overrides ``planner.seed``), among the
    candidates farther than the keep-out margin from the keep-out areas and masked cells."""
    p = spec.planner
    margin = keep_out_margin(spec)
    boxes = avoided_boxes(spec, ctx.flow) if margin > 0 else np.asarray(keep_out_boxes(spec))
    mask = grown(boxes, margin) if len(boxes) else None
    return select_waypoints(
        ctx.snapshots,
        p.m,
        p.method,
        pod=ctx.pod,
        modes=p.modes or None,
        trials=p.c1,
        noise=p.noise,
        seed=p.seed if seed is None else seed,
        mask=mask,
        progress=progress,
    )


def order_budget(spec: MissionSpec, progress: Callable[[int, float], None] | None = None):
    """The caps of one ordering's solves (``planner.max_seconds_per_order``,
    ``planner.max_iterations``; 0: none), reporting ``progress(iterations, seconds)``."""
    p = spec.planner
    return Budget(p.max_seconds_per_order or None, p.max_iterations or None, progress)


def solve_order(
    optimizer: TrajectoryOptimizer,
    spec: MissionSpec,
    waypoints: np.ndarray,
    order: list[int],
    leg_times: np.ndarray | None = None,
    budget: Budget | None = None,
) -> TrajectoryResult:
    """Optimise the trajectory through ``waypoints[order]`` (without, then with ``E``).

    ``budget`` (one for both solves, see :func:`order_budget`) caps them: a spent budget
    raises :class:`~dcs_gcs.trajectory.SolveLimitReached`.
    """
    t = spec.trajectory
    points = np.vstack([t.start, waypoints[order], t.goal])
    labels = ["start", *(f"selected waypoint {i + 1}" for i in order), "goal"]
    no_e = (t.weights[0], 0.0, t.weights[2])
    first = optimizer.solve(
        points, t0=t.t0, weights=no_e, leg_times=leg_times, labels=labels, budget=budget
    )
    if t.weights[1] == 0:
        return first
    second = optimizer.solve(
        points, t0=t.t0, weights=t.weights, warm=first, labels=labels, budget=budget
    )
    second.iterations += first.iterations
    second.rounds += first.rounds
    second.seconds += first.seconds
    return second


def candidate_orders(
    spec: MissionSpec, flow: FlowField, waypoints: np.ndarray, seed: int
) -> list[tuple[list[int], str, np.ndarray | None]]:
    """``(order, source, leg_times)`` to solve: the search's best, then the shuffles.

    Repeats within a source are dropped; an order both sources name is listed under each
    (the planner solves it once), so each source's best is its own.
    """
    t, p = spec.trajectory, spec.planner
    m = waypoints.shape[0]
    estimator = LegEstimator(flow, t.v_max, t.speed_limit, t.weights)
    out: list[tuple[list[int], str, np.ndarray | None]] = []
    if p.ordering == "search":
        orders, _, times = search_orders(
            estimator, t.start, waypoints, t.goal, t0=t.t0, k=p.candidates, seed=seed
        )
        out += [(order, "search", lt) for order, lt in zip(orders, times, strict=True)]
    seen: set[tuple[int, ...]] = set()
    points = np.vstack([t.start, waypoints, t.goal])
    for order in random_orders(m, p.c2, seed):
        if tuple(order) in seen:
            continue
        seen.add(tuple(order))
        _, lt = estimator.orders(points, np.array([order]), t.t0)
        out.append((order, "shuffle", lt[0]))
    return out


def plan_mission(
    spec: MissionSpec, progress: ProgressFn | None = None, context: Reference | None = None
) -> Plan:
    """Run Algorithm 1 for ``spec`` and return the :class:`~dcs_gcs.plan.Plan`.

    ``progress(done, total, label)`` is called at every step (a callback may raise
    :class:`~dcs_gcs.errors.Cancelled`). ``context`` reuses the reference (flow, POD,
    temporal model) of an earlier :func:`build_reference` of the same spec's flow. Raises
    :class:`~dcs_gcs.errors.InfeasibleError` when no ordering has a feasible trajectory
    (naming the point that cannot be reached), and :class:`~dcs_gcs.errors.DcsError`
    subclasses for bad flows or parameters.
    """
    started = time.perf_counter()
    spec.validate()
    p = spec.planner
    n_orders = p.c2 + (p.candidates if p.ordering == "search" else 0)
    total = 3 + n_orders
    report(progress, 0, total, "POD")
    if context is not None:
        fit_to_flow(spec, context.flow)
        _check_endpoints(spec, context.flow)
    ctx = context or build_reference(spec)
    report(progress, 1, total, "waypoints")

    def inner(done: int, count: int, label: str) -> None:
        report(progress, 1, total, f"waypoints {done}/{count}")

    selection = select(spec, ctx, progress=inner)
    waypoints = selection.points
    report(progress, 2, total, "ordering search")
    candidates = candidate_orders(spec, ctx.flow, waypoints, p.seed)
    _check_record(spec, ctx.flow, candidates)
    total = 3 + len(candidates)
    optimizer = make_optimizer(spec, ctx, p.m)
    results: list[tuple[OrderingResult, TrajectoryResult | None]] = []
    solved: dict[tuple[int, ...], TrajectoryResult | None] = {}
    used: dict[tuple[int, ...], tuple[int, float]] = {}  # IPOPT iterations, seconds
    skipped: dict[tuple[int, ...], str] = {}
    failure: InfeasibleError | None = None
    for i, (order, source, leg_times) in enumerate(candidates):
        label = f"{source} {i + 1}/{len(candidates)}"
        report(progress, 3 + i, total, label)
        key = tuple(order)
        if key not in solved:

            def step(iterations: int, seconds: float, i=i, label=label) -> None:
                # The bar moves within the ordering too, never reaching its end.
                inner = iterations / (iterations + ITERATION_SCALE)
                report(progress, 3 + i + inner, total, f"{label}: {iterations} it, {seconds:.1f} s")

            budget = order_budget(spec, step)
            solved[key] = None
            try:
                solved[key] = solve_order(optimizer, spec, waypoints, order, leg_times, budget)
            except InfeasibleError as exc:
                failure = failure or exc
            except SolveLimitReached as exc:
                skipped[key] = str(exc)
            used[key] = (budget.used, budget.elapsed)
        res = solved[key]
        costs = (res.D, res.E, res.F, res.J) if res is not None else (None,) * 4
        ok = res is not None and res.success
        entry = OrderingResult(order, source, *costs, ok, *used[key], skipped.get(key))
        results.append((entry, res))
    report(progress, total, total, "done")
    feasible = [(o, r) for o, r in results if r is not None and o.success]
    if not feasible:
        if skipped and failure is None:
            raise InfeasibleError(
                f"no ordering finished within the caps ({len(skipped)} of {len(solved)} "
                f"skipped, the first: {next(iter(skipped.values()))}); raise "
                "planner.max_seconds_per_order or planner.max_iterations (0: no cap)"
            )
        raise failure or InfeasibleError(
            "no ordering gave a trajectory that keeps the speed limit and the keep-out margin "
            f"({spec.keep_out_margin():g} m from the keep-out areas and the masked cells)"
        )
    best_o, best = min(feasible, key=lambda item: item[0].J)
    expected = expected_error_summary(ctx, best.trajectory)
    return Plan(
        spec=spec,
        waypoints=waypoints,
        indices=selection.indices,
        order=best_o.order,
        trajectory=best.trajectory,
        costs=Costs(best.D, best.E, best.F, best.J),
        orderings=[o for o, _ in results],
        selection={
            **selection.to_dict(),
            "harmonic_model": ctx.model.describe(),
            "harmonic_floor": ctx.model.floor_,
            "temporal_model": ctx.model.to_dict(),
            "expected_error": expected["parts"],
            "warnings": expected["warnings"],
            "sigma": ctx.sigma,
        },
        solver={
            "build_seconds": optimizer.build_seconds,
            "solves": sum(r is not None and r.success for r in solved.values()),
            "iterations": sum(o.iterations for o, _ in results),
            "max_speed_excess": best.excess,
            "max_acceleration": best.acceleration,
            **clearance_summary(spec, best),
            "status": best.status,
            "skipped": len(skipped),
            "ordering": ordering_summary([o for o, _ in results], best_o),
        },
        seconds=time.perf_counter() - started,
        clock=FlowClock.of_flow(ctx.flow, spec.geo.time_scale),
    )


def clearance_summary(spec: MissionSpec, result: TrajectoryResult) -> dict[str, Any]:
    """The plan's ``min_clearance`` (metres: a lower bound of the distance from the whole
    path to the nearest keep-out box or masked cell, None without any) and the
    ``keep_out_margin`` (metres) it keeps."""
    clear = result.clearance * spec.geo.length_scale if np.isfinite(result.clearance) else None
    return {"min_clearance": clear, "keep_out_margin": spec.keep_out_margin()}


def expected_error_summary(ctx: Reference, trajectory) -> dict[str, Any]:
    """The expected error of a planned path over the record and over its sampled window
    (floor and estimation parts) and the warnings about it, as JSON-ready data."""
    from dcs_gcs.reconstruct.diagnostics import error_warnings

    t, xy = trajectory.t, trajectory.xy
    parts = ctx.model.expected_error_parts(t, xy[:, 0], xy[:, 1], ctx.sigma)
    warnings = [*ctx.model.warnings_, *error_warnings(parts, t, ctx.model.record_)]
    return {"parts": parts, "warnings": [w.to_dict() for w in warnings]}


def ordering_summary(results: list[OrderingResult], best: OrderingResult) -> dict[str, Any]:
    """Which ordering won, and the best J of the search and of the shuffles."""
    out: dict[str, Any] = {"winner": best.source, "order": best.order, "J": best.J}
    for source in ("search", "shuffle"):
        js = [o.J for o in results if o.source == source and o.success]
        out[f"best_{source}_J"] = min(js) if js else None
    s, r = out["best_search_J"], out["best_shuffle_J"]
    if s is not None and r is not None:
        out["search_gain"] = r - s
        out["search_gain_percent"] = 100 * (r - s) / r if r else 0.0
    return out


def _check_record(spec: MissionSpec, flow: FlowField, candidates) -> None:
    """Refuse, before any NLP, a mission that cannot end before a finite record does: its
    shortest estimated duration (the leg estimate over the candidate orders) against the
    record left after ``t0``."""
    left = record_left(flow, spec.trajectory.t0)
    if left is None:
        return
    t0, record = spec.trajectory.t0, flow.t
    span = f"the record runs from t = {record[0]:g} to {record[-1]:g} ({flow.duration:g} s, "
    span += f"{record.size} snapshots)"
    if not record[0] <= t0 < record[-1]:
        raise InfeasibleError(f"trajectory.t0 = {t0:g} is outside the flow record: {span}")
    times = [float(np.sum(lt)) for _, _, lt in candidates if lt is not None]
    if times and min(times) > left:
        raise InfeasibleError(
            f"the mission needs about {min(times):.4g} s (the leg estimate of its best "
            f"ordering at v_max = {spec.trajectory.v_max:g}), but only {left:.4g} s of flow "
            f"are left after t0 = {t0:g}: {span}; use fewer waypoints (planner.m), a faster "
            "vehicle (trajectory.v_max), an earlier trajectory.t0 or a longer record"
        )


def _check_endpoints(spec: MissionSpec, flow: FlowField) -> None:
    """Start and goal inside the domain (else bad input, :class:`SpecError`), outside
    keep-out areas and farther than the keep-out margin from them (else
    :class:`InfeasibleError`)."""
    b = flow.bounds
    boxes = avoided_boxes(spec, flow)
    metres = spec.keep_out_margin()
    scale = spec.geo.length_scale
    for name in ("start", "goal"):
        x, y = getattr(spec.trajectory, name)
        if not b.contains(x, y):  # a value the flow rules out: bad input (exit code 2)
            raise SpecError(
                f"trajectory.{name} ({x:g}, {y:g}) is outside the domain "
                f"[{b.xmin:g}, {b.xmax:g}] x [{b.ymin:g}, {b.ymax:g}]"
            )
        clear = float(clearance(np.array([x, y]), boxes))
        if clear <= 0:
            raise InfeasibleError(
                f"trajectory.{name} ({x:g}, {y:g}) is inside a keep-out area or a masked cell"
            )
        if clear * scale < metres:
            raise InfeasibleError(
                f"trajectory.{name} ({x:g}, {y:g}) is {clear * scale:.3g} m from a keep-out "
                f"area or a masked cell, closer than planner.keep_out_margin = {metres:g} m "
                "(move it, or lower the margin)"
            )
