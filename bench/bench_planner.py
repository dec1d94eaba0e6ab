"""The whole planner: the paper's setting end to end, the ordering search against the best
of 7 random shuffles on 10 seeded waypoint sets, gridded flows against the analytic double
gyre, and how fast an interrupt ends a plan.

    python bench/bench_planner.py [--sets 10] [--parts 1,2,3,4]

1. ``plan_mission`` for the paper's setting (m = 5, cs waypoints with c1 = 20, c2 = 7,
   default weights (1, 1000, 1)), flow sampling, POD and harmonic model included: once
   with the paper's shuffles only (missions/paper.toml) and once with the default ordering
   (search + shuffles); then the ``dcs-gcs plan missions/paper.toml`` command itself
   (a new process, figures included).
2. For waypoint sets selected by cs with seeds 0..9: J of the best of the search's
   candidates against J of the best of 7 seeded random shuffles, each ordering optimised
   with E exactly as the planner does. The search should be no worse on >= 9 of 10.
3. The default plan (m = 5, optimal waypoints, c2 = 7 + 3 searched, E) on the analytic
   double gyre and on gridded copies of it (40 x 30 x 801 and 100 x 100 x 500 snapshots
   over t in [0, 20]), sampling, POD and harmonic model included: wall time, the ratio to
   the double gyre's (targets: 2x and 3x), the longest ordering (target: 20 s), J.
4. ``dcs-gcs plan`` (the default mission) interrupted by SIGINT and by SIGTERM while IPOPT
   solves its second ordering: seconds from the signal to the exit (target: 2 s, code 130).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.planner import (
    build_reference,
    candidate_orders,
    make_optimizer,
    plan_mission,
    select,
    solve_order,
)
from dcs_gcs.spec import MissionSpec

ROOT = Path(__file__).resolve().parents[1]
RUN = "import sys; from dcs_gcs.cli import main; sys.exit(main())"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sets", type=int, default=10)
    parser.add_argument("--parts", default="1,2,3,4", help="which parts to run (1,2,3,4)")
    args = parser.parse_args()
    parts = {int(p) for p in args.parts.split(",")}
    print(f"cores: {os.cpu_count()}")
    if 1 in parts or 2 in parts:
        paper_setting(args.sets, parts)
    if 3 in parts:
        gridded_flows()
    if 4 in parts:
        interrupts()


def paper_setting(sets: int, parts: set[int]) -> None:
    paper = MissionSpec.load(ROOT / "missions" / "paper.toml")
    searched = MissionSpec.from_dict(paper.to_dict())
    searched.planner.ordering = "search"
    if 1 in parts:
        whole_plan(paper, searched)
    if 2 in parts:
        search_against_shuffles(searched, sets)


def whole_plan(paper: MissionSpec, searched: MissionSpec) -> None:
    print("\n1. whole plan, the paper's setting (m = 5, cs, c1 = 20, c2 = 7)")
    for label, spec in (("shuffles only (paper.toml)", paper), ("search + shuffles", searched)):
        start = time.perf_counter()
        plan = plan_mission(spec)
        took = time.perf_counter() - start
        print(
            f"  {label:28} {took:6.2f} s  J = {plan.costs['J']:.4f}  D = {plan.costs['D']:.3f}"
            f"  F = {plan.costs['F']:.3f}  E = {plan.costs['E']:.3g}  "
            f"({len(plan.orderings)} orderings, winner {plan.solver['ordering']['winner']})"
        )
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", RUN, "plan", str(ROOT / "missions" / "paper.toml"), "-o", out],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        took = time.perf_counter() - start
        status = "ok" if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr}"
        print(f"  {'dcs-gcs plan paper.toml':28} {took:6.2f} s  (new process, 3 figures; {status})")


def search_against_shuffles(searched: MissionSpec, sets: int) -> None:
    print(f"\n2. ordering search vs best of 7 random shuffles, {sets} cs waypoint sets")
    ctx = build_reference(searched)
    opt = make_optimizer(searched, ctx, searched.planner.m)
    print(f"  {'set':>3} {'search J':>9} {'shuffle J':>10} {'gain %':>7}  winner order")
    wins = 0
    for seed in range(sets):
        waypoints = select(searched, ctx, seed=seed).points
        best = {"search": (float("inf"), None), "shuffle": (float("inf"), None)}
        solved = {}
        for order, source, legs in candidate_orders(searched, ctx.flow, waypoints, seed):
            if tuple(order) not in solved:
                solved[tuple(order)] = solve_order(opt, searched, waypoints, order, legs)
            res = solved[tuple(order)]
            if res.success and best[source][0] > res.J:
                best[source] = (res.J, order)
        (js, order), (jr, _) = best["search"], best["shuffle"]
        wins += js <= jr + 1e-9
        print(f"  {seed:3d} {js:9.4f} {jr:10.4f} {100 * (jr - js) / jr:7.1f}  {order}")
    print(f"  search no worse than the best of 7 shuffles on {wins} of {sets} sets")


def gridded_copy(nx: int, ny: int, nt: int) -> GriddedFlow:
    """The double gyre sampled on an ``nx`` x ``ny`` grid, ``nt`` snapshots over [0, 20]."""
    gyre = DoubleGyre()
    x, y, t = np.linspace(0, 2, nx), np.linspace(0, 1, ny), np.linspace(0, 20, nt)
    u, v = gyre.velocity(x[None, None, :], y[None, :, None], t[:, None, None])
    return GriddedFlow(x, y, t, u, v, period=gyre.period, source=f"{nx} x {ny} x {nt}")


def gridded_flows(repeats: int = 2) -> None:
    print("\n3. the default plan (m = 5, c2 = 7 + search, E) on gridded copies of the gyre")
    spec = MissionSpec()
    flows = {
        "double gyre (analytic)": (None, None),
        "40 x 30 x 801 gridded": (gridded_copy(40, 30, 801), 2.0),
        "100 x 100 x 500 gridded": (gridded_copy(100, 100, 500), 3.0),
    }
    best: dict[str, tuple[float, float, float, Any]] = {}
    for _ in range(repeats):  # interleaved, so that a change of load hits every flow
        for label, (flow, _) in flows.items():
            if flow is not None:
                flow.__dict__.pop("spline", None)  # fitted again, as in a new process
            wall, cpu = time.perf_counter(), time.process_time()
            plan = plan_mission(spec, context=build_reference(spec, flow))
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            longest = max(o.seconds for o in plan.orderings)
            if label not in best or wall < best[label][0]:
                best[label] = (wall, cpu, longest, plan)
    base_wall, base_cpu = best["double gyre (analytic)"][:2]
    print(
        f"  {'flow':24} {'wall s':>7} {'ratio':>6} {'cpu s':>6} {'ratio':>6} {'target':>6} "
        f"{'longest':>8}  J"
    )
    for label, (wall, cpu, longest, plan) in best.items():
        target = flows[label][1]
        goal = f"{target:.0f}x" if target else "-"
        print(
            f"  {label:24} {wall:7.2f} {wall / base_wall:6.2f} {cpu:6.2f} {cpu / base_cpu:6.2f} "
            f"{goal:>6} {longest:7.2f}s  {plan.costs['J']:.4f} ({len(plan.orderings)} "
            f"orderings, {plan.solver['skipped']} skipped, "
            f"{sum(o.iterations for o in plan.orderings)} IPOPT iterations)"
        )
    print(f"  (best wall time of {repeats} interleaved runs, its process CPU time; the whole")
    print("  plan_mission: sampling, POD, harmonic model, waypoints, orderings, the spline fit;")
    print("  the grids differ, so the waypoints and J differ; targets: the ratio, longest 20 s)")


def interrupts(trials: int = 3) -> None:
    print("\n4. dcs-gcs plan interrupted while IPOPT solves ordering 2: signal -> exit")
    for sig in (signal.SIGINT, signal.SIGTERM):
        delays, codes = [], []
        for _ in range(trials):
            with tempfile.TemporaryDirectory() as out:
                proc = subprocess.Popen(
                    [sys.executable, "-c", RUN, "plan", "-o", out, "--no-figures"],
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                )  # fmt: skip
                for line in proc.stderr:
                    if "] search 2/" in line:
                        break
                start = time.perf_counter()
                proc.send_signal(sig)
                codes.append(proc.wait(timeout=60))
                delays.append(time.perf_counter() - start)
        print(
            f"  {sig.name}: exit codes {codes}, seconds to exit median "
            f"{np.median(delays):.2f} (max {max(delays):.2f}; target 2 s)"
        )


if __name__ == "__main__":
    main()
