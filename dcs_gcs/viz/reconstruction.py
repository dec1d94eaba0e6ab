"""Reconstruction figures: reference / reconstructed / difference (the paper's Fig. 6), error
over time with the model floor, and planned path vs flown track (the paper's Fig. 8).

Every function returns a matplotlib ``Figure`` (built on the Agg canvas, no pyplot state)
and writes it as PNG when ``path`` is given.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dcs_gcs.flow import Snapshots
from dcs_gcs.reconstruct.moving import MovingEstimate, ReconstructionReport

Track = tuple[np.ndarray, np.ndarray, np.ndarray]  # t, x, y (N,) each


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | Path | None, dpi: int = 120):
    if path is not None:
        fig.savefig(Path(path), dpi=dpi, format="png")
    return fig


def _component_maps(
    reference: Snapshots, estimate: MovingEstimate, time: float, component: str
) -> tuple[int, np.ndarray, np.ndarray]:
    if component not in ("u", "v"):
        raise ValueError(f"component must be 'u' or 'v', got {component!r}")
    k = int(np.argmin(np.abs(np.asarray(reference.t) - time)))
    ref = (reference.u if component == "u" else reference.v)[k]
    u, v = estimate.grids(reference.t[k])
    rec = (u if component == "u" else v)[0]
    return k, ref, rec


def _draw_track(ax, track: Track | None, time: float | None, color: str = "k", label=None):
    if track is None:
        return
    t, x, y = (np.asarray(a, dtype=float) for a in track)
    ax.plot(x, y, "-", color=color, lw=1.0, label=label)
    if time is not None and t.size:
        done = t <= time
        if done.any():
            ax.plot(x[done][-1], y[done][-1], "o", color=color, ms=5)


def _field_panel(ax, reference: Snapshots, data, title, vmin, vmax, cmap):
    b = (reference.x[0], reference.x[-1], reference.y[0], reference.y[-1])
    im = ax.imshow(data, origin="lower", extent=b, vmin=vmin, vmax=vmax, cmap=cmap, aspect="equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    return im


def reconstruction_figure(
    reference: Snapshots,
    estimate: MovingEstimate,
    time: float,
    track: Track | None = None,
    component: str = "u",
    path: str | Path | None = None,
):
    """Reference, reconstructed and difference maps of ``component`` at the reference
    snapshot nearest ``time`` (the paper's Fig. 6), with the sample ``track`` drawn and the
    vehicle's position at that time marked."""
    k, ref, rec = _component_maps(reference, estimate, time, component)
    diff = ref - rec
    fig = _figure(13, 3.6)
    axes = fig.subplots(1, 3)
    lim = float(np.nanmax(np.abs(ref))) or 1.0
    tk = float(reference.t[k])
    im = _field_panel(
        axes[0], reference, ref, f"(a) reference {component}, t = {tk:g}", -lim, lim, "RdBu_r"
    )
    _field_panel(axes[1], reference, rec, f"(b) reconstructed {component}", -lim, lim, "RdBu_r")
    fig.colorbar(im, ax=axes[:2], shrink=0.8)
    dlim = float(np.nanmax(np.abs(diff))) or 1.0
    im2 = _field_panel(axes[2], reference, diff, "(c) difference (a) - (b)", -dlim, dlim, "PuOr_r")
    fig.colorbar(im2, ax=axes[2], shrink=0.8)
    for ax in axes:
        _draw_track(ax, track, tk)
    return _save(fig, path)


def error_figure(
    reports: ReconstructionReport | Mapping[str, ReconstructionReport],
    path: str | Path | None = None,
):
    """Relative full-field error over time of one or several reports, each with its model
    floor (dashed) and, where known, the error predicted from the covariance (dotted)."""
    if isinstance(reports, ReconstructionReport):
        reports = {reports.method: reports}
    fig = _figure(8, 3.6)
    ax = fig.subplots()
    colors = ["C0", "C1", "C2", "C3", "C4"]
    for i, (name, rep) in enumerate(reports.items()):
        c = colors[i % len(colors)]
        ax.semilogy(rep.times, rep.error_over_time, color=c, label=f"{name}: error {rep.error:.3g}")
        ax.semilogy(
            rep.times,
            rep.floor_over_time,
            "--",
            color=c,
            lw=0.8,
            label=f"{name}: floor {rep.floor:.3g}",
        )
        if rep.predicted_over_time is not None:
            ax.semilogy(
                rep.times,
                rep.predicted_over_time,
                ":",
                color=c,
                lw=0.8,
                label=f"{name}: predicted (noise)",
            )
        if rep.sample_span is not None and np.all(np.isfinite(rep.sample_span)):
            ax.axvspan(*rep.sample_span, color=c, alpha=0.08, lw=0)
    ax.set_xlabel("flow time (shaded: sampled)")
    ax.set_ylabel("relative full-field error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def comparison_figure(
    reference: Snapshots,
    planned: tuple[MovingEstimate, ReconstructionReport, Track],
    flown: tuple[MovingEstimate, ReconstructionReport, Track],
    time: float,
    *,
    offset: tuple[np.ndarray, np.ndarray],
    component: str = "u",
    path: str | Path | None = None,
):
    """Planned path vs flown track (the paper's Fig. 8): both tracks and the track's
    ``offset`` from the plan over time (``(times, metres)``, as
    :func:`dcs_gcs.plan.track_offset` gives it) on the left, then for each sample set
    ``(estimate, its report, its track)`` the reconstruction of ``component`` at the snapshot
    nearest ``time`` and its error map, titled with the report's overall error."""
    (est_p, rep_p, trk_p), (est_f, rep_f, trk_f) = planned, flown
    fig = _figure(13, 6.4)
    axes = fig.subplots(2, 3)
    ax = axes[0, 0]
    _draw_track(ax, trk_p, None, "C0", "planned")
    _draw_track(ax, trk_f, None, "C3", "flown")
    b = (reference.x[0], reference.x[-1], reference.y[0], reference.y[-1])
    ax.set_xlim(b[0], b[1])
    ax.set_ylim(b[2], b[3])
    ax.set_aspect("equal")
    ax.set_title("(a) planned path and flown track", fontsize=9)
    ax.legend(fontsize=7)
    t_off, off = (np.asarray(a, dtype=float) for a in offset)
    ax = axes[1, 0]
    ax.plot(t_off, off, color="C3")
    ax.set_xlabel("flow time")
    ax.set_ylabel("offset from plan (m)")
    peak = float(off.max()) if off.size else 0.0
    ax.set_title(f"track offset (max {peak:.3g} m)", fontsize=9)
    ax.grid(True, alpha=0.3)
    k, ref, _ = _component_maps(reference, est_p, time, component)
    lim = float(np.nanmax(np.abs(ref))) or 1.0
    tk = float(reference.t[k])
    rows = (("planned", est_p, rep_p, trk_p), ("flown", est_f, rep_f, trk_f))
    for row, (name, est, rep, trk) in enumerate(rows):
        _, ref, rec = _component_maps(reference, est, time, component)
        letter = "bc"[row]
        im = _field_panel(
            axes[row, 1],
            reference,
            rec,
            f"({letter}) {name}: reconstructed {component}, t = {tk:g}",
            -lim,
            lim,
            "RdBu_r",
        )
        diff = ref - rec
        dlim = float(np.nanmax(np.abs(diff))) or 1.0
        im2 = _field_panel(
            axes[row, 2],
            reference,
            diff,
            f"{name}: error map (overall relative error {rep.error:.3g})",
            -dlim,
            dlim,
            "PuOr_r",
        )
        fig.colorbar(im, ax=axes[row, 1], shrink=0.8)
        fig.colorbar(im2, ax=axes[row, 2], shrink=0.8)
        for ax in axes[row, 1:]:
            _draw_track(ax, trk, tk)
    return _save(fig, path)
