"""``dcs-gcs plan`` and ``dcs-gcs sweep``: Algorithm 1 and the paper's performance sweep.

Both start from a mission spec (a TOML file, or the defaults) and apply the command-line
overrides on top, so ``dcs-gcs plan --flow double-gyre -m 5 -o out`` and
``dcs-gcs plan missions/double_gyre.toml -o out`` are the same mission.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from dcs_gcs.cli.common import (
    FINITE,
    FLOW_HELP,
    add_flow_options,
    add_json_flag,
    add_keep_out_argument,
    emit,
    flow_options,
    flow_summary,
    integer,
    spec_value,
)
from dcs_gcs.errors import DcsError, output_directory
from dcs_gcs.interrupt import signals_interrupt
from dcs_gcs.progress import ProgressBar
from dcs_gcs.spec import METHODS, MissionSpec, names_flow

#: The most waypoint sets per count and worker processes ``sweep`` takes.
SWEEP_SETS = 1000
SWEEP_JOBS = 256


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="select waypoints and optimise the trajectory through them (Algorithm 1)",
        description="Plan a sensing mission: POD, waypoints, orderings, optimal trajectory. "
        "Writes DIR/plan.json and the figures waypoints.png, trajectory.png and "
        "reconstruction.png. Every option left out takes the spec's value (SPEC.toml, or the "
        "built-in defaults shown).",
    )
    _add_spec_arguments(p)
    p.add_argument("-m", type=spec_value("planner", "m"), help=_spec_help("waypoints", "m"))
    p.add_argument(
        "--c2",
        type=spec_value("planner", "c2"),
        help=_spec_help("random orderings tried (the paper's c2; 0: the search's only)", "c2"),
    )
    p.add_argument(
        "--ordering",
        choices=("search", "shuffle"),
        help=_spec_help("ordering strategy", "ordering"),
    )
    p.add_argument(
        "--candidates",
        type=spec_value("planner", "candidates"),
        help=_spec_help("orderings of the search solved by the NLP", "candidates"),
    )
    p.add_argument(
        "--no-figures", action="store_true", help="write plan.json only (default: and figures)"
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    add_json_flag(p)
    p.set_defaults(func=cmd_plan)

    s = subparsers.add_parser(
        "sweep",
        help="the paper's performance evaluation: E, F, D against the waypoint count",
        description="For m in M_MIN..M_MAX: SETS waypoint sets x SHUFFLES random orderings, "
        "mean and 1-sigma of E, F, D. The sets are drawn by the spec's method with seeds "
        "seed, seed + 1, ... (without a spec file or --method: cs, as in the paper; a "
        "deterministic method gives equal sets). The NLPs run on a dask cluster: a local one "
        "of --jobs worker processes, or the scheduler of --scheduler. Finished sets are kept "
        "in DIR/sweep.partial.csv; the same command run again resumes from it. Writes "
        "DIR/sweep.csv, sweep.json and sweep.png.",
    )
    _add_spec_arguments(s, method_default="cs without a spec file")
    m_count = spec_value("planner", "m")
    s.add_argument("--m-min", type=m_count, default=1, help="smallest waypoint count (default: 1)")
    s.add_argument("--m-max", type=m_count, default=10, help="largest waypoint count (default: 10)")
    s.add_argument(
        "--sets",
        type=integer(1, SWEEP_SETS),
        default=10,
        help="waypoint sets per count (default: 10)",
    )
    s.add_argument(
        "--shuffles",
        type=spec_value("planner", "c2"),
        default=7,
        help="random orderings per set (default: 7)",
    )
    s.add_argument(
        "--jobs",
        type=integer(1, SWEEP_JOBS),
        default=os.cpu_count() or 1,
        help="worker processes of the local dask cluster; 1: in this process "
        f"(default: the cores, {os.cpu_count() or 1})",
    )
    s.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="an existing dask scheduler to run on instead of a local cluster "
        "(default: $DASK_SCHEDULER_ADDRESS when set, else a local cluster)",
    )
    s.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    add_json_flag(s)
    s.set_defaults(func=cmd_sweep)


def _spec_help(text: str, key: str, section: str = "planner", default: str | None = None) -> str:
    """``text`` with where an option's default comes from: the spec's key, else the built-in
    default (``default`` where the value is not the field's, e.g. fitted to the flow)."""
    if default is None:
        value = getattr(getattr(MissionSpec(), section), key)
        if isinstance(value, list):
            default = " ".join(f"{v:g}" for v in value)
        elif isinstance(value, bool):
            default = "yes" if value else "no"
        elif isinstance(value, float | int):
            default = f"{value:g}"
        else:
            default = str(value)
    return f"{text} (default: the spec's {section}.{key}, else {default})".replace("%", "%%")


#: What the flow-dependent defaults are (:func:`dcs_gcs.flow.defaults.fit_to_flow`).
FITTED = "fitted to the flow: {analytic} on the analytic flows, {file}"


def _add_spec_arguments(p: argparse.ArgumentParser, method_default: str | None = None) -> None:
    p.add_argument(
        "spec",
        nargs="?",
        metavar="SPEC.toml|FLOW",
        help="a mission spec, or a FLOW to plan on with the defaults (the same as --flow "
        "FLOW) (default: the built-in defaults)",
    )
    p.add_argument(
        "--flow",
        metavar="FLOW",
        help=_spec_help(FLOW_HELP, "source", "flow") + "; it replaces the spec's",
    )
    add_flow_options(p)
    method = _spec_help("waypoint method", "method")
    if method_default:
        method = method.replace(", else optimal)", f", else optimal; {method_default})")
    p.add_argument("--method", choices=METHODS, help=method)
    p.add_argument(
        "--c1",
        type=spec_value("planner", "c1"),
        help=_spec_help("waypoint trials of the randomised methods", "c1"),
    )
    p.add_argument(
        "--seed",
        type=spec_value("planner", "seed"),
        help=_spec_help("seed of trials, orderings and noise", "seed"),
    )
    p.add_argument(
        "--noise",
        type=spec_value("planner", "noise"),
        help=_spec_help("measurement noise sigma (0: 1 % of the RMS speed for E)", "noise"),
    )
    p.add_argument(
        "--period",
        type=spec_value("flow", "period"),
        metavar="P",
        help=_spec_help(
            "the flow's period where known (flow time): the temporal model uses its "
            "harmonics instead of estimating frequencies",
            "period",
            "flow",
            "the flow's own where it has one (the analytic flows'), else estimated",
        ),
    )
    fitted = FITTED.format
    for key, what in (("start", "start g1"), ("goal", "goal g2")):
        p.add_argument(
            f"--{key}",
            type=FINITE,
            nargs=2,
            metavar=("X", "Y"),
            help=_spec_help(
                what,
                key,
                "trajectory",
                fitted(
                    analytic="(0.1, 0.1)" if key == "start" else "(1.9, 0.9)",
                    file="on a flow file a water cell at the middle of the domain's "
                    + ("first" if key == "start" else "last")
                    + " short side",
                ),
            ),
        )
    p.add_argument(
        "--vmax",
        type=spec_value("trajectory", "v_max"),
        help=_spec_help(
            "speed limit v_max",
            "v_max",
            "trajectory",
            fitted(analytic="0.7", file="2 m/s on a flow in metres"),
        ),
    )
    p.add_argument(
        "--speed-limit",
        choices=("relative", "ground"),
        help=_spec_help(
            "what v_max bounds: the speed through the water or over ground",
            "speed_limit",
            "trajectory",
        ),
    )
    p.add_argument(
        "--a-max",
        type=spec_value("trajectory", "a_max"),
        help=_spec_help(
            "acceleration limit over ground a_max",
            "a_max",
            "trajectory",
            fitted(analytic="2", file="0.5 m/s^2 on a flow in metres"),
        ),
    )
    p.add_argument(
        "--rest-at-ends",
        action=argparse.BooleanOptionalAction,
        help=_spec_help(
            "start and end at rest (--no-rest-at-ends: free end velocities)",
            "rest_at_ends",
            "trajectory",
        ),
    )
    p.add_argument(
        "--weights",
        type=FINITE,
        nargs=3,
        metavar=("A1", "A2", "A3"),
        help=_spec_help("J = A1 D + A2 E + A3 F", "weights", "trajectory"),
    )
    p.add_argument(
        "--t0",
        type=spec_value("trajectory", "t0"),
        help=_spec_help("start time in the flow", "t0", "trajectory"),
    )
    p.add_argument(
        "--nodes",
        type=spec_value("trajectory", "nodes"),
        help=_spec_help("node intervals per segment", "nodes", "trajectory"),
    )
    p.add_argument(
        "--max-seconds-per-order",
        type=spec_value("planner", "max_seconds_per_order"),
        metavar="S",
        help=_spec_help(
            "skip an ordering whose solves take longer (0: no cap)", "max_seconds_per_order"
        ),
    )
    p.add_argument(
        "--max-iterations",
        type=spec_value("planner", "max_iterations"),
        metavar="N",
        help=_spec_help(
            "skip an ordering whose solves take more IPOPT iterations (0: no cap)",
            "max_iterations",
        ),
    )
    add_keep_out_argument(
        p, "a keep-out rectangle, added to the spec's planner.keep_out (default: the spec's only)"
    )
    p.add_argument(
        "--keep-out-margin",
        type=spec_value("planner", "keep_out_margin"),
        metavar="M",
        help=_spec_help(
            "metres the path keeps from keep-out boxes and land",
            "keep_out_margin",
            default="2 x mission.acceptance_radius",
        ),
    )


def build_spec(args: argparse.Namespace):
    """The spec file (or the defaults, or a FLOW's defaults) with the command-line
    overrides applied."""
    spec = MissionSpec.for_source(args.spec) if args.spec else MissionSpec()
    where = args.spec or "command line"
    if args.spec and args.flow and spec.flow.source == args.spec:
        raise DcsError(f"FLOW given twice ({args.spec!r} and --flow {args.flow!r}): give it once")
    p, t = spec.planner, spec.trajectory
    overrides = [
        (spec.flow, "source", args.flow),
        (p, "m", getattr(args, "m", None)),
        (p, "method", args.method),
        (p, "c1", args.c1),
        (p, "c2", getattr(args, "c2", None)),
        (p, "ordering", getattr(args, "ordering", None)),
        (p, "candidates", getattr(args, "candidates", None)),
        (p, "seed", args.seed),
        (p, "noise", args.noise),
        (p, "max_seconds_per_order", args.max_seconds_per_order),
        (p, "max_iterations", args.max_iterations),
        (p, "keep_out_margin", args.keep_out_margin),
        (spec.flow, "period", getattr(args, "period", None)),
        (t, "v_max", args.vmax),
        (t, "speed_limit", args.speed_limit),
        (t, "a_max", args.a_max),
        (t, "rest_at_ends", args.rest_at_ends),
        (t, "t0", args.t0),
        (t, "nodes", args.nodes),
        (t, "start", args.start),
        (t, "goal", args.goal),
        (t, "weights", args.weights),
    ]
    for section, key, value in overrides:
        if value is not None:
            setattr(section, key, list(value) if isinstance(value, list) else value)
    if args.keep_out:
        p.keep_out = [*p.keep_out, *(list(b) for b in args.keep_out)]
    for key, value in flow_options(args).items():
        setattr(spec.flow, key, list(value) if isinstance(value, tuple) else value)
    spec.validate(where)
    return spec


def cmd_plan(args: argparse.Namespace) -> int:
    import time

    from dcs_gcs.analysis import plan_figures, reference_flow
    from dcs_gcs.flow.defaults import fit_to_flow
    from dcs_gcs.planner import build_reference, plan_mission

    started = time.perf_counter()
    spec = build_spec(args)
    with output_directory(args.output) as out:
        with signals_interrupt(), ProgressBar(lines=True) as bar:
            flow = reference_flow(spec)
            notes = fit_to_flow(spec, flow)  # said below; the plan's spec keeps them
            ctx = build_reference(spec, flow)
            plan = plan_mission(spec, progress=bar, context=ctx)
        plan.seconds = time.perf_counter() - started  # the whole plan, flow and POD included
        plan_path = out / "plan.json"
        plan.save(plan_path)
        figures: list[str] = []
        recon: dict[str, Any] | None = None
        if not args.no_figures:
            figures, recon = plan_figures(plan, ctx, out)
    c = plan.costs
    data = {
        "plan": str(plan_path),
        "waypoints": plan.waypoints.tolist(),
        "order": plan.order,
        "duration": c.D,
        "energy": c.F,
        "error": c.E,
        "J": c.J,
        "max_acceleration": plan.solver.get("max_acceleration"),
        "min_clearance": plan.solver.get("min_clearance"),
        "keep_out_margin": plan.solver.get("keep_out_margin"),
        "orderings_tried": [
            {
                k: getattr(o, k)
                for k in ("order", "source", "D", "E", "F", "J", "success", "skipped")
            }
            for o in plan.orderings
        ],
        "ordering": plan.solver.get("ordering"),
        "selection": {k: plan.selection.get(k) for k in ("method", "error", "pod_floor")},
        "temporal_model": plan.selection.get("temporal_model"),
        "expected_error": plan.selection.get("expected_error"),
        "warnings": plan.warnings,
        "reconstruction": recon,
        "figures": figures,
        "seconds": time.perf_counter() - started,
    }
    data["flow_info"] = getattr(ctx.flow, "info", None)
    data["defaults"] = notes
    summary = plan.solver.get("ordering", {})
    lines = [
        *([f"{ctx.flow.source}:", *flow_summary(ctx.flow)] if flow_summary(ctx.flow) else []),
        *(f"default {note}" for note in notes),
        f"{spec.planner.m} waypoints ({plan.selection.get('method')}) in visiting order "
        f"(the {summary.get('winner')}'s):",
        "   #  sel        x        y",
        *(
            f"  {k:2d}  {i + 1:3d}  {x:7.4f}  {y:7.4f}"
            for k, (i, (x, y)) in enumerate(
                zip(plan.order, plan.ordered_waypoints, strict=True), start=1
            )
        ),
        f"D = {c.text('D', '.4f')}  F = {c.text('F', '.4f')}  E = {c.text('E')}  "
        f"J = {c.text('J', '.4f')}",
    ]
    if plan.solver.get("min_clearance") is not None:
        lines.append(
            f"keep-out clearance {plan.solver['min_clearance']:.2f} m (margin "
            f"{plan.solver['keep_out_margin']:g} m, planner.keep_out_margin)"
        )
    lines += ordering_table(plan)
    model = plan.selection.get("temporal_model") or {}
    if model.get("description"):
        lines.append(model["description"])
    lines += expected_error_lines(plan.selection.get("expected_error"))
    if summary.get("search_gain") is not None:
        lines.append(
            f"search J {summary['best_search_J']:.4f} vs best shuffle "
            f"{summary['best_shuffle_J']:.4f} ({summary['search_gain_percent']:.1f} % better)"
        )
    if recon is not None:
        lines.append(
            f"reconstruction from the path (noise sigma {recon['noise']:.3g}): {recon['text']}"
        )
    warnings = list(plan.warnings)
    if recon is not None:
        warnings += [w for w in recon["warnings"] if w not in warnings]
    lines += [f"warning: {w['message']}" for w in warnings]
    lines.append(f"wrote {plan_path}" + (f" and {len(figures)} figures" if figures else ""))
    lines.append(f"{data['seconds']:.1f} s")
    emit(args, data, "\n".join(lines))
    return 0


def ordering_table(plan) -> list[str]:
    """The orderings tried, one line each: source, order (in the waypoints' visiting
    numbers: the chosen one is 1-2-...), J, IPOPT iterations, seconds, and whether it won,
    failed or was skipped (and why)."""
    rows = [f"{'#':>3} {'source':8} {'order':<16} {'J':>9} {'iter':>5} {'s':>6}  outcome"]
    won = False
    for i, o in enumerate(plan.orderings):
        if o.skipped:
            outcome = f"skipped: {o.skipped}"
        elif not o.success:
            outcome = "failed"
        elif not won and list(o.order) == list(plan.order):
            outcome, won = "chosen", True
        else:
            outcome = ""
        order = plan.order_text(o.order)
        j = f"{o.J:9.4f}" if o.success else f"{'-':>9}"
        rows.append(
            f"{i + 1:>3} {o.source:8} {order:<16} {j} {o.iterations:>5} {o.seconds:6.2f}  "
            f"{outcome}".rstrip()
        )
    return rows


def expected_error_lines(parts: dict[str, Any] | None) -> list[str]:
    """E stated over the record and the sampled window, floor and estimation parts."""
    if not parts:
        return []
    out = []
    for key, name in (("record", "reference record"), ("window", "sampled window")):
        part = parts.get(key)
        if part:
            a, b = part["span"]
            out.append(
                f"expected error over the {name} [{a:.4g}, {b:.4g}]: {part['total']:.3g} "
                f"(model floor {part['floor']:.3g}, estimation {part['estimation']:.3g})"
            )
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    spec = build_spec(args)
    if args.method is None and (not args.spec or names_flow(args.spec)):
        spec.planner.method = "cs"  # the paper's evaluation draws its sets by cs
    if args.m_min > args.m_max:
        raise DcsError(f"need --m-min <= --m-max, got {args.m_min} and {args.m_max}")
    with output_directory(args.output) as out:
        return _sweep(args, spec, out)


def _sweep(args: argparse.Namespace, spec: Any, out: Path) -> int:
    from dcs_gcs.sweep import PARTIAL_CSV, run_sweep

    try:
        with signals_interrupt(), ProgressBar(lines=True) as bar:
            result = run_sweep(
                spec,
                range(args.m_min, args.m_max + 1),
                sets=args.sets,
                shuffles=args.shuffles,
                jobs=args.jobs,
                progress=bar,
                scheduler=args.scheduler,
                directory=out,
            )
    except KeyboardInterrupt:
        partial = out / PARTIAL_CSV
        if partial.exists():
            print(
                f"finished sets kept in {partial}; run the same command to resume", file=sys.stderr
            )
        raise
    paths = result.save(out)
    data = {
        "summary": result.summary,
        "seconds": result.seconds,
        "files": {k: str(v) for k, v in paths.items()},
        "config": result.config,
        "resumed_tasks": result.resumed,
    }
    lines = [f"{'m':>3} {'n':>4} {'E':>22} {'F':>18} {'D':>18}"]
    for row in result.summary:
        cells = []
        for key in ("E", "F", "D"):
            mean, std = row[f"{key}_mean"], row[f"{key}_std"]
            cells.append("-" if mean is None else f"{mean:.4g} +- {std:.2g}")
        lines.append(f"{row['m']:>3} {row['n']:>4} {cells[0]:>22} {cells[1]:>18} {cells[2]:>18}")
    failed = sum(row["failed"] for row in result.summary)
    if failed:
        lines.append(f"{failed} trajectories failed: see the reason column of {paths['csv']}")
    lines.append(f"wrote {', '.join(str(p) for p in paths.values())}")
    c = result.config
    where = "in this process" if "scheduler" not in c else f"on {c['workers']} dask worker(s)"
    if c.get("scheduler", "local") != "local":
        where += f" of {c['scheduler']}"
    resumed = f", {result.resumed} set(s) resumed from {PARTIAL_CSV}" if result.resumed else ""
    lines.append(f"{result.seconds:.1f} s wall time {where}{resumed}")
    emit(args, data, "\n".join(lines))
    return 0
