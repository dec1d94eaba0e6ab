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
    FLOW_HELP,
    add_flow_options,
    add_json_flag,
    emit,
    flow_options,
    flow_summary,
)
from dcs_gcs.errors import DcsError, make_directory
from dcs_gcs.progress import ProgressBar
from dcs_gcs.spec import METHODS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="select waypoints and optimise the trajectory through them (Algorithm 1)",
        description="Plan a sensing mission: POD, waypoints, orderings, optimal trajectory. "
        "Writes DIR/plan.json and the figures waypoints.png, trajectory.png and "
        "reconstruction.png.",
    )
    _add_spec_arguments(p)
    p.add_argument("-m", type=int, help="number of waypoints")
    p.add_argument("--c2", type=int, help="random orderings tried (the paper's c2)")
    p.add_argument("--ordering", choices=("search", "shuffle"), help="ordering strategy")
    p.add_argument("--candidates", type=int, help="orderings of the search solved by the NLP")
    p.add_argument("--no-figures", action="store_true", help="write plan.json only")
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
    _add_spec_arguments(s)
    s.add_argument("--m-min", type=int, default=1, help="smallest waypoint count (1)")
    s.add_argument("--m-max", type=int, default=10, help="largest waypoint count (10)")
    s.add_argument("--sets", type=int, default=10, help="waypoint sets per count (10)")
    s.add_argument("--shuffles", type=int, default=7, help="random orderings per set (7)")
    s.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes of the local dask cluster (all cores); 1: in this process",
    )
    s.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="an existing dask scheduler to run on instead of a local cluster "
        "(default: $DASK_SCHEDULER_ADDRESS when set)",
    )
    s.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    add_json_flag(s)
    s.set_defaults(func=cmd_sweep)


def _add_spec_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="mission spec (default: defaults)")
    p.add_argument("--flow", metavar="FLOW", help=FLOW_HELP)
    add_flow_options(p)
    p.add_argument("--method", choices=METHODS, help="waypoint method")
    p.add_argument("--c1", type=int, help="waypoint trials of the randomised methods")
    p.add_argument("--seed", type=int, help="seed of trials, orderings and noise")
    p.add_argument("--noise", type=float, help="measurement noise sigma (0: 1 %% for E)")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="start g1")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal g2")
    p.add_argument("--vmax", type=float, help="speed limit v_max")
    p.add_argument("--speed-limit", choices=("relative", "ground"), help="what v_max bounds")
    p.add_argument("--a-max", type=float, help="acceleration limit over ground a_max")
    p.add_argument(
        "--rest-at-ends",
        action=argparse.BooleanOptionalAction,
        help="start and end at rest (--no-rest-at-ends: free end velocities)",
    )
    p.add_argument("--weights", type=float, nargs=3, metavar=("A1", "A2", "A3"), help="J weights")
    p.add_argument("--t0", type=float, help="start time in the flow")
    p.add_argument("--nodes", type=int, help="node intervals per segment")
    p.add_argument(
        "--keep-out",
        type=float,
        nargs=4,
        action="append",
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="a keep-out rectangle (repeatable; adds to the spec's)",
    )


def build_spec(args: argparse.Namespace):
    """The spec file (or the defaults) with the command-line overrides applied."""
    from dcs_gcs.flow import BUILTIN_FLOWS
    from dcs_gcs.spec import MissionSpec

    spec = MissionSpec.load(args.spec) if args.spec else MissionSpec()
    where = args.spec or "command line"
    if args.spec and spec.flow.source not in BUILTIN_FLOWS:
        source = Path(spec.flow.source)
        beside = Path(args.spec).parent / source
        if not source.is_absolute() and not source.exists() and beside.exists():
            spec.flow.source = str(beside)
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
    out = make_directory(args.output)
    with ProgressBar() as bar:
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
        "orderings_tried": [
            {k: getattr(o, k) for k in ("order", "source", "D", "E", "F", "J", "success")}
            for o in plan.orderings
        ],
        "ordering": plan.solver.get("ordering"),
        "selection": {k: plan.selection.get(k) for k in ("method", "error", "pod_floor")},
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
    if summary.get("search_gain") is not None:
        lines.append(
            f"search J {summary['best_search_J']:.4f} vs best shuffle "
            f"{summary['best_shuffle_J']:.4f} ({summary['search_gain_percent']:.1f} % better)"
        )
    if recon is not None:
        lines.append(
            f"reconstruction from the path (noise sigma {recon['noise']:.3g}): error "
            f"{recon['error']:.3g}, "
            f"model floor {recon['floor']:.3g}"
        )
    lines.append(f"wrote {plan_path}" + (f" and {len(figures)} figures" if figures else ""))
    lines.append(f"{data['seconds']:.1f} s")
    emit(args, data, "\n".join(lines))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from dcs_gcs.sweep import PARTIAL_CSV, run_sweep

    spec = build_spec(args)
    if args.method is None and not args.spec:
        spec.planner.method = "cs"  # the paper's evaluation draws its sets by cs
    if not 1 <= args.m_min <= args.m_max:
        raise DcsError(f"need 1 <= --m-min <= --m-max, got {args.m_min} and {args.m_max}")
    for name in ("sets", "shuffles", "jobs"):
        if getattr(args, name) < 1:
            raise DcsError(f"--{name} must be >= 1, got {getattr(args, name)}")
    out = make_directory(args.output)
    try:
        with ProgressBar() as bar:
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
