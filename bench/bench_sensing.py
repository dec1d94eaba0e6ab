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
"""

from __future__ import annotations

import argparse
import os
import time

from dcs_gcs.flow import DoubleGyre, MultiGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.sensing import METHODS, select_waypoints


def run(snaps, pod, m, method, noise, repeat):
    best = None
    for _ in range(repeat if method != "cs" else max(1, repeat // 2)):
        sel = select_waypoints(snaps, m, method, pod=pod, noise=noise, trials=20)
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


if __name__ == "__main__":
    main()
