"""Re-timing a plan: the same waypoints in the same order, the trajectory re-solved for
another start time ``t0`` (a late or early start, :mod:`dcs_gcs.link.flow_clock`).

The trajectory NLP is parametric in ``t0`` (:mod:`dcs_gcs.trajectory`), so re-timing is one
ordering's solves, not a plan: no POD search, no waypoint selection, no ordering search. It
goes through the planner's public pieces: :func:`dcs_gcs.planner.make_optimizer` for the
spec with the new ``t0`` (its record left, for a finite flow record), and
:func:`dcs_gcs.planner.solve_order` for the plan's order, warm-started from the current
trajectory's segment durations (the initial guess is the spline through the same points
timed like the plan; the problem with ``E`` then starts from the one without, as in the
planner). The flow's reference (POD, temporal model: the ``E`` term) is built unless given.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from dcs_gcs.analysis import Reference
from dcs_gcs.errors import InfeasibleError
from dcs_gcs.plan import OrderingResult, Plan
from dcs_gcs.planner import (
    build_reference,
    clearance_summary,
    make_optimizer,
    record_left,
    solve_order,
)
from dcs_gcs.progress import ProgressFn, report


def retime_plan(
    plan: Plan,
    t0: float,
    *,
    reference: Reference | None = None,
    progress: ProgressFn | None = None,
) -> Plan:
    """``plan`` re-solved to start at flow time ``t0`` (same waypoints, same order, same
    flow clock).

    ``reference`` the reference of the plan's flow (built when not given). Raises
    :class:`~dcs_gcs.errors.InfeasibleError` when ``t0`` leaves too little of a finite flow
    record, or when no feasible trajectory is found (naming the point that cannot be
    reached). The new plan's ``solver`` says ``retimed_from`` and ``retime_seconds``; its
    ``orderings`` hold the one ordering solved (source ``"retime"``).
    """
    started = time.perf_counter()
    t0 = float(t0)
    if not np.isfinite(t0):
        raise InfeasibleError(f"cannot re-time to t0 = {t0}")
    spec = copy.deepcopy(plan.spec)
    traj = plan.trajectory
    spec.trajectory.t0 = t0
    spec.trajectory.start = traj.xy[0].tolist()  # the plan's own ends (a spec may omit them)
    spec.trajectory.goal = traj.xy[-1].tolist()
    report(progress, 0, 3, "reference")
    ref = reference if reference is not None else build_reference(spec)
    left = record_left(ref.flow, t0)
    if left is not None and not float(ref.flow.t[0]) <= t0 < float(ref.flow.t[-1]):
        raise InfeasibleError(
            f"cannot re-time to t0 = {t0:.6g}: it is outside the flow record "
            f"[{ref.flow.t[0]:g}, {ref.flow.t[-1]:g}]"
        )
    report(progress, 1, 3, "building the trajectory problem")
    optimizer = make_optimizer(spec, ref, len(plan.order))
    leg_times = np.diff(traj.t[traj.waypoint_nodes])
    report(progress, 2, 3, f"re-solving for t0 = {t0:.6g}")
    result = solve_order(optimizer, spec, plan.waypoints, list(plan.order), leg_times)
    if not result.success:
        raise InfeasibleError(
            f"re-timing to t0 = {t0:.6g} found no feasible trajectory ({result.status})"
        )
    end = float(result.trajectory.t[-1])
    if left is not None and end > float(ref.flow.t[-1]):
        raise InfeasibleError(
            f"re-timed to t0 = {t0:.6g}, the mission would end at flow time {end:.6g}, after "
            f"the flow record (it ends at {ref.flow.t[-1]:g})"
        )
    seconds = time.perf_counter() - started
    report(progress, 3, 3, "re-timed")
    ordering = OrderingResult(
        list(plan.order), "retime", result.D, result.E, result.F, result.J, True,
        result.iterations, result.seconds,
    )  # fmt: skip
    return Plan(
        spec=spec,
        waypoints=plan.waypoints,
        indices=plan.indices,
        order=list(plan.order),
        trajectory=result.trajectory,
        costs=ordering.costs,
        orderings=[ordering],
        selection=dict(plan.selection),
        solver={
            "build_seconds": optimizer.build_seconds,
            "solves": 1,
            "iterations": result.iterations,
            "max_speed_excess": result.excess,
            "max_acceleration": result.acceleration,
            **clearance_summary(spec, result),
            "status": result.status,
            "retimed_from": plan.window[0],
            "retime_seconds": seconds,
            "original_costs": plan.costs.to_dict(),
        },
        seconds=seconds,
        clock=plan.clock,
    )
