"""Benchmark: exact vs randomised POD of the default double gyre (2500 x 2001 matrix).

Run: ``python bench/bench_pod.py [--repeat N]``. Prints the best wall time of each variant
(including mean removal and, for the randomised one, the measured residual energy that makes
``truncation_error`` accurate), their ratio, and the largest relative difference of the
leading singular values (those above 1e-10 of the largest; the rest are rounding noise).
Targets (issue 2): randomised under 0.2 s and equal to the exact values to 1e-6 relative.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from dcs_gcs.flow import DoubleGyre, sample
from dcs_gcs.pod import POD


def best_of(fn, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` calls of ``fn`` and its last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of the randomised POD")
    args = parser.parse_args()
    X = sample(DoubleGyre()).matrix()
    load = os.getloadavg()[0]
    print(
        f"double gyre snapshot matrix {X.shape[0]} x {X.shape[1]}, {os.cpu_count()} CPU(s), "
        f"load average {load:.2f}"
    )
    t_exact, exact = best_of(lambda: POD(method="exact").fit(X), 1)
    s = exact.singular_values_
    lead = int(np.sum(s > 1e-10 * s[0]))
    print(f"{'variant':<28}{'seconds':>9}{'x exact':>9}{'max rel diff':>14}{'floor r=9':>12}")
    print(
        f"{'exact (LAPACK gesdd)':<28}{t_exact:9.3f}{1.0:9.2f}{0.0:14.1e}"
        f"{exact.truncation_error(9):12.2e}"
    )
    for n_modes, power in ((20, 1), (50, 1), (20, 2), (50, 2)):
        t, pod = best_of(lambda n=n_modes, q=power: POD(n, power_iterations=q).fit(X), args.repeat)
        diff = np.max(np.abs(pod.singular_values_[:lead] - s[:lead]) / s[:lead])
        name = f"randomized k={n_modes} q={power}" + (
            " (default)" if n_modes == 50 and power == 1 else ""
        )
        print(f"{name:<28}{t:9.3f}{t_exact / t:9.1f}{diff:14.1e}{pod.truncation_error(9):12.2e}")
    print(f"leading singular values compared: {lead} (s_j > 1e-10 s_1)")


if __name__ == "__main__":
    main()
