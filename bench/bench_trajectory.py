"""Trajectory NLP: build vs solve time, 7 orderings for m = 5 with and without E, and the
naive build-per-ordering implementation timed in the same process.

    python bench/bench_trajectory.py

Setting: the default mission (double gyre, start (0.1, 0.1), goal (1.9, 0.9), v_max 0.7,
10 nodes per segment, weights (1, 1000, 1)); the waypoints of the default selection; 7
seeded random orderings. "Parametric" builds one NLP and re-solves it per ordering
(warm-started from the leg estimate; the E problem from the solution without E); "naive"
builds a new NLP for every ordering, as a straightforward implementation would.
"""

from __future__ import annotations

import os
import time

import numpy as np

from dcs_gcs.ordering import LegEstimator, random_orders
from dcs_gcs.planner import build_reference, make_optimizer, select, solve_order
from dcs_gcs.spec import MissionSpec

ORDERS = 7


def main() -> None:
    spec = MissionSpec()
    t0 = time.perf_counter()
    ctx = build_reference(spec)
    waypoints = select(spec, ctx).points
    print(
        f"cores: {os.cpu_count()}; flow, POD, harmonic model, selection: "
        f"{time.perf_counter() - t0:.2f} s"
    )
    t = spec.trajectory
    est = LegEstimator(ctx.flow, t.v_max, t.speed_limit, t.weights)
    points = np.vstack([t.start, waypoints, t.goal])
    orders = random_orders(spec.planner.m, ORDERS, seed=1)
    legs = [est.orders(points, np.array([o]))[1][0] for o in orders]
    no_e = MissionSpec.from_dict(spec.to_dict())
    no_e.trajectory.weights = [t.weights[0], 0.0, t.weights[2]]

    rows = []
    for label, s in (("a2 = 0", no_e), ("with E", spec)):
        opt = make_optimizer(s, ctx, spec.planner.m)
        start = time.perf_counter()
        opt.nlp(False)
        if s.trajectory.weights[1] > 0:
            opt.nlp(True)
        build = time.perf_counter() - start
        solves, js, cpu, iterations = [], [], time.process_time(), 0
        for order, lt in zip(orders, legs, strict=True):
            start = time.perf_counter()
            res = solve_order(opt, s, waypoints, order, lt)
            solves.append(time.perf_counter() - start)
            js.append(res.J)
            iterations += res.iterations
        cpu = time.process_time() - cpu
        # naive: a new NLP per ordering
        start = time.perf_counter()
        naive_js = []
        for order, lt in zip(orders, legs, strict=True):
            fresh = make_optimizer(s, ctx, spec.planner.m)
            naive_js.append(solve_order(fresh, s, waypoints, order, lt).J)
        naive = time.perf_counter() - start
        rows.append((label, build, solves, naive, js, naive_js, cpu, iterations))

    print(
        f"\n{'':8} {'build':>8} {'1st solve':>10} {'next 6':>8} {'7 orders':>9} "
        f"{'naive 7':>8} {'ratio':>6} {'cpu 7':>6} {'iter':>5}"
    )
    for label, build, solves, naive, js, naive_js, cpu, iterations in rows:
        total = sum(solves)
        print(
            f"{label:8} {build:8.2f} {solves[0]:10.2f} {sum(solves[1:]):8.2f} {total:9.2f} "
            f"{naive:8.2f} {naive / total:6.1f} {cpu:6.2f} {iterations:5d}"
        )
        assert np.allclose(js, naive_js, rtol=1e-6), "naive and parametric disagree"
    print("\nseconds; '7 orders' = the 7 solves on the NLP built once (build excluded; with E")
    print("each ordering is solved without E, then with E warm-started); 'naive 7' builds and")
    print("solves a new NLP per ordering; ratio = naive / parametric (same J to 1e-6); 'cpu 7'")
    print("the process CPU time of the 7 orders, 'iter' their IPOPT iterations.")
    for label, *_, js, _, _, _ in rows:
        print(f"{label}: J per ordering {np.round(js, 4).tolist()}")
    first, second = rows[0], rows[1]
    print(
        f"\ntargets on 2 cores: 7 orderings without E {sum(first[2]):.2f} s (< 2 s), "
        f"with E {sum(second[2]):.2f} s (< 15 s)"
    )


if __name__ == "__main__":
    main()
