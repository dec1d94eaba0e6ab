"""Plan figures: waypoints over the flow, the trajectory over the flow (the paper's Fig. 5),
and the performance sweep (the paper's Fig. 7).

Every function returns a matplotlib ``Figure`` (Agg canvas, no pyplot state) and writes it
as PNG when ``path`` is given. The flow background is :func:`dcs_gcs.viz.flow.draw_flow`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.flow import FlowField, Snapshots
from dcs_gcs.plan import Plan
from dcs_gcs.viz.flow import draw_flow, draw_trial_errors, draw_waypoints, new_figure, save_figure


def plot_waypoints(
    source: FlowField | Snapshots, plan: Plan, path: str | Path | None = None, *, t: float = 0.0
):
    """The selected waypoints over the flow at ``t``, each labelled with its number in
    visiting order and its selection index (``2 (s1)``: visited second, selected first),
    beside the per-trial errors when the selection method drew trials."""
    sel = plan.selection
    trials = sel.get("trial_errors")
    has_trials = trials is not None and len(trials) > 1
    fig = new_figure(11.0 if has_trials else 7.5, 4.0)
    if has_trials:
        ax_err, ax = fig.subplots(1, 2, width_ratios=[1, 1.6])
        draw_trial_errors(ax_err, np.asarray(trials, dtype=float), sel.get("pod_floor"))
    else:
        ax = fig.subplots()
    draw_flow(ax, source, t, keep_out=plan.spec.planner.keep_out)
    labels = [f"{k} (s{i})" for i, k in enumerate(plan.visit_numbers, start=1)]
    draw_waypoints(ax, plan.waypoints, labels=labels)
    error = sel.get("error")
    floor = sel.get("pod_floor")
    title = f"{sel.get('method', '?')}: m = {len(plan.waypoints)}"
    if error is not None and floor is not None:
        title += f", error {error:.3g} (POD floor {floor:.3g})"
    ax.set_title(title + "\nnumbered in visiting order (s: selection order)", fontsize="medium")
    return save_figure(fig, path)


def draw_trajectory(ax, plan: Plan, *, dt: float = 0.01, color: str = "black") -> None:
    """The planned path, start (square), goal (triangle) and the waypoints numbered in
    visiting order, on ``ax``."""
    _, pos, _ = plan.trajectory.sample(dt)
    ax.plot(pos[:, 0], pos[:, 1], "-", color=color, lw=1.6, zorder=4, label="trajectory")
    start, goal = plan.trajectory.xy[0], plan.trajectory.xy[-1]
    ax.plot(*start, "s", color=color, ms=9, zorder=6, clip_on=False, label="start")
    ax.plot(*goal, "^", color=color, ms=10, zorder=6, clip_on=False, label="goal")
    draw_waypoints(ax, plan.ordered_waypoints)


def plot_trajectory(
    source: FlowField | Snapshots,
    plan: Plan,
    path: str | Path | None = None,
    *,
    t: float | None = None,
):
    """The trajectory over the flow at ``t`` (default: the start time), like the paper's
    Fig. 5, titled with its costs."""
    t = plan.trajectory.t[0] if t is None else t
    fig = new_figure(8.0, 4.4)
    ax = fig.subplots()
    draw_flow(ax, source, t, candidates=False, keep_out=plan.spec.planner.keep_out)
    draw_trajectory(ax, plan)
    c = plan.costs
    ax.set_title(
        f"D = {c.text('D', '.3f')}, F = {c.text('F', '.3f')}, E = {c.text('E', '.3g')}, "
        f"J = {c.text('J', '.3f')} "
        f"(flow at t = {t:g})",
        fontsize="medium",
    )
    ax.legend(loc="upper left", fontsize="small", framealpha=0.8)
    return save_figure(fig, path)


def plot_sweep(summary: Sequence[Mapping[str, Any]], path: str | Path | None = None):
    """Mean and 1-sigma of E, F and D against the waypoint count (the paper's Fig. 7).

    ``summary`` rows hold ``m`` and ``E_mean``, ``E_std``, ``F_mean``, ... (as
    :func:`dcs_gcs.sweep.summarise` returns them).
    """
    fig = new_figure(13.0, 3.6)
    axes = fig.subplots(1, 3)
    m = np.array([row["m"] for row in summary], dtype=float)
    labels = {
        "E": "(a) expected reconstruction error E",
        "F": "(b) energy F",
        "D": "(c) duration D",
    }
    for ax, (key, title) in zip(axes, labels.items(), strict=True):
        mean = np.array([row[f"{key}_mean"] for row in summary], dtype=float)
        std = np.array([row[f"{key}_std"] for row in summary], dtype=float)
        ax.fill_between(m, mean - std, mean + std, color="tab:blue", alpha=0.2, lw=0)
        ax.plot(m, mean, "o-", color="tab:blue", ms=4)
        ax.set_xlabel("waypoints m")
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xticks(m)
    return save_figure(fig, path)
