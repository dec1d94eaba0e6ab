"""Benchmark: the CLI's own commands with one BLAS thread against a BLAS thread pool.

Run: ``python bench/bench_cli.py [--rounds N]``.

``dcs-gcs modes --json`` (the randomised POD of the default double gyre, a 2500 x 2001
matrix) in fresh processes, alternating: as the CLI runs now (no thread count in the
environment: it limits BLAS to one thread, :func:`dcs_gcs.cli.common.blas_threads`) and as
it ran before (a pool of one thread per core, which OpenBLAS starts by default; here set
through ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``, which the CLI leaves alone). Prints
the POD's seconds (the command's own ``pod_seconds``) of every run, the medians and their
ratio, and the load average of the machine, since a thread pool costs most on busy cores.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

from dcs_gcs.planner_process import THREAD_VARS


def console_script() -> str:
    found = shutil.which("dcs-gcs", path=str(Path(sys.executable).parent))
    if not found:
        raise SystemExit("the dcs-gcs console script is not installed next to this Python")
    return found


def pod_seconds(threads: int | None) -> float:
    """``pod_seconds`` of one ``dcs-gcs modes --json`` run; ``threads`` None: the CLI's own
    limit (no thread count in the environment), else that many BLAS threads."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if threads is not None:
        env.update(dict.fromkeys(THREAD_VARS, str(threads)))
    proc = subprocess.run(
        [console_script(), "modes", "--json"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return float(json.loads(proc.stdout)["pod_seconds"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="runs of each variant (5)")
    args = parser.parse_args()
    pool = os.cpu_count() or 1
    runs: dict[str, list[float]] = {"one thread (now)": [], f"{pool} threads (before)": []}
    loads = []
    for i in range(args.rounds):
        for name, threads in zip(runs, (None, pool), strict=True):
            runs[name].append(pod_seconds(threads))
            loads.append(os.getloadavg()[0])
        print(f"round {i + 1}: " + ", ".join(f"{k} {v[-1]:.3f} s" for k, v in runs.items()))
    medians = {k: statistics.median(v) for k, v in runs.items()}
    (one, now), (many, before) = medians.items()
    print(f"\ndcs-gcs modes (randomised POD of the double gyre), median of {args.rounds}:")
    print(f"  {one}: {now:.3f} s (min {min(runs[one]):.3f}, max {max(runs[one]):.3f})")
    print(f"  {many}: {before:.3f} s (min {min(runs[many]):.3f}, max {max(runs[many]):.3f})")
    print(f"  before / now: {before / now:.2f}x")
    print(f"  load average during the runs: {min(loads):.1f}-{max(loads):.1f} on {pool} cores")


if __name__ == "__main__":
    main()
