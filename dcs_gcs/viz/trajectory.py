"""Plan figures: waypoints over the flow, the trajectory over the flow (the paper's Fig. 5),
and the performance sweep (the paper's Fig. 7).

Every function returns a matplotlib ``Figure`` (Agg canvas, no pyplot state) and writes it
as PNG when ``path`` is given. The flow background is :func:`dcs_gcs.viz.flow.draw_flow`;
lengths, times and speeds are labelled in the plan's geo frame (:mod:`dcs_gcs.viz.axes`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.flow import FlowField, Snapshots, masked_boxes
from dcs_gcs.plan import Plan
from dcs_gcs.viz.axes import Units, draw_margin, legend_below, letter_titles, second_axis
from dcs_gcs.viz.flow import (
    draw_ends,
    draw_flow,
    draw_trial_errors,
    draw_waypoints,
    new_figure,
    save_figure,
)


def plot_waypoints(
    source: FlowField | Snapshots,
    plan: Plan,
    path: str | Path | None = None,
    *,
    t: float | None = None,
):
    """The selected waypoints over the flow at ``t`` (default: the trajectory's start
    time; the title says which time the field is), each labelled with its number in
    visiting order and its selection index (``2 (s1)``: visited second, selected first),
    beside the per-trial errors when the selection method drew trials."""
    t = plan.trajectory.t[0] if t is None else t
    sel = plan.selection
    trials = sel.get("trial_errors")
    has_trials = trials is not None and len(trials) > 1
    fig = new_figure(11.0 if has_trials else 7.5, 4.6)
    if has_trials:
        ax_err, ax = fig.subplots(1, 2, width_ratios=[1, 1.6])
        draw_trial_errors(ax_err, np.asarray(trials, dtype=float), sel.get("pod_floor"))
    else:
        ax = fig.subplots()
    draw_flow(ax, source, t, keep_out=plan.spec.planner.keep_out, units=Units.of(plan.spec.geo))
    shown = ax.get_title()
    labels = [f"{k} (s{i})" for i, k in enumerate(plan.visit_numbers, start=1)]
    draw_waypoints(ax, plan.waypoints, labels=labels)
    error = sel.get("error")
    floor = sel.get("pod_floor")
    title = f"{sel.get('method', '?')}: m = {len(plan.waypoints)}"
    if error is not None and floor is not None:
        title += f", error {error:.3g} (POD floor {floor:.3g})"
    ax.set_title(
        f"{title}\n{shown}; waypoints chosen over all snapshots,\n"
        "numbered in visiting order (s: selection order)",
        fontsize="medium",
    )
    legend_below(fig, [ax])
    return save_figure(fig, path)


def draw_trajectory(ax, plan: Plan, *, dt: float = 0.01, color: str = "black") -> None:
    """The planned path, start (square), goal (triangle) and the waypoints numbered in
    visiting order, on ``ax``."""
    _, pos, _ = plan.trajectory.sample(dt)
    ax.plot(pos[:, 0], pos[:, 1], "-", color=color, lw=1.6, zorder=4, label="trajectory")
    draw_ends(ax, plan.trajectory.xy[0], plan.trajectory.xy[-1], color=color)
    draw_waypoints(ax, plan.ordered_waypoints, label="waypoints (visiting order)")


def plot_trajectory(
    source: FlowField | Snapshots,
    plan: Plan,
    path: str | Path | None = None,
    *,
    t: float | None = None,
):
    """The trajectory over the flow at ``t`` (default: the start time), like the paper's
    Fig. 5, with land and keep-out areas and the margin the path keeps from them, titled
    with its costs."""
    t = plan.trajectory.t[0] if t is None else t
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    units = Units.of(plan.spec.geo)
    keep_out = np.asarray(plan.spec.planner.keep_out, dtype=float).reshape(-1, 4)
    draw_flow(ax, source, t, candidates=False, keep_out=keep_out, units=units)
    shown = ax.get_title()
    metres = plan.spec.keep_out_margin()
    draw_margin(
        ax,
        np.vstack([keep_out, masked_boxes(source)]),
        metres / plan.spec.geo.length_scale,
        label=f"keep-out margin ({metres:g} m)",
    )
    draw_trajectory(ax, plan)
    c = plan.costs
    duration = "-" if c.D is None else units.duration(c.D)
    ax.set_title(
        f"D = {duration}, F = {c.text('F', '.3f')}, E = {c.text('E', '.3g')}, "
        f"J = {c.text('J', '.3f')}\n{shown}",
        fontsize="medium",
    )
    legend_below(fig, [ax])
    return save_figure(fig, path)


def plot_sweep(
    summary: Sequence[Mapping[str, Any]],
    path: str | Path | None = None,
    *,
    units: Units | None = None,
):
    """Mean and spread of E, F and D against the waypoint count (the paper's Fig. 7): the
    line is the mean over the successful trajectories of each m (every waypoint set in each
    of its orderings), the band one standard deviation about it.

    ``summary`` rows hold ``m``, ``n``, ``failed`` and ``E_mean``, ``E_std``, ``F_mean``, ...
    (as :func:`dcs_gcs.sweep.summarise` returns them); ``units`` the geo frame's scales
    (D in seconds, F in m^2/s beside the domain units).
    """
    units = units or Units()
    fig = new_figure(13.0, 4.2)
    axes = fig.subplots(1, 3)
    m = np.array([row["m"] for row in summary], dtype=float)
    n = [int(row.get("n", 0)) for row in summary]
    failed = sum(int(row.get("failed", 0)) for row in summary)
    keys = ("E", "F", "D")
    letter_titles(
        axes,
        ["expected reconstruction error E", "energy F", "duration D"],
        fontsize=9,
    )
    for ax, key in zip(axes, keys, strict=True):
        mean = np.array([_number(row[f"{key}_mean"]) for row in summary], dtype=float)
        std = np.array([_number(row[f"{key}_std"]) for row in summary], dtype=float)
        ax.fill_between(
            m, mean - std, mean + std, color="tab:blue", alpha=0.2, lw=0, label="\u00b11 std"
        )
        ax.plot(m, mean, "o-", color="tab:blue", ms=4, label="mean")
        ax.set_xlabel("waypoints m")
        ax.grid(True, alpha=0.3)
        ax.set_xticks(m)
    axes[0].set_ylabel("E, relative error (no units)")
    unit, factor = units.energy
    axes[1].set_ylabel(f"F ({unit})")
    if factor is not None and factor != 1.0:
        second_axis(axes[1], "y", factor, "F (m\N{SUPERSCRIPT TWO}/s)")
    d_hi = float(np.nanmax(axes[2].get_ylim()))
    units.label_time(axes[2], d_hi, axis="y", name="D")
    counts = ", ".join(f"{k}" for k in n) if len(set(n)) > 1 else (f"{n[0]}" if n else "0")
    fig.suptitle(
        "line: mean over the successful trajectories of each m (every waypoint set in each of "
        f"its orderings; n = {counts} per m{f', {failed} failed' if failed else ''}); "
        "band: \u00b11 standard deviation of them",
        fontsize=9,
    )
    legend_below(fig, axes[:1], ncols=2)
    return save_figure(fig, path)


def _number(value) -> float:
    return float("nan") if value is None else float(value)
