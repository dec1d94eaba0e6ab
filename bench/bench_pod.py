"""Benchmark: POD exact vs randomised, in memory, and out of core (dask) from NetCDF.

Run: ``python bench/bench_pod.py [--repeat N] [--large] [--workdir DIR]``.

1. The default double gyre (2500 x 2001 matrix): best wall time of the exact and of the
   randomised variants (mean removal and, for the randomised one, the measured residual
   energy that makes ``truncation_error`` accurate included), their ratio, and the largest
   relative difference of the leading singular values (those above 1e-10 of the largest;
   the rest are rounding noise). Targets (issue 2): randomised under 0.2 s and equal to the
   exact values to 1e-6 relative.
2. A 20k-location x 2000-snapshot multi-gyre (a 40k x 2000 matrix, u and v rows, 640 MB) in
   memory: the default randomised POD (k = 50, q = 1) with one and with two BLAS threads,
   its time in units of one pass ``X @ Omega`` measured in the same process, and its peak
   of traced memory beyond ``X``; then the same matrix as a chunked dask array: time and
   difference to the eager POD. Target (issue 18): under 2 s.
3. ``--large``: a 100k-location x 4000-snapshot multi-gyre (a 200k x 4000 matrix, 6.4 GB as
   float64) written as chunked NetCDF with xarray + dask, opened lazily and decomposed out of
   core: wall time, peak RSS of the process (sampled every 20 ms) and peak of traced Python
   memory; and the exact reference: a subsample (every 2nd y, 5th x, 2nd snapshot: a 20k x
   2000 matrix) written and decomposed the same way, against LAPACK on it in memory. Targets
   (issue 18): peak memory under 2 GB, leading singular values within 1e-6 relative. Needs
   14 GB free under ``--workdir`` (the files are deleted at the end).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

from dcs_gcs.flow import DoubleGyre, MultiGyre, Snapshots, sample
from dcs_gcs.pod import POD

#: Leading singular values compared with the exact ones: those above this of the largest.
LEADING = 1e-10


def best_of(fn, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` calls of ``fn`` and its last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def traced_peak(fn) -> tuple[float, object]:
    """Peak of memory traced by tracemalloc (numpy's buffers included) while ``fn`` runs."""
    tracemalloc.start()
    try:
        out = fn()
        return tracemalloc.get_traced_memory()[1], out
    finally:
        tracemalloc.stop()


class RssSampler:
    """The largest resident set size of this process while the block runs (20 ms samples)."""

    def __init__(self, period: float = 0.02):
        import psutil

        self.process = psutil.Process()
        self.period = period
        self.peak = self.process.memory_info().rss
        self._stop = threading.Event()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.peak = max(self.peak, self.process.memory_info().rss)

    def __enter__(self) -> RssSampler:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.process.memory_info().rss)


def leading_difference(pod: POD, reference: POD) -> tuple[float, int]:
    """Largest relative difference of the leading singular values, and how many."""
    s = reference.singular_values_
    lead = min(int(np.sum(s > LEADING * s[0])), pod.singular_values_.size)
    diff = np.abs(pod.singular_values_[:lead] - s[:lead]) / s[:lead]
    return float(diff.max()), lead


def double_gyre(repeat: int) -> None:
    X = sample(DoubleGyre()).matrix()
    print(f"1. double gyre snapshot matrix {X.shape[0]} x {X.shape[1]}")
    t_exact, exact = best_of(lambda: POD(method="exact").fit(X), 1)
    s = exact.singular_values_
    lead = int(np.sum(s > LEADING * s[0]))
    print(f"{'variant':<28}{'seconds':>9}{'x exact':>9}{'max rel diff':>14}{'floor r=9':>12}")
    print(
        f"{'exact (LAPACK gesdd)':<28}{t_exact:9.3f}{1.0:9.2f}{0.0:14.1e}"
        f"{exact.truncation_error(9):12.2e}"
    )
    for n_modes, power in ((20, 1), (50, 1), (20, 2), (50, 2)):
        t, pod = best_of(lambda n=n_modes, q=power: POD(n, power_iterations=q).fit(X), repeat)
        diff = np.max(np.abs(pod.singular_values_[:lead] - s[:lead]) / s[:lead])
        name = f"randomized k={n_modes} q={power}" + (
            " (default)" if n_modes == 50 and power == 1 else ""
        )
        print(f"{name:<28}{t:9.3f}{t_exact / t:9.1f}{diff:14.1e}{pod.truncation_error(9):12.2e}")
    print(f"leading singular values compared: {lead} (s_j > {LEADING:g} s_1)")


def in_memory(repeat: int) -> None:
    import dask.array as da
    from threadpoolctl import threadpool_limits

    X = sample(MultiGyre(nx=200, ny=100, t_end=199.9)).matrix()
    print(
        f"\n2. multi-gyre, {X.shape[0] // 2} locations x {X.shape[1]} snapshots in memory "
        f"({X.shape[0]} x {X.shape[1]}, {X.nbytes / 1e6:.0f} MB)"
    )
    omega = np.random.default_rng(0).standard_normal((X.shape[1], 60))
    for threads in (1, 2):
        with threadpool_limits(limits=threads):
            t_pass, _ = best_of(lambda: X @ omega, repeat)
            t_pod, pod = best_of(lambda: POD(50).fit(X), repeat)
        print(
            f"randomized k=50 q=1, {threads} BLAS thread(s): {t_pod:.3f} s (target 2 s) = "
            f"{t_pod / t_pass:.1f} passes X @ Omega of {t_pass:.3f} s"
        )
    with threadpool_limits(limits=1):
        peak, _ = traced_peak(lambda: POD(50).fit(X))
        print(f"traced peak beyond X: {peak / 1e6:.0f} MB")
        chunks = (8000, 500)
        lazy_X = da.from_array(X, chunks=chunks)
        t_lazy, lazy = best_of(lambda: POD(50).fit(lazy_X), repeat)
    diff, lead = leading_difference(lazy, pod)
    modes = float(np.abs(lazy.modes_[:, :lead] - pod.modes_[:, :lead]).max())
    print(
        f"the same as a dask array in {chunks} chunks (dask's threads, one BLAS thread each): "
        f"{t_lazy:.3f} s; leading {lead} singular values equal to the eager ones to {diff:.1e} "
        f"relative, their modes to {modes:.1e}"
    )


def write_netcdf(flow: MultiGyre, path: Path, every: tuple[int, int, int] = (1, 1, 1)) -> None:
    """The flow on its grid (every ``(t, y, x)``-th point) as chunked NetCDF, written by
    xarray from dask arrays (a few blocks of 100 snapshots in memory at a time)."""
    import dask
    import dask.array as da
    import xarray as xr

    g = flow.grid()
    t, y, x = g.t[:: every[0]], g.y[:: every[1]], g.x[:: every[2]]
    block = 100

    def velocity(times):
        u, v = flow.velocity(x[None, None, :], y[None, :, None], times[:, None, None])
        return np.stack([u, v])

    parts = []
    for i in range(0, t.size, block):
        times = t[i : i + block]
        shape = (2, times.size, y.size, x.size)
        parts.append(da.from_delayed(dask.delayed(velocity)(times), shape, float))
    uv = da.concatenate(parts, axis=1)
    ds = xr.Dataset(
        {"u": (("time", "y", "x"), uv[0]), "v": (("time", "y", "x"), uv[1])},
        coords={"time": t, "y": y, "x": x},
    )
    chunk = (block, min(50, y.size), x.size)
    ds.to_netcdf(path, encoding={k: {"chunksizes": chunk} for k in ("u", "v")})


def open_lazily(path: Path):
    """The NetCDF file as Snapshots of dask arrays in chunks of 100 snapshots (as stored)."""
    import xarray as xr

    ds = xr.open_dataset(path, chunks={"time": 100, "y": -1, "x": -1})
    valid = np.ones((ds.y.size, ds.x.size), dtype=bool)
    snaps = Snapshots(ds.x.values, ds.y.values, ds.time.values, ds.u.data, ds.v.data, valid)
    return ds, snaps


def out_of_core(flow: MultiGyre, workdir: str | None) -> None:
    rows, T = 2 * flow.nx * flow.ny, flow.grid().t.size
    need = 2.2 * rows * T * 8
    where = Path(tempfile.mkdtemp(prefix="dcs-bench-pod-", dir=workdir))
    free = shutil.disk_usage(where).free
    print(
        f"\n3. multi-gyre, {rows // 2} locations x {T} snapshots on disk ({rows} x {T}, "
        f"{rows * T * 8 / 1e9:.1f} GB as float64), in {where} ({free / 1e9:.0f} GB free)"
    )
    if free < need:
        where.rmdir()
        print(f"skipped: needs {need / 1e9:.0f} GB free")
        return
    try:
        big = where / "flow.nc"
        t0 = time.perf_counter()
        write_netcdf(flow, big)
        size, seconds = big.stat().st_size / 1e9, time.perf_counter() - t0
        print(f"wrote {size:.1f} GB of chunked NetCDF in {seconds:.0f} s")
        ds, snaps = open_lazily(big)
        X = snaps.lazy_matrix()
        print(f"lazy matrix {X.shape}: {X.numblocks[0]} x {X.numblocks[1]} chunks of {X.chunksize}")
        with RssSampler() as rss:
            base = rss.peak
            t0 = time.perf_counter()
            peak, pod = traced_peak(lambda: POD(50).fit(snaps))
            seconds = time.perf_counter() - t0
        ds.close()
        print(
            f"randomized k=50 q=1 out of core: {seconds:.1f} s (6 passes); peak RSS "
            f"{rss.peak / 1e9:.2f} GB (target 2 GB; {base / 1e9:.2f} GB before), traced peak "
            f"{peak / 1e9:.2f} GB; result {pod.modes_.nbytes / 1e6:.0f} MB of modes"
        )
        small = where / "subsample.nc"
        write_netcdf(flow, small, every=(2, 2, 5))
        ds, snaps = open_lazily(small)
        lazy = POD(50).fit(snaps)
        in_memory_X = snaps.matrix()
        ds.close()
        t0 = time.perf_counter()
        exact = POD(method="exact").fit(in_memory_X)
        t_exact = time.perf_counter() - t0
        diff, lead = leading_difference(lazy, exact)
        s = exact.singular_values_
        first = float(np.max(np.abs(lazy.singular_values_[:10] - s[:10]) / s[:10]))
        print(
            f"subsample {in_memory_X.shape[0]} x {in_memory_X.shape[1]} from disk: leading {lead} "
            f"singular values (down to {s[lead - 1] / s[0]:.1e} of the largest) within {diff:.1e} "
            f"relative of LAPACK's ({t_exact:.0f} s in memory), the first 10 within {first:.1e}"
        )
        s = pod.singular_values_
        print(
            f"full record: s_1 = {s[0]:.6g}, s_10 / s_1 = {s[9] / s[0]:.3e}, "
            f"truncation error of 10 modes {pod.truncation_error(10):.3e}"
        )
    finally:
        shutil.rmtree(where, ignore_errors=True)
        print(f"removed {where}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each timed variant")
    parser.add_argument("--large", action="store_true", help="also the 6.4 GB out-of-core POD")
    parser.add_argument("--workdir", help="where to write the large data (default: TMPDIR)")
    parser.add_argument("--skip-small", action="store_true", help="only the large POD")
    parser.add_argument(
        "--grid", type=int, nargs=3, default=(400, 250, 4000), metavar=("NX", "NY", "T"),
        help="grid of the large record (400 250 4000: 100k locations x 4000 snapshots)",
    )  # fmt: skip
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} CPU(s), load average {os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
    )
    if not args.skip_small:
        double_gyre(args.repeat)
        in_memory(args.repeat)
    if args.large:
        nx, ny, T = args.grid
        out_of_core(MultiGyre(nx=nx, ny=ny, t_end=(T - 1) * 0.1), args.workdir)


if __name__ == "__main__":
    main()
