"""Benchmark: load + POD of a CMEMS-style file of 200 x 200 cells x 2000 snapshots, eagerly
(in memory) and lazily (dask, out of core).

Run: ``python bench/bench_load.py [--nx 200 --nt 2000] [--chunk 50]``. Writes a float32
NetCDF file of ``uo``/``vo`` on 1-D lon/lat (a few travelling modes plus noise, time-chunked
as model output is), then runs each variant in a fresh child process and prints its wall
time (load, POD, total), its peak traced Python/numpy memory (``tracemalloc``) and its peak
resident set size (``ru_maxrss``), with ratios against the eager run of the same
invocation, and how far the lazy variant's leading singular values are from the eager ones.

- eager: ``load_flow(path, load="eager")`` (u, v regridded into memory), then
  ``POD(40).fit(sample(flow))`` (the (2n, T) matrix in memory, randomised SVD).
- lazy: ``load_flow(path, load="lazy")`` (nothing read but one pass for the land mask),
  then ``Snapshots.lazy_matrix()`` centred and decomposed by dask's blockwise randomised
  SVD (``dask.array.linalg.svd_compressed``, 40 modes, 1 power iteration), reading the
  file chunk by chunk.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

MODES = 40


def write_file(path: Path, nx: int, nt: int, chunk: int) -> None:
    """uo/vo (time, depth=1, latitude, longitude), float32, written chunk by chunk."""
    import netCDF4

    lat = 40.0 + np.linspace(-1.0, 1.0, nx)
    lon = -70.0 + np.linspace(-1.3, 1.3, nx)
    LON, LAT = np.meshgrid(lon, lat)
    rng = np.random.default_rng(0)
    k = rng.uniform(2, 9, (6, 2))
    omega = rng.uniform(0.5, 3.0, 6)
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("time", nt)
        ds.createDimension("depth", 1)
        ds.createDimension("latitude", nx)
        ds.createDimension("longitude", nx)
        t = ds.createVariable("time", "f8", ("time",))
        t.units = "hours since 2016-01-01"
        t[:] = np.arange(nt, dtype=float)
        d = ds.createVariable("depth", "f4", ("depth",))
        d.units, d.positive, d[:] = "m", "down", [0.494]
        for name, values, units in (
            ("latitude", lat, "degrees_north"),
            ("longitude", lon, "degrees_east"),
        ):
            v = ds.createVariable(name, "f8", (name,))
            v.units, v[:] = units, values
        dims = ("time", "depth", "latitude", "longitude")
        out = {}
        for name, std in (("uo", "eastward"), ("vo", "northward")):
            var = ds.createVariable(name, "f4", dims, chunksizes=(chunk, 1, nx, nx))
            var.units, var.standard_name = "m s-1", f"{std}_sea_water_velocity"
            out[name] = var
        for start in range(0, nt, chunk):
            hours = np.arange(start, min(start + chunk, nt), dtype=float)[:, None, None]
            u = np.zeros((hours.shape[0], nx, nx))
            v = np.zeros_like(u)
            for j in range(6):
                phase = k[j, 0] * LON + k[j, 1] * LAT - omega[j] * hours / 24
                u += np.cos(phase) / (j + 1)
                v += np.sin(phase + j) / (j + 1)
            u += 0.01 * rng.standard_normal(u.shape)
            v += 0.01 * rng.standard_normal(v.shape)
            out["uo"][start : start + len(hours), 0] = u.astype(np.float32)
            out["vo"][start : start + len(hours), 0] = v.astype(np.float32)


def run_case(case: str, path: str) -> dict:
    """One variant, in this process: times, memory peaks, leading singular values (the
    libraries are imported before the clock starts)."""
    import cf_xarray.units  # noqa: F401  (pint's registry, built once per process)
    import dask.array as da
    import scipy.spatial  # noqa: F401

    from dcs_gcs.flow import load_flow, sample
    from dcs_gcs.pod import POD

    tracemalloc.start()
    t0 = time.perf_counter()

    flow = load_flow(path, load=case)
    snaps = sample(flow)
    t_load = time.perf_counter() - t0
    t1 = time.perf_counter()
    if case == "eager":
        s = POD(MODES).fit(snaps).singular_values_
    else:
        X = snaps.lazy_matrix()
        centred = X - X.mean(axis=1, keepdims=True)
        _, s, _ = da.linalg.svd_compressed(centred, MODES, n_power_iter=1, seed=0)
        s = s.compute()
    t_pod = time.perf_counter() - t1
    _, traced = tracemalloc.get_traced_memory()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {
        "load": t_load,
        "pod": t_pod,
        "total": t_load + t_pod,
        "traced_peak": traced,
        "rss_peak": rss,
        "matrix": [2 * snaps.n_locations, snaps.n_snapshots],
        "singular_values": np.asarray(s)[:10].tolist(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=200, help="cells per side (200)")
    parser.add_argument("--nt", type=int, default=2000, help="snapshots (2000)")
    parser.add_argument("--chunk", type=int, default=50, help="snapshots per file chunk (50)")
    parser.add_argument("--case", choices=("eager", "lazy"), help=argparse.SUPPRESS)
    parser.add_argument("--file", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case, args.file)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cmems.nc"
        t0 = time.perf_counter()
        write_file(path, args.nx, args.nt, args.chunk)
        size = path.stat().st_size
        print(
            f"file {args.nx} x {args.nx} x {args.nt} (float32 uo/vo, {size / 2**20:.0f} MiB) "
            f"written in {time.perf_counter() - t0:.1f} s; {os.cpu_count()} CPU(s), load "
            f"average {os.getloadavg()[0]:.2f}"
        )
        results = {}
        for case in ("eager", "lazy"):
            cmd = [sys.executable, __file__, "--case", case, "--file", str(path)]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
            results[case] = json.loads(out.strip().splitlines()[-1])
    e = results["eager"]
    rows, cols = e["matrix"]
    print(f"snapshot matrix {rows} x {cols} ({rows * cols * 8 / 2**30:.2f} GiB as float64)")
    head = f"{'variant':<8}{'load s':>9}{'POD s':>9}{'total s':>9}{'x eager':>9}"
    print(head + f"{'traced GiB':>12}{'x eager':>9}{'RSS GiB':>10}{'x eager':>9}")
    for case, r in results.items():
        print(
            f"{case:<8}{r['load']:9.1f}{r['pod']:9.1f}{r['total']:9.1f}"
            f"{r['total'] / e['total']:9.2f}{r['traced_peak'] / 2**30:12.2f}"
            f"{r['traced_peak'] / e['traced_peak']:9.2f}{r['rss_peak'] / 2**30:10.2f}"
            f"{r['rss_peak'] / e['rss_peak']:9.2f}"
        )
    s_e, s_l = (np.array(results[c]["singular_values"]) for c in ("eager", "lazy"))
    diff = np.max(np.abs(s_l - s_e) / s_e)
    print(f"leading 10 singular values, lazy vs eager: largest relative difference {diff:.1e}")


if __name__ == "__main__":
    main()
