"""Flow figures: the velocity field at one instant with the candidate grid, waypoints over
it and the per-trial errors of a selection (the paper's Fig. 3 and its sub-images).

:func:`draw_flow` draws the background on any matplotlib ``Axes`` so other figures (paths,
reconstructions) can reuse it; :func:`plot_selection` builds a whole figure. Units, land,
keep-outs and legends are :mod:`dcs_gcs.viz.axes`. Figures are
built on the Agg canvas (no pyplot state) and written as PNG when ``path`` is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.flow import FlowField, Snapshots
from dcs_gcs.viz.axes import Units, draw_keep_out, draw_land, legend_below

#: Arrows per axis at most; denser grids are thinned for a readable quiver.
MAX_ARROWS = (32, 16)


def new_figure(width: float, height: float):
    """A matplotlib ``Figure`` on the Agg canvas (no pyplot, no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | Path | None, dpi: int = 120):
    """Write ``fig`` as PNG to ``path`` (if given) and return it."""
    if path is not None:
        fig.savefig(Path(path), dpi=dpi, format="png")
    return fig


def field_at(
    source: FlowField | Snapshots, t: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``(x, y, u, v, t)`` on the source's grid at the snapshot (or time) nearest ``t``.

    ``u``, ``v`` are ``(ny, nx)`` with NaN at invalid cells; ``t`` is the time used.
    """
    if isinstance(source, Snapshots):
        k = int(np.argmin(np.abs(source.t - t)))
        return source.x, source.y, source.u[k], source.v[k], float(source.t[k])
    grid = source.grid()
    u, v = source.velocity(grid.x[None, :], grid.y[:, None], t)
    shape = (grid.y.size, grid.x.size)
    u, v = np.broadcast_to(u, shape).astype(float), np.broadcast_to(v, shape).astype(float)
    valid_at = getattr(source, "valid_at", None)
    if valid_at is not None:
        valid = valid_at(grid.x[None, :], grid.y[:, None])
        u, v = np.where(valid, u, np.nan), np.where(valid, v, np.nan)
    return grid.x, grid.y, u, v, float(t)


def draw_flow(
    ax,
    source: FlowField | Snapshots,
    t: float = 0.0,
    *,
    style: str = "quiver",
    candidates: np.ndarray | bool = True,
    keep_out: Sequence[Sequence[float]] = (),
    colorbar: bool = True,
    units: Units | None = None,
    land: Any = None,
):
    """Draw the velocity field at ``t`` on ``ax``: arrows (``quiver``) or ``streamlines``
    coloured by speed (m/s through ``units``' frame, else domain units), the land (the
    masked cells of ``land``, default the source's), the candidate grid as dots, keep-out
    rectangles hatched, and the axes labelled in ``units`` (default domain units).

    ``candidates``: True for the valid grid cells (of a Snapshots source or the flow's grid),
    an ``(n, 2)`` array of points, or False for none. The title says the flow time shown.
    Returns the artist coloured by speed.
    """
    if style not in ("quiver", "streamlines"):
        raise ValueError(f"style must be 'quiver' or 'streamlines', got {style!r}")
    units = units or Units()
    x, y, u, v, t_used = field_at(source, t)
    speed = np.hypot(u, v) * units.speed_factor
    if style == "quiver":
        sx = max(1, int(np.ceil(x.size / MAX_ARROWS[0])))
        sy = max(1, int(np.ceil(y.size / MAX_ARROWS[1])))
        X, Y = np.meshgrid(x[::sx], y[::sy])
        us, vs = u[::sy, ::sx], v[::sy, ::sx]
        artist = ax.quiver(X, Y, us, vs, speed[::sy, ::sx], cmap="viridis", pivot="mid")
    else:
        ok = np.isfinite(speed)
        artist = ax.streamplot(
            x,
            y,
            np.where(ok, u, 0.0),
            np.where(ok, v, 0.0),
            color=np.where(ok, speed, 0.0),
            cmap="viridis",
            density=1.2,
            linewidth=0.8,
        ).lines
    if candidates is True:
        if isinstance(source, Snapshots):
            pts = source.points
        else:
            ok = np.isfinite(speed)
            xx, yy = np.meshgrid(x, y)
            pts = np.column_stack([xx[ok], yy[ok]])
    elif candidates is False:
        pts = np.empty((0, 2))
    else:
        pts = np.asarray(candidates, dtype=float)
    if pts.size:
        ax.plot(pts[:, 0], pts[:, 1], ".", color="0.6", ms=1.5, zorder=1, label="candidate cells")
    draw_land(ax, source if land is None else land)
    draw_keep_out(ax, keep_out)
    if colorbar:
        ax.figure.colorbar(artist, ax=ax, label=f"speed ({units.velocity})", shrink=0.8)
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_aspect("equal")
    units.label_map(ax)
    ax.set_title(f"flow at {units.when(t_used)}")
    return artist


def draw_waypoints(
    ax,
    points: np.ndarray,
    *,
    color: str = "red",
    numbers: bool = True,
    labels: Sequence[str] | None = None,
    label: str | None = "waypoints",
    ms: float = 7,
) -> None:
    """Waypoints ``(m, 2)`` as dots (in the legend as ``label``), labelled ``labels``
    (default: numbered 1, 2, ... in the order given) unless ``numbers`` is False."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    ax.plot(
        points[:, 0],
        points[:, 1],
        "o",
        color=color,
        ms=ms,
        mec="white",
        mew=1.0,
        zorder=5,
        clip_on=False,
        label=label,
        ls="none",
    )
    if numbers:
        labels = labels or [str(i) for i in range(1, len(points) + 1)]
        for text, (px, py) in zip(labels, points, strict=True):
            ax.annotate(
                text,
                (px, py),
                xytext=(4, 4),
                textcoords="offset points",
                color=color,
                zorder=6,
                annotation_clip=False,
            )


def draw_ends(ax, start, goal, *, color: str = "black", ms: float = 9) -> None:
    """The start (square) and the goal (triangle), labelled for the legend."""
    ax.plot(*start, "s", color=color, ms=ms, zorder=6, clip_on=False, label="start", ls="none")
    ax.plot(*goal, "^", color=color, ms=ms + 1, zorder=6, clip_on=False, label="goal", ls="none")


def draw_trial_errors(ax, trial_errors: np.ndarray, pod_floor: float | None = None) -> None:
    """Expected reconstruction error of each trial (log scale; the randomised methods'
    draws, ``optimal``'s restarts, ``qr``'s set and guard), the best marked, the POD floor."""
    errors = np.asarray(trial_errors, dtype=float)
    trials = np.arange(1, errors.size + 1)
    ax.semilogy(trials, errors, "o-", color="0.3", ms=4, lw=0.8, label="trial")
    best = int(np.nanargmin(errors))
    ax.semilogy(trials[best], errors[best], "o", color="red", ms=8, label="chosen")
    if pod_floor is not None and pod_floor > 0:
        ax.axhline(pod_floor, color="tab:blue", ls="--", lw=1.0, label="POD floor")
    ax.set_xlabel("trial (a candidate waypoint set)")
    ax.set_ylabel("expected relative error (no units)")
    ax.set_title("each trial's error over all snapshots", fontsize="medium")
    ax.legend(loc="best", fontsize="small")


def plot_selection(
    source: FlowField | Snapshots,
    selection,
    path: str | Path | None = None,
    *,
    t: float = 0.0,
    style: str = "quiver",
    keep_out: Sequence[Sequence[float]] = (),
    title: str | None = None,
    units: Units | None = None,
):
    """Waypoints of a :class:`~dcs_gcs.sensing.Selection` over the flow at ``t``, beside the
    per-trial errors when the method drew trials. Returns the ``Figure``."""
    units = units or Units()
    trials = selection.trial_errors is not None and len(selection.trial_errors) > 1
    fig = new_figure(11.0 if trials else 7.5, 4.6)
    if trials:
        ax_err, ax = fig.subplots(1, 2, width_ratios=[1, 1.6])
        draw_trial_errors(ax_err, selection.trial_errors, selection.pod_floor)
    else:
        ax = fig.subplots()
    draw_flow(ax, source, t, style=style, keep_out=keep_out, units=units)
    draw_waypoints(ax, selection.points)
    shown = ax.get_title()
    ax.set_title(
        title
        or f"{selection.method}: m = {selection.m}, r = {selection.modes}, "
        f"error {selection.error:.3g} (floor {selection.pod_floor:.3g})\n"
        f"{shown} (the waypoints are chosen over all snapshots)",
        fontsize="medium",
    )
    legend_below(fig, [ax])
    return save_figure(fig, path)
