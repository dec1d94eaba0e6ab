"""Keep-out margin and routed start on ``missions/keep_out.toml``: the orderings' NLPs with
the path allowed to touch the boxes from a straight start (as before), with the margin from a
straight start, and with the margin from the start routed round the boxes (now), timed in
the same process.

    python bench/bench_keep_out.py

Setting: the mission's flow, waypoints (selected beyond the margin) and candidate orderings
(the search's 3 and 4 shuffles), each solved without then with E under the spec's caps
(60 s, 1500 IPOPT iterations per ordering). Reported per variant: orderings solved, the best
J, IPOPT iterations, CPU seconds of the solves (NLP builds excluded), and the smallest
distance in metres from the best path to a box, sampled at 20 000 points.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from dcs_gcs.errors import InfeasibleError
from dcs_gcs.planner import (
    build_reference,
    candidate_orders,
    make_optimizer,
    order_budget,
    select,
    solve_order,
)
from dcs_gcs.spec import MissionSpec
from dcs_gcs.trajectory import SolveLimitReached, clearance
from dcs_gcs.trajectory.routing import Router

MISSION = Path(__file__).resolve().parents[1] / "missions" / "keep_out.toml"


def main() -> None:
    spec = MissionSpec.load(MISSION)
    t0 = time.perf_counter()
    ctx = build_reference(spec)
    waypoints = select(spec, ctx).points
    candidates = candidate_orders(spec, ctx.flow, waypoints, spec.planner.seed)
    margin = spec.keep_out_margin()
    print(
        f"cores: {os.cpu_count()}; flow, POD, model, selection, orderings: "
        f"{time.perf_counter() - t0:.2f} s; {len(candidates)} orderings, margin {margin:g} m"
    )
    boxes = np.asarray(spec.planner.keep_out, dtype=float)
    scale = spec.geo.length_scale
    rows = []
    for label, metres, routed in (
        ("touch, straight", 0.0, False),
        ("margin, straight", margin, False),
        ("margin, routed", margin, True),
    ):
        s = MissionSpec.from_dict(spec.to_dict())
        s.planner.keep_out_margin = metres
        opt = make_optimizer(s, ctx, s.planner.m)
        if not routed:
            opt.router = Router(np.zeros((0, 4)), ctx.flow.bounds, 0.0)
        opt.nlp(False)  # both built before the clock starts
        opt.nlp(True)
        ok, best, iterations, cpu = 0, None, 0, time.process_time()
        for order, _, legs in candidates:
            budget = order_budget(s)
            try:
                res = solve_order(opt, s, waypoints, order, legs, budget)
            except (InfeasibleError, SolveLimitReached):
                iterations += budget.used
                continue
            iterations += res.iterations
            if res.success:
                ok += 1
                best = res if best is None or res.J < best.J else best
        cpu = time.process_time() - cpu
        near = None
        if best is not None:
            traj = best.trajectory
            pos, _ = traj.at(np.linspace(traj.t[0], traj.t[-1], 20_000))
            near = float(clearance(pos, boxes).min() * scale)
        rows.append((label, ok, best, iterations, cpu, near))

    print(f"\n{'':17} {'solved':>6} {'best J':>8} {'iter':>6} {'cpu s':>7} {'to box m':>9}")
    for label, ok, best, iterations, cpu, near in rows:
        j = f"{best.J:8.3f}" if best is not None else f"{'-':>8}"
        d = f"{near:9.2f}" if near is not None else f"{'-':>9}"
        print(f"{label:17} {ok:3d}/{len(candidates):<2} {j} {iterations:6d} {cpu:7.1f} {d}")
    before, now = rows[0][4], rows[-1][4]
    print(f"\nCPU seconds now / before: {now / before:.2f}")


if __name__ == "__main__":
    main()
