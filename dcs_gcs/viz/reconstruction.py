"""Reconstruction figures: reference / reconstructed / difference (the paper's Fig. 6) with
the error over time and the worst time, the error over time of several reconstructions with
the model floor, and planned path vs flown track (the paper's Fig. 8).

Every function returns a matplotlib ``Figure`` (built on the Agg canvas, no pyplot state)
and writes it as PNG when ``path`` is given. Velocities are drawn in m/s through the geo
frame's scales (``units``, default the plan's frame), positions and times as
:mod:`dcs_gcs.viz.axes` labels them; masked cells (land) are grey.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dcs_gcs.flow import Snapshots
from dcs_gcs.plan import Plan
from dcs_gcs.reconstruct.moving import MovingEstimate, ReconstructionReport
from dcs_gcs.viz.axes import LAND_COLOR, Units, draw_keep_out, draw_land, legend_below
from dcs_gcs.viz.flow import draw_ends, draw_waypoints, new_figure, save_figure

Track = tuple[np.ndarray, np.ndarray, np.ndarray]  # t, x, y (N,) each

#: Colours of the reports drawn together.
COLORS = ("C0", "C1", "C2", "C3", "C4")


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


def _draw_track(
    ax,
    track: Track | None,
    time: float | None,
    color: str = "k",
    label: str | None = "sample track",
):
    """The track as a line and the vehicle's position at ``time`` as a dot: its last fix
    by then (the track's first before it starts, its end after it ends)."""
    if track is None:
        return
    t, x, y = (np.asarray(a, dtype=float) for a in track)
    ax.plot(x, y, "-", color=color, lw=1.0, label=label, zorder=4)
    if time is not None and t.size:
        done = np.flatnonzero(t <= time)
        i = int(done[-1]) if done.size else int(np.argmin(t))
        ax.plot(
            x[i],
            y[i],
            "o",
            color=color,
            ms=5,
            zorder=5,
            ls="none",
            label="vehicle at the map's time" if label else None,
        )


def _draw_plan(ax, plan: Plan | None) -> None:
    """The plan's waypoints, start and goal and keep-out boxes (small, unnumbered)."""
    if plan is None:
        return
    draw_keep_out(ax, plan.spec.planner.keep_out)
    draw_waypoints(ax, plan.ordered_waypoints, numbers=False, ms=5, label="planned waypoints")
    draw_ends(ax, plan.trajectory.xy[0], plan.trajectory.xy[-1], ms=6)


def _field_panel(ax, reference: Snapshots, data, title, vmin, vmax, cmap, units: Units):
    import matplotlib

    b = (reference.x[0], reference.x[-1], reference.y[0], reference.y[-1])
    colours = matplotlib.colormaps[cmap].with_extremes(bad=LAND_COLOR)
    im = ax.imshow(
        data, origin="lower", extent=b, vmin=vmin, vmax=vmax, cmap=colours, aspect="equal"
    )
    draw_land(ax, reference)
    ax.set_title(title, fontsize=9)
    units.label_map(ax)
    return im


def _limit(*arrays: np.ndarray) -> float:
    """The largest finite magnitude of ``arrays`` (1 when there is none)."""
    values = [float(np.nanmax(np.abs(a))) for a in arrays if np.isfinite(a).any()]
    return max(values, default=0.0) or 1.0


def _index(times: np.ndarray, t: float) -> int:
    return int(np.argmin(np.abs(np.asarray(times, dtype=float) - t)))


def reconstruction_figure(
    reference: Snapshots,
    estimate: MovingEstimate,
    time: float,
    track: Track | None = None,
    component: str = "u",
    path: str | Path | None = None,
    *,
    report: ReconstructionReport | None = None,
    plan: Plan | None = None,
    units: Units | None = None,
):
    """Reference, reconstructed and difference maps of ``component`` at the reference
    snapshot nearest ``time`` (the paper's Fig. 6), and, so that one time cannot hide a
    large error, the difference at the time of the largest error and the error over time
    with both times marked.

    ``track`` (the samples' ``t, x, y``) is drawn with the vehicle's position at each map's
    time; ``plan`` adds its waypoints, start, goal and keep-outs and gives the units
    (default domain units); ``report`` is the estimate's report on ``reference`` (computed
    when not given).
    """
    units = units or Units.of(plan.spec.geo if plan is not None else None)
    if report is None:
        report = estimate.report(reference)
    k, ref, rec = _component_maps(reference, estimate, time, component)
    err = np.where(np.isfinite(report.error_over_time), report.error_over_time, -np.inf)
    worst_time = float(report.times[int(np.argmax(err))])
    kw, ref_w, rec_w = _component_maps(reference, estimate, worst_time, component)
    f = units.speed_factor
    ref, rec, ref_w, rec_w = ref * f, rec * f, ref_w * f, rec_w * f
    diff, diff_w = ref - rec, ref_w - rec_w
    tk, tw = float(reference.t[k]), float(reference.t[kw])
    err = report.error_over_time
    ek, ew = float(err[_index(report.times, tk)]), float(err[_index(report.times, tw)])
    span = float(reference.t[-1] - reference.t[0])

    fig = new_figure(13.0, 8.0)
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.15])
    ax = dict(zip("abc", top.subplots(1, 3), strict=True))
    ax.update(zip("de", bottom.subplots(1, 2, width_ratios=[1.0, 1.9]), strict=True))
    name, vel = component, units.velocity
    lim, dlim = _limit(ref, rec), _limit(diff, diff_w)
    when, when_w = units.when(tk, span), units.when(tw, span)
    im = _field_panel(
        ax["a"], reference, ref, f"(a) reference {name} at {when}", -lim, lim, "RdBu_r", units
    )
    _field_panel(ax["b"], reference, rec, f"(b) reconstructed {name}", -lim, lim, "RdBu_r", units)
    top.colorbar(im, ax=[ax["a"], ax["b"]], shrink=0.8, label=f"{name} ({vel})")
    diff_label = f"{name} difference ({vel})"
    im = _field_panel(
        ax["c"],
        reference,
        diff,
        f"(c) difference (a) \u2212 (b); error at this time {ek:.3g}",
        -dlim,
        dlim,
        "PuOr_r",
        units,
    )
    top.colorbar(im, ax=ax["c"], shrink=0.8, label=diff_label)
    im = _field_panel(
        ax["d"],
        reference,
        diff_w,
        f"(d) difference at the largest error:\n{when_w}, error {ew:.3g}",
        -dlim,
        dlim,
        "PuOr_r",
        units,
    )
    bottom.colorbar(im, ax=ax["d"], shrink=0.8, label=diff_label)
    for key, at in (("a", tk), ("b", tk), ("c", tk), ("d", tw)):
        _draw_plan(ax[key], plan)
        _draw_track(ax[key], track, at, label="sample track" if key == "a" else None)

    e = ax["e"]
    _error_curves(e, {"reconstruction": report}, ["k"], units)
    e.axvline(tk, color="C2", lw=1.2, label=f"time of (a)-(c), {when}")
    e.axvline(tw, color="C3", lw=1.2, ls="-.", label=f"largest error, time of (d), {ew:.3g}")
    e.set_title("(e) relative error over the reference record", fontsize=9)
    units.label_time(e, float(report.times[-1] - report.times[0]))
    e.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    top.suptitle(
        f"overall relative error {report.error:.3g} (model floor {report.floor:.3g}) over the "
        f"reference record, from {report.samples} samples",
        fontsize=10,
    )
    legend_below(bottom, [ax["a"]])
    return save_figure(fig, path)


def _error_curves(ax, reports: Mapping[str, ReconstructionReport], colors, units: Units) -> None:
    """Each report's error over time (solid), the predicted error (dotted) and its sampled
    interval (shaded), and the model floor (dashed): once when the reports share it."""
    first = next(iter(reports.values()))
    shared = all(
        r.floor_over_time.shape == first.floor_over_time.shape
        and np.allclose(r.floor_over_time, first.floor_over_time, rtol=1e-9, atol=0.0)
        for r in reports.values()
    )
    for i, (name, rep) in enumerate(reports.items()):
        c = colors[i % len(colors)]
        ax.semilogy(rep.times, rep.error_over_time, color=c, label=f"{name}: error {rep.error:.3g}")
        if not shared:
            ax.semilogy(
                rep.times,
                rep.floor_over_time,
                "--",
                color=c,
                lw=0.8,
                label=f"{name}: model floor {rep.floor:.3g}",
            )
        if rep.predicted_over_time is not None:
            total = f" {rep.predicted:.3g}" if rep.predicted is not None else ""
            ax.semilogy(
                rep.times,
                rep.predicted_over_time,
                ":",
                color=c,
                lw=0.9,
                label=f"{name}: predicted{total} (model floor, bias and noise)",
            )
        if rep.sample_span is not None and np.all(np.isfinite(rep.sample_span)):
            a, b = rep.sample_span
            ax.axvspan(
                a,
                b,
                color=c,
                alpha=0.15,
                lw=0,
                label=f"{name}: sampled, {units.interval(a, b)}",
            )
    if shared:
        ax.semilogy(
            first.times,
            first.floor_over_time,
            "--",
            color="0.35",
            lw=0.9,
            label=f"model floor {first.floor:.3g} (the best fit of the model)",
        )
    ax.set_ylabel("relative full-field error")
    ax.grid(True, which="both", alpha=0.3)


def error_figure(
    reports: ReconstructionReport | Mapping[str, ReconstructionReport],
    path: str | Path | None = None,
    *,
    units: Units | None = None,
):
    """Relative full-field error over time of one or several reports, each with the error
    predicted from its covariance (dotted) and its sampled interval (shaded), and the model
    floor (dashed; one line when the reports share it). The legend is beside the axes."""
    if isinstance(reports, ReconstructionReport):
        reports = {reports.method: reports}
    units = units or Units()
    fig = new_figure(11.0, 4.0)
    ax = fig.subplots()
    _error_curves(ax, reports, COLORS, units)
    times = np.concatenate([np.asarray(r.times, dtype=float) for r in reports.values()])
    units.label_time(ax, float(times.max() - times.min()) if times.size else 0.0)
    ax.set_title("relative error over the reference record", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    return save_figure(fig, path)


def comparison_figure(
    reference: Snapshots,
    planned: tuple[MovingEstimate, ReconstructionReport, Track],
    flown: tuple[MovingEstimate, ReconstructionReport, Track],
    time: float,
    *,
    offset: tuple[np.ndarray, np.ndarray],
    component: str = "u",
    path: str | Path | None = None,
    plan: Plan | None = None,
    units: Units | None = None,
):
    """Planned path vs flown track (the paper's Fig. 8): (a) both tracks, (d) the track's
    ``offset`` from the plan over time (``(times, metres)``, as
    :func:`dcs_gcs.plan.track_offset` gives it and the console prints it), and for each
    sample set ``(estimate, its report, its track)`` the reconstruction of ``component`` at
    the snapshot nearest ``time`` ((b), (e)) and its difference from the reference ((c),
    (f), one colour scale), titled with the report's overall error. ``plan`` adds its
    waypoints, start, goal and keep-outs, and gives the units."""
    units = units or Units.of(plan.spec.geo if plan is not None else None)
    (est_p, rep_p, trk_p), (est_f, rep_f, trk_f) = planned, flown
    fig = new_figure(13.0, 7.4)
    ax = fig.subplot_mosaic([["a", "b", "c"], ["d", "e", "f"]])
    a = ax["a"]
    _draw_plan(a, plan)
    draw_land(a, reference)
    _draw_track(a, trk_p, None, "C0", "planned path")
    _draw_track(a, trk_f, None, "C3", "flown track")
    a.set_xlim(reference.x[0], reference.x[-1])
    a.set_ylim(reference.y[0], reference.y[-1])
    a.set_aspect("equal")
    units.label_map(a)
    a.set_title("(a) planned path and flown track", fontsize=9)

    t_off, off = (np.asarray(v, dtype=float) for v in offset)
    d = ax["d"]
    d.plot(t_off, off, color="C3")
    units.label_time(d, float(t_off.max() - t_off.min()) if t_off.size else 0.0)
    d.set_ylabel("offset from plan (m)")
    if off.size:
        stats = f"mean {float(off.mean()):.2f} m, max {float(off.max()):.2f} m"
    else:
        stats = "no fix within the plan's time"
    d.set_title(f"(d) offset from the plan: {stats}", fontsize=9)
    d.grid(True, alpha=0.3)

    f = units.speed_factor
    k, ref, _ = _component_maps(reference, est_p, time, component)
    ref = ref * f
    rows = (
        ("b", "c", "planned path", est_p, rep_p, trk_p),
        ("e", "f", "flown track", est_f, rep_f, trk_f),
    )
    recs = {
        key: _component_maps(reference, est, time, component)[2] * f
        for key, _, _, est, _, _ in rows
    }
    lim = _limit(ref)
    dlim = _limit(*(ref - rec for rec in recs.values()))
    when = units.when(float(reference.t[k]), float(reference.t[-1] - reference.t[0]))
    vel = units.velocity
    for rec_key, diff_key, name, _, rep, trk in rows:
        rec = recs[rec_key]
        im = _field_panel(
            ax[rec_key],
            reference,
            rec,
            f"({rec_key}) {name}: reconstructed {component} at {when}",
            -lim,
            lim,
            "RdBu_r",
            units,
        )
        im2 = _field_panel(
            ax[diff_key],
            reference,
            ref - rec,
            f"({diff_key}) {name}: reference \u2212 reconstruction\n"
            f"(overall relative error {rep.error:.3g})",
            -dlim,
            dlim,
            "PuOr_r",
            units,
        )
        fig.colorbar(im, ax=ax[rec_key], shrink=0.8, label=f"{component} ({vel})")
        fig.colorbar(im2, ax=ax[diff_key], shrink=0.8, label=f"{component} difference ({vel})")
        for key in (rec_key, diff_key):
            _draw_plan(ax[key], plan)
            label = "sample track" if key == "b" else None
            _draw_track(ax[key], trk, float(reference.t[k]), label=label)
    legend_below(fig, [a, ax["b"]])
    return save_figure(fig, path)
