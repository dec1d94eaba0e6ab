"""Benchmark: every waypoint-selection method for m = 1..10, seconds and error / POD floor.

Run: ``python bench/bench_sensing.py [--repeat N] [--quick]``. On the default double gyre
(1250 candidates, 2001 snapshots) without and with measurement noise (sigma = 0.01), and on
the quasi-periodic multi-gyre (1250 candidates, 401 snapshots): for each method the error
relative to the POD floor of the same r = 2m modes (capped by rank and noise) and the best
wall time of ``select_waypoints`` with the POD fitted once beforehand (the time includes
building the scoring problem and the exact scoring of the chosen set). ``cs`` and ``random``
are best of 20 trials. "best" is the method of lowest expected error (ties go to the first
listed); with noise the table shows the error of one seeded noise draw, which moves each
entry by about 1 %. Targets (issue 2): qr < 0.01 s, optimal < 0.5 s at m = 5, cs best of
20 < 1 s at m = 5; optimal within 1.3x of the floor for m <= 4 on the double gyre.

Then, on the multi-gyre (50 x 25, 401 snapshots), ``optimal`` (greedy log-det, exchanges,
restarts within its work budget) against the best of a 30-start exchange (30 random sets,
each exchanged to its local optimum, in the same process) for m = 1..6: the error ratio,
both times, and the certificate: the gap of optimal's set to the Joshi-Boyd relaxation's
bound on log det (and the relaxation's solve time). Targets (issue 14): within 2 % of the
30-start exchange at under 1 s each. Selection times in the first tables exclude the
certificate (``certify=False``).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from dcs_gcs.flow import DoubleGyre, MultiGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.sensing import METHODS, SensingProblem, select_waypoints
from dcs_gcs.sensing.certificate import certify
from dcs_gcs.sensing.optimal import exchange


def run(snaps, pod, m, method, noise, repeat):
    best = None
    for _ in range(repeat if method != "cs" else max(1, repeat // 2)):
        sel = select_waypoints(snaps, m, method, pod=pod, noise=noise, trials=20, certify=False)
        best = sel if best is None or sel.seconds < best.seconds else best
    return best


def table(title, snaps, pod, noise, ms, repeat):
    print(f"\n{title}")
    head = f"{'m':>3} {'r':>3} {'floor':>9}"
    for method in METHODS:
        head += f" | {method + ' err/floor':>17} {'s':>6}"
    print(head)
    for m in ms:
        cells = {method: run(snaps, pod, m, method, noise, repeat) for method in METHODS}
        first = cells[METHODS[0]]
        line = f"{m:3d} {first.modes:3d} {first.pod_floor:9.2e}"
        for method in METHODS:
            sel = cells[method]
            line += f" | {sel.ratio:17.3f} {sel.seconds:6.3f}"
        low = min(sel.expected_error for sel in cells.values())
        best = next(k for k in METHODS if cells[k].expected_error <= low * (1 + 1e-9))
        print(line + f"   best: {best}")


def restarts_table(snaps, pod, ms) -> None:
    """optimal vs a 30-start exchange, and the certificate's gap."""
    print("\nmulti-gyre: optimal vs a 30-start exchange (search error), certificate gap")
    print(
        f"{'m':>3} {'r':>3} {'30-start/floor':>14} {'s':>6} | {'optimal/30-start':>16} "
        f"{'s':>6} {'optima':>6} | {'gap (nats)':>10} {'D-eff >=':>8} {'bound s':>7}"
    )
    for m in ms:
        problem = SensingProblem(snaps, m, pod=pod)
        allowed = np.flatnonzero(problem.allowed)
        rng = np.random.default_rng(1)
        t0 = time.perf_counter()
        best = min(
            float(problem.search_errors(exchange(problem, rng.choice(allowed, m, False))[None])[0])
            for _ in range(30)
        )
        t30 = time.perf_counter() - t0
        t0 = time.perf_counter()
        sel = select_waypoints(snaps, m, "optimal", pod=pod, certify=False)
        t_opt = time.perf_counter() - t0
        got = float(problem.search_errors(sel.indices[None])[0])
        t0 = time.perf_counter()
        cert = certify(problem, sel.indices)
        t_cert = time.perf_counter() - t0
        gap = "-" if cert is None else f"{cert.gap:10.3g} {cert.efficiency:8.3g}"
        print(
            f"{m:3d} {problem.r:3d} {best / problem.pod_floor:14.3f} {t30:6.2f} | "
            f"{got / best:16.4f} {t_opt:6.2f} {sel.trials:6d} | {gap} {t_cert:7.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per cell (best time kept)")
    parser.add_argument("--quick", action="store_true", help="m = 1, 3, 5, 8 only")
    args = parser.parse_args()
    ms = (1, 3, 5, 8) if args.quick else tuple(range(1, 11))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPU(s), load average {load:.2f} at start")
    gyre = sample(DoubleGyre())
    t0 = time.perf_counter()
    gyre_pod = POD(40).fit(gyre)
    print(f"double gyre POD (randomised, 40 modes): {time.perf_counter() - t0:.3f} s")
    table("double gyre, no noise", gyre, gyre_pod, 0.0, ms, args.repeat)
    table("double gyre, noise sigma = 0.01", gyre, gyre_pod, 0.01, ms, args.repeat)
    multi = sample(MultiGyre())
    multi_pod = POD(60).fit(multi)
    table("multi-gyre, no noise", multi, multi_pod, 0.0, ms, args.repeat)
    restarts_table(multi, multi_pod, range(1, 7))


if __name__ == "__main__":
    main()
