"""The whole planner: the paper's setting end to end, and the ordering search against the
best of 7 random shuffles on 10 seeded waypoint sets.

    python bench/bench_planner.py [--sets 10]

1. ``plan_mission`` for the paper's setting (m = 5, cs waypoints with c1 = 20, c2 = 7,
   default weights (1, 1000, 1)), flow sampling, POD and harmonic model included: once
   with the paper's shuffles only (missions/paper.toml) and once with the default ordering
   (search + shuffles); then the ``dcs-gcs plan missions/paper.toml`` command itself
   (a new process, figures included).
2. For waypoint sets selected by cs with seeds 0..9: J of the best of the search's
   candidates against J of the best of 7 seeded random shuffles, each ordering optimised
   with E exactly as the planner does. The search should be no worse on >= 9 of 10.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sets", type=int, default=10)
    args = parser.parse_args()
    paper = MissionSpec.load(ROOT / "missions" / "paper.toml")
    print(f"cores: {os.cpu_count()}")

    print("\n1. whole plan, the paper's setting (m = 5, cs, c1 = 20, c2 = 7)")
    searched = MissionSpec.from_dict(paper.to_dict())
    searched.planner.ordering = "search"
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
            [sys.executable, "-c", "import sys; from dcs_gcs.cli import main; sys.exit(main())",
             "plan", str(ROOT / "missions" / "paper.toml"), "-o", out],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        took = time.perf_counter() - start
        status = "ok" if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr}"
        print(f"  {'dcs-gcs plan paper.toml':28} {took:6.2f} s  (new process, 3 figures; {status})")

    print(f"\n2. ordering search vs best of 7 random shuffles, {args.sets} cs waypoint sets")
    ctx = build_reference(searched)
    opt = make_optimizer(searched, ctx, searched.planner.m)
    print(f"  {'set':>3} {'search J':>9} {'shuffle J':>10} {'gain %':>7}  winner order")
    wins = 0
    for seed in range(args.sets):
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
    print(f"  search no worse than the best of 7 shuffles on {wins} of {args.sets} sets")


if __name__ == "__main__":
    main()
