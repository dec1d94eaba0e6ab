"""``dcs-gcs modes`` and ``dcs-gcs waypoints``: the POD of a flow and where to sense it."""

from __future__ import annotations

import argparse
import time
from typing import Any

from dcs_gcs.cli.common import (
    add_flow_argument,
    add_flow_options,
    add_json_flag,
    add_keep_out_argument,
    emit,
    flow_argument,
    flow_options,
    flow_summary,
    integer,
    spec_value,
)
from dcs_gcs.errors import DcsError
from dcs_gcs.progress import ProgressBar, ProgressFn, report
from dcs_gcs.spec import LIMITS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "modes",
        help="POD energy spectrum of a flow",
        description="Sample FLOW on its grid, take the POD of the mean-subtracted snapshots "
        "and print the cumulative energy of the modes.",
    )
    add_flow_argument(p)
    add_flow_options(p)
    p.add_argument(
        "--exact", action="store_true", help="exact SVD (slow; default: randomised, 50 modes)"
    )
    add_json_flag(p)
    p.set_defaults(func=cmd_modes)

    w = subparsers.add_parser(
        "waypoints",
        help="choose m sensing waypoints and score their reconstruction error",
        description="Choose M waypoint locations on FLOW's grid and report the full-field "
        "relative reconstruction error (relative to ||X - mean||_F, over all snapshots) next "
        "to the POD floor of the modes used.",
    )
    add_flow_argument(w)
    add_flow_options(w)
    w.add_argument(
        "-m", type=integer(1), default=5, metavar="M", help="number of waypoints (default: 5)"
    )
    w.add_argument(
        "--method",
        default="optimal",
        metavar="METHOD",
        help="optimal (greedy log-det + exchanges), qr (QR pivoting), cs (the paper's L1 "
        "step), random (best of trials) (default: optimal)",
    )
    w.add_argument(
        "--trials",
        type=spec_value("planner", "c1"),
        default=20,
        metavar="N",
        help="trials of cs/random (default: 20)",
    )
    w.add_argument(
        "--seed",
        type=spec_value("planner", "seed"),
        default=0,
        metavar="S",
        help="random seed (default: 0)",
    )
    w.add_argument(
        "--modes",
        type=integer(1, LIMITS["modes"]),
        metavar="R",
        help="POD modes (default: 2M, capped by the modes the POD resolves and by noise)",
    )
    w.add_argument(
        "--noise",
        type=spec_value("planner", "noise"),
        default=0.0,
        metavar="SIGMA",
        help="measurement noise sigma (default: 0)",
    )
    add_keep_out_argument(w, "a rectangle no waypoint may take (default: none)")
    w.add_argument(
        "--figure",
        metavar="OUT.png",
        help="draw the waypoints over the flow at t=0 (default: no figure)",
    )
    add_json_flag(w)
    w.set_defaults(func=cmd_waypoints)


def _snapshots(args: argparse.Namespace, progress: ProgressFn | None):
    from dcs_gcs.flow import load_flow, sample

    report(progress, 0, 3, "loading flow")
    flow = load_flow(flow_argument(args), **flow_options(args))
    report(progress, 1, 3, "sampling")
    return flow, sample(flow)


def cmd_modes(args: argparse.Namespace) -> int:
    from dcs_gcs.analysis import spectrum

    start = time.perf_counter()
    with ProgressBar() as bar:
        flow, snaps = _snapshots(args, bar)
        report(bar, 2, 3, "POD")
        pod_start = time.perf_counter()
        try:
            pod = spectrum(snaps, exact=args.exact)
        except DcsError as exc:
            raise DcsError(f"{flow.source}: {exc}") from None
        report(bar, 3, 3, "done")
    pod_seconds = time.perf_counter() - pod_start
    seconds = time.perf_counter() - start
    n99 = pod.modes_for(0.99)
    data: dict[str, Any] = {
        "flow": flow.source,
        "flow_info": getattr(flow, "info", None),
        "n_locations": snaps.n_locations,
        "n_snapshots": snaps.n_snapshots,
        "method": pod.method,
        "rank": pod.rank,
        "energy": pod.energy_.tolist(),
        "singular_values": pod.singular_values_.tolist(),
        "modes_for_99": n99,
        "seconds": seconds,
        "pod_seconds": pod_seconds,
    }
    lines = [
        f"{flow.source}: {snaps.n_locations} locations, {snaps.n_snapshots} snapshots",
        *flow_summary(flow),
        f"POD ({pod.method}, {pod_seconds:.2f} s of {seconds:.2f} s in all): numerical rank "
        f"{pod.rank}, {n99} mode(s) hold 99 % of the fluctuation energy",
        "mode  singular value  energy      cumulative",
    ]
    previous = 0.0
    for i, (s, e) in enumerate(zip(pod.singular_values_, pod.energy_, strict=True), start=1):
        lines.append(f"{i:4d}  {s:14.6g}  {100 * (e - previous):9.5f} %  {100 * e:9.5f} %")
        previous = e
        if i >= max(10, n99 + 2):
            break
    emit(args, data, "\n".join(lines))
    return 0


def _trials_text(sel: Any) -> str:
    if sel.method == "optimal":
        return f", best of {sel.trials} local optima (greedy start and restarts)"
    if sel.method == "qr":
        return ", guarded by the greedy log-det set"
    return f", best of {sel.trials} trials" if sel.trials > 1 else ""


def certificate_line(sel: Any) -> str:
    """The selection's gap to the convex relaxation's bound, or why there is none."""
    c = sel.certificate
    if c is None:
        return (
            f"certificate: none ({sel.m} locations give {2 * sel.m} rows for {sel.modes} modes: "
            "the relaxation needs 2m >= r)"
        )
    line = (
        f"certificate: log det {c.logdet:.4g}, bound {c.bound:.4g} (convex relaxation), "
        f"gap {c.gap:.3g} nats: D-efficiency >= {c.efficiency:.3g}"
    )
    if c.status != "optimal":  # e.g. optimal_inaccurate: the bound is the solver's best
        line += f" (solver status {c.status}: the bound may be off)"
    return line


def cmd_waypoints(args: argparse.Namespace) -> int:
    from dcs_gcs.analysis import fit_pod
    from dcs_gcs.sensing import WaypointSelector

    start = time.perf_counter()
    keep_out = [list(box) for box in args.keep_out or []]
    selector = WaypointSelector(
        args.m,
        args.method,
        modes=args.modes,
        trials=args.trials,
        noise=args.noise,
        seed=args.seed,
        keep_out=keep_out or None,
    )
    with ProgressBar() as bar:
        flow, snaps = _snapshots(args, bar)
        report(bar, 2, 3, "POD")
        try:
            pod = fit_pod(snaps, args.modes or 2 * args.m)
            sel = selector.fit(snaps, pod=pod, progress=bar).selection_
        except DcsError as exc:  # too few locations or modes in this flow: name it
            named = DcsError(f"{flow.source}: {exc}")
            named.exit_code = exc.exit_code
            raise named from None
    if args.figure:
        from dcs_gcs.viz.axes import Units
        from dcs_gcs.viz.flow import plot_selection

        try:
            plot_selection(snaps, sel, args.figure, keep_out=keep_out, units=Units.of(flow=flow))
        except OSError as exc:
            raise DcsError(
                f"--figure {args.figure}: cannot write ({exc.strerror or exc})"
            ) from None
    data = sel.to_dict()
    data.update(
        flow=flow.source,
        flow_info=getattr(flow, "info", None),
        figure=args.figure,
        total_seconds=time.perf_counter() - start,
    )
    lines = [
        f"{flow.source}: {snaps.n_locations} candidate locations "
        f"({sel.n_candidates} allowed), {snaps.n_snapshots} snapshots",
        *flow_summary(flow),
        f"method {sel.method}, m = {sel.m}, r = {sel.modes} modes, noise sigma {sel.noise:g}"
        + _trials_text(sel),
        f"error {sel.error:.4g}  (POD floor {sel.pod_floor:.4g}, ratio {sel.ratio:.3g})"
        + (f", expected {sel.expected_error:.4g}" if sel.noise > 0 else "")
        + f"; {sel.seconds:.2f} s",
        "  (least squares through the pseudo-inverse truncated at 1e-6 of the largest "
        "singular value)",
        certificate_line(sel),
        "   #  index           x           y",
    ]
    for i, (idx, (x, y)) in enumerate(zip(sel.indices, sel.points, strict=True), start=1):
        lines.append(f"{i:4d}  {idx:5d}  {x:10.6g}  {y:10.6g}")
    if args.figure:
        lines.append(f"figure: {args.figure}")
    emit(args, data, "\n".join(lines))
    return 0
