"""Benchmark: the sweep on a dask LocalCluster against the ProcessPoolExecutor it replaced.

Run: ``python bench/bench_sweep.py [--spec missions/paper.toml] [--m-max 10] [--sets 2]
[--shuffles 7] [--jobs 2] [--rounds 1] [--no-plan]``.

1. The sweep (m = 1..M_MAX, SETS sets x SHUFFLES shuffles) run ``rounds`` times each way,
   alternating, in this process: the former path (a ``ProcessPoolExecutor`` of JOBS spawned
   processes with one BLAS thread, the tasks in (m, set) order, as before issue 18) and
   ``run_sweep(jobs=JOBS)`` (a LocalCluster of JOBS single-threaded workers started and
   stopped inside the timed call, the largest sets first). Prints the wall times, their
   ratio (target: dask within 10 % of the pool) and whether the rows are the same (costs to
   1e-6 relative). The paper's full sweep is ``--sets 10``.
2. The orderings of one plan (the spec's m, c2 shuffles): solved one after the other in this
   process (the planner today) against the same orderings on a fresh 2-worker LocalCluster
   (its start, and each worker's flow, POD and NLP build, included): whether dask pays for
   the orderings of a single plan.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import replace

import numpy as np

from dcs_gcs.planner import build_reference, candidate_orders, make_optimizer, select, solve_order
from dcs_gcs.planner_process import THREAD_VARS, single_threaded_children
from dcs_gcs.spec import MissionSpec
from dcs_gcs.sweep import _context, _task, run_sweep, solve_set


def pool_sweep(spec: MissionSpec, counts, sets: int, shuffles: int, jobs: int) -> list[dict]:
    """The sweep as it ran before issue 18: a process pool, tasks in (m, set) order."""
    tasks = [_task(spec, m, s, shuffles) for m in counts for s in range(sets)]
    rows: list[dict] = []
    ctx = multiprocessing.get_context("spawn")
    with single_threaded_children(), ProcessPoolExecutor(jobs, ctx) as pool:
        pending = {pool.submit(solve_set, spec, task) for task in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                rows += future.result()
    return sorted(rows, key=lambda r: (r["m"], r["set"], r["shuffle"]))


def same_rows(a: list[dict], b: list[dict]) -> bool:
    if [(r["m"], r["set"], r["order"]) for r in a] != [(r["m"], r["set"], r["order"]) for r in b]:
        return False
    return all(
        np.isclose(x[k], y[k], rtol=1e-6, atol=1e-9, equal_nan=True)
        for x, y in zip(a, b, strict=True)
        for k in ("D", "E", "F", "J")
    )


def sweep(spec: MissionSpec, args: argparse.Namespace) -> None:
    counts = range(1, args.m_max + 1)
    print(
        f"1. sweep m = 1..{args.m_max}, {args.sets} sets x {args.shuffles} shuffles, "
        f"{args.jobs} workers, {args.rounds} round(s) each, alternating"
    )
    times: dict[str, list[float]] = {"pool": [], "dask": []}
    results: dict[str, list[dict]] = {}
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        results["pool"] = pool_sweep(spec, counts, args.sets, args.shuffles, args.jobs)
        times["pool"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        out = run_sweep(spec, counts, sets=args.sets, shuffles=args.shuffles, jobs=args.jobs)
        times["dask"].append(time.perf_counter() - t0)
        results["dask"] = out.rows
        pool, dask_ = times["pool"][-1], times["dask"][-1]
        print(f"   round: pool {pool:.1f} s, dask {dask_:.1f} s, ratio {dask_ / pool:.3f}")
    pool, dask_ = sum(times["pool"]), sum(times["dask"])
    n = len(results["dask"])
    print(
        f"ProcessPoolExecutor {pool:.1f} s, dask LocalCluster {dask_:.1f} s over the rounds: "
        f"ratio {dask_ / pool:.3f} (target <= 1.10); {n} trajectories, same rows: "
        f"{same_rows(results['pool'], results['dask'])}"
    )


def solve_candidate(spec: MissionSpec, waypoints: np.ndarray, order, leg_times) -> float:
    """One ordering of a plan, on a worker (its flow, POD and NLP built once per process)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        ctx, optimizers = _context(spec)
        m = spec.planner.m
        if m not in optimizers:
            optimizers[m] = make_optimizer(spec, ctx, m)
        return solve_order(optimizers[m], spec, waypoints, list(order), leg_times).J


def plan_orderings(spec: MissionSpec) -> None:
    from dask.distributed import Client, LocalCluster

    spec = replace(spec, planner=replace(spec.planner, ordering="shuffle"))
    ctx = build_reference(spec)
    waypoints = select(spec, ctx).points
    candidates = candidate_orders(spec, ctx.flow, waypoints, spec.planner.seed)
    print(f"\n2. the {len(candidates)} orderings of one plan (m = {spec.planner.m})")
    t0 = time.perf_counter()
    optimizer = make_optimizer(spec, ctx, spec.planner.m)
    serial = [solve_order(optimizer, spec, waypoints, o, lt).J for o, _, lt in candidates]
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=":0",
        silence_logs=logging.ERROR, env=dict.fromkeys(THREAD_VARS, "1"),
    )  # fmt: skip
    with cluster, Client(cluster) as client:
        t_start = time.perf_counter() - t0
        futures = [
            client.submit(solve_candidate, spec, waypoints, o, lt, pure=False)
            for o, _, lt in candidates
        ]
        on_dask = client.gather(futures)
        t_dask = time.perf_counter() - t0
    same = np.allclose(serial, on_dask, rtol=1e-6)
    print(
        f"in this process (NLP build included) {t_serial:.1f} s; on a 2-worker LocalCluster "
        f"{t_dask:.1f} s ({t_start:.1f} s of it starting the cluster): ratio "
        f"{t_dask / t_serial:.2f}, same J: {same}"
    )
    verdict = "pays" if t_dask < t_serial else "does not pay"
    print(f"dask for the orderings of one plan {verdict} here")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="missions/paper.toml", help="mission spec")
    parser.add_argument("--m-max", type=int, default=10)
    parser.add_argument("--sets", type=int, default=2)
    parser.add_argument("--shuffles", type=int, default=7)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--no-plan", action="store_true", help="skip the plan orderings")
    args = parser.parse_args()
    spec = MissionSpec.load(args.spec)
    print(
        f"{args.spec}, {os.cpu_count()} CPU(s), load average {os.getloadavg()[0]:.2f} "
        "(this process: one BLAS thread per solve, as the workers)"
    )
    sweep(spec, args)
    if not args.no_plan:
        plan_orderings(spec)


if __name__ == "__main__":
    main()
