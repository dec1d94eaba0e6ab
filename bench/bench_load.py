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

``--reference``: the planner's reference build (``dcs_gcs.planner.build_reference``: the
flow, its snapshots, POD, temporal model and noise; what ``dcs-gcs plan`` does first) on a
metric x/y NetCDF record (float32, an island of land, a few standing and travelling modes at
tidal-like periods plus noise) larger than the share above which a flow is loaded lazily
(``LAZY_ABOVE_BYTES``, 2 GiB of u and v as float64), and, as the baseline of the same
invocation, on its first ``--small`` snapshots eagerly and lazily. Each in a fresh child
process: wall time, peak RSS (``ru_maxrss``; and before the build, the imports'), the model
and sigma, and how far the lazy small reference is from the eager one. ``--plan`` also plans
on the large record (2 waypoints, one ordering: the selection and the trajectory NLP).
Run: ``python bench/bench_load.py --reference [--grid 300 250 --nt 4000 --small 400]``
(about 5 GB free on ``--workdir``, default TMPDIR).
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


#: Periods (hours) of the reference record's modes: tidal-like, and slower.
PERIODS = (12.42, 23.93, 6.21, 8.0, 70.0)


def write_metric_file(path: Path, nx: int, ny: int, nt: int, chunk: int) -> None:
    """u/v (time, y, x), float32, on plain x/y in metres (30 km x 25 km, no geography),
    hourly: for each of :data:`PERIODS` a travelling wave (two standing patterns in
    quadrature), 1 % noise, NaN on a round island; written chunk by chunk."""
    import netCDF4

    x, y = np.linspace(0.0, 30e3, nx), np.linspace(0.0, 25e3, ny)
    X, Y = np.meshgrid(x, y)
    land = np.hypot(X - 18e3, Y - 11e3) < 2.5e3
    rng = np.random.default_rng(0)
    k = rng.uniform(1.0, 4.0, (len(PERIODS), 2)) * 2 * np.pi / np.array([30e3, 25e3])
    patterns = {"u": [], "v": []}  # (2J, cells): cos, sin of each wave's phase in space
    for j, (kx, ky) in enumerate(k):
        phase = kx * X + ky * Y
        amp = 0.3 / (j + 1)
        patterns["u"] += [amp * np.cos(phase), amp * np.sin(phase)]
        patterns["v"] += [amp * np.sin(phase + j), -amp * np.cos(phase + j)]
    patterns = {c: np.array(p).reshape(2 * len(PERIODS), -1) for c, p in patterns.items()}
    omega = 2 * np.pi / (3600.0 * np.array(PERIODS))
    with netCDF4.Dataset(path, "w") as ds:
        for name, size in (("time", nt), ("y", ny), ("x", nx)):
            ds.createDimension(name, size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units = "hours since 2016-01-01"
        t[:] = np.arange(nt, dtype=float)
        for name, values in (("x", x), ("y", y)):
            var = ds.createVariable(name, "f8", (name,))
            var.units, var[:] = "m", values
        out = {}
        for name in ("u", "v"):
            var = ds.createVariable(name, "f4", ("time", "y", "x"), chunksizes=(chunk, ny, nx))
            var.units = "m s-1"
            out[name] = var
        for start in range(0, nt, chunk):
            seconds = 3600.0 * np.arange(start, min(start + chunk, nt))
            wt = np.outer(seconds, omega)
            coef = np.stack([np.cos(wt), np.sin(wt)], axis=-1).reshape(seconds.size, -1)
            for name in ("u", "v"):
                field = coef @ patterns[name] + 0.01 * rng.standard_normal((seconds.size, nx * ny))
                field = field.reshape(seconds.size, ny, nx)
                field[:, land] = np.nan
                out[name][start : start + seconds.size] = field.astype(np.float32)


def run_reference(case: str, path: str, plan: bool) -> dict:
    """The planner's reference build (and with ``plan`` the plan) of the file, in this
    process: ``case`` is the load option (eager, lazy, auto); imports before the clock."""
    import cf_xarray.units  # noqa: F401  (pint's registry, built once per process)

    from dcs_gcs.analysis import Reference, reference_flow
    from dcs_gcs.flow.defaults import fit_to_flow
    from dcs_gcs.flow.netcdf import LAZY_ABOVE_BYTES
    from dcs_gcs.planner import plan_mission
    from dcs_gcs.spec import MissionSpec

    spec = MissionSpec()
    spec.flow.source, spec.flow.load = path, case
    spec.planner.m, spec.planner.c2, spec.planner.ordering = 2, 1, "shuffle"
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    steps = [time.perf_counter()]  # the flow opened, sampled, POD, temporal model

    def step(done: float, total: float, label: str) -> None:
        steps.append(time.perf_counter())

    flow = reference_flow(spec)  # what planner.build_reference does, timed by step
    fit_to_flow(spec, flow)
    ref = Reference.build(spec, flow, progress=step)
    seconds = time.perf_counter() - t0
    load, _, pod, model = np.diff(steps)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    snaps = ref.snapshots
    out = {
        "lazy": bool(ref.flow.lazy),
        "share": LAZY_ABOVE_BYTES,
        "data": 16 * snaps.n_locations * snaps.n_snapshots,
        "matrix": [2 * snaps.n_locations, snaps.n_snapshots],
        "seconds": seconds,
        "steps": {"flow": float(load), "POD": float(pod), "model": float(model)},
        "rss_before": before,
        "rss_peak": rss,
        "model": ref.model.describe(),
        "floor": ref.model.floor_,
        "sigma": ref.sigma,
        "singular_values": ref.pod.singular_values_[:10].tolist(),
    }
    if plan:
        from dcs_gcs.errors import DcsError

        spec.planner.max_seconds_per_order = 0.0  # no wall-time cap: a busy machine is slow
        t0 = time.perf_counter()
        try:
            planned = plan_mission(spec, context=ref)
            out.update(waypoints=planned.waypoints.tolist(), J=planned.costs.J)
            out["iterations"] = planned.solver["iterations"]
        except DcsError as exc:
            out["plan_error"] = str(exc)
        out["plan_seconds"] = time.perf_counter() - t0
        out["plan_rss_peak"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


def reference_bench(args: argparse.Namespace) -> None:
    """Write the record and its first snapshots, build each reference in a child process,
    print the figures and the ratios to the eager small reference."""
    nx, ny = args.grid
    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        files = {"small": Path(tmp) / "small.nc", "large": Path(tmp) / "large.nc"}
        t0 = time.perf_counter()
        write_metric_file(files["large"], nx, ny, args.nt, args.chunk)
        write_metric_file(files["small"], nx, ny, args.small, args.chunk)
        size = files["large"].stat().st_size
        print(
            f"record {nx} x {ny} cells x {args.nt} hourly snapshots (float32 u/v, "
            f"{size / 2**30:.2f} GiB on disk) and its first {args.small} written in "
            f"{time.perf_counter() - t0:.0f} s; {os.cpu_count()} CPU(s), load average "
            f"{os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS="
            f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
        )
        results = {}
        for name, file, case in (
            ("eager small", files["small"], "eager"),
            ("lazy small", files["small"], "lazy"),
            ("auto large", files["large"], "auto"),
        ):
            cmd = [sys.executable, __file__, "--case", case, "--file", str(file), "--reference"]
            if args.plan and file == files["large"]:
                cmd.append("--plan")
            run = subprocess.run(cmd, capture_output=True, text=True)
            if run.returncode:
                raise SystemExit(f"{name}: {run.stderr.strip().splitlines()[-1]}")
            results[name] = json.loads(run.stdout.strip().splitlines()[-1])
    e = results["eager small"]
    big = results["auto large"]
    print(
        f"large: {big['matrix'][0]} x {big['matrix'][1]} snapshot matrix, "
        f"{big['data'] / 2**30:.2f} GiB as float64 (lazy share {big['share'] / 2**30:.0f} GiB): "
        f"loaded {'lazily' if big['lazy'] else 'EAGERLY'}"
    )
    head = f"{'reference':<13}{'lazy':>6}{'seconds':>9}{'s/1000 snap':>13}{'x eager':>9}"
    print(head + f"{'RSS GiB':>9}{'imports':>9}{'x eager':>9}{'RSS/data':>10}")
    per = {k: 1000 * r["seconds"] / r["matrix"][1] for k, r in results.items()}
    for name, r in results.items():
        print(
            f"{name:<13}{r['lazy']!s:>6}{r['seconds']:9.1f}{per[name]:13.1f}"
            f"{per[name] / per['eager small']:9.2f}{r['rss_peak'] / 2**30:9.2f}"
            f"{r['rss_before'] / 2**30:9.2f}{r['rss_peak'] / e['rss_peak']:9.2f}"
            f"{r['rss_peak'] / r['data']:10.2f}"
        )
    for name, r in results.items():
        parts = ", ".join(f"{k} {v:.0f} s" for k, v in r["steps"].items())
        print(f"{name}: {parts}")
    lazy = results["lazy small"]
    same = lazy["model"] == e["model"]
    print(
        f"small, lazy vs eager: model {'the same' if same else 'DIFFERENT'}, floor "
        f"{abs(lazy['floor'] - e['floor']) / e['floor']:.1e} and sigma "
        f"{abs(lazy['sigma'] - e['sigma']) / e['sigma']:.1e} relative apart"
    )
    for name in ("eager small", "auto large"):
        print(f"{name}: {results[name]['model']}, sigma {results[name]['sigma']:.4g} m/s")
    if "plan_seconds" in big:
        what = big.get("plan_error") or (
            f"waypoints {np.round(big['waypoints']).tolist()}, J {big['J']:.6g}, "
            f"{big['iterations']} IPOPT iterations"
        )
        print(
            f"plan on the large record (2 waypoints, 1 ordering): {big['plan_seconds']:.0f} s, "
            f"peak RSS {big['plan_rss_peak'] / 2**30:.2f} GiB; {what}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=200, help="cells per side (200)")
    parser.add_argument("--nt", type=int, help="snapshots (2000; with --reference 4000)")
    parser.add_argument("--chunk", type=int, default=50, help="snapshots per file chunk (50)")
    parser.add_argument("--reference", action="store_true", help="the planner's reference build")
    parser.add_argument("--grid", type=int, nargs=2, default=(300, 250), metavar=("NX", "NY"),
                        help="--reference: cells of the record (300 250)")  # fmt: skip
    parser.add_argument("--small", type=int, default=400, help="--reference: baseline snapshots")
    parser.add_argument("--plan", action="store_true", help="--reference: plan on the record too")
    parser.add_argument("--workdir", help="--reference: where to write the files (TMPDIR)")
    parser.add_argument("--case", choices=("eager", "lazy", "auto"), help=argparse.SUPPRESS)
    parser.add_argument("--file", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        out = run_reference(args.case, args.file, args.plan) if args.reference else None
        print(json.dumps(out or run_case(args.case, args.file)))
        return
    args.nt = args.nt or (4000 if args.reference else 2000)
    if args.reference:
        reference_bench(args)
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
