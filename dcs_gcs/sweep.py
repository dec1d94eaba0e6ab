"""The paper's performance evaluation (Section IV-C, Fig. 7): E, F and D against m.

For every waypoint count ``m``, ``sets`` waypoint sets are selected (the spec's method and
``c1``, seeds ``planner.seed + 0, 1, ...``) and each is flown in ``shuffles`` seeded random
orders; every trajectory is optimised like the planner does (without, then with ``E``). The
mean and 1-sigma of E, F and D over the ``sets x shuffles`` trajectories are reported per
``m``. Tasks (one per ``(m, set)``) run in parallel worker processes (spawned, one BLAS
thread each), each of which builds the flow, POD and harmonic model once.
"""

from __future__ import annotations

import csv
import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.analysis import Reference
from dcs_gcs.errors import InfeasibleError
from dcs_gcs.ordering import random_orders
from dcs_gcs.planner import build_reference, make_optimizer, select, solve_order
from dcs_gcs.planner_process import single_threaded_children
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

#: Columns of the per-trajectory CSV.
COLUMNS = ("m", "set", "shuffle", "order", "D", "E", "F", "J", "success", "seconds")

_worker: dict[str, Any] = {}


@dataclass
class SweepResult:
    """Per-trajectory ``rows`` (dicts with :data:`COLUMNS`), the per-``m`` ``summary``
    (``m``, ``n``, ``failed``, ``E_mean``, ``E_std``, ... ), and the wall time."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    seconds: float
    config: dict[str, Any] = field(default_factory=dict)

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write ``sweep.csv``, ``sweep.json`` and ``sweep.png`` into ``directory``."""
        from dcs_gcs.viz.trajectory import plot_sweep

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        paths = {k: out / f"sweep.{k}" for k in ("csv", "json", "png")}
        with paths["csv"].open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            for row in self.rows:
                writer.writerow({**row, "order": " ".join(map(str, row["order"]))})
        data = {
            "config": self.config,
            "seconds": self.seconds,
            "summary": self.summary,
            "rows": [{k: _finite(v) for k, v in r.items()} for r in self.rows],
        }
        paths["json"].write_text(json.dumps(data, indent=1), encoding="utf-8")
        plot_sweep(self.summary, paths["png"])
        return paths


def run_sweep(
    spec: MissionSpec,
    counts: Sequence[int] = range(1, 11),
    sets: int = 10,
    shuffles: int = 7,
    jobs: int = 1,
    progress: ProgressFn | None = None,
) -> SweepResult:
    """Run the evaluation for waypoint counts ``counts`` (see the module docstring).

    ``jobs`` worker processes (1: in this process). ``progress`` is called per finished
    ``(m, set)`` task and may raise :class:`~dcs_gcs.errors.Cancelled`, which stops the
    workers and propagates.
    """
    started = time.perf_counter()
    spec.validate()
    tasks = [(int(m), s) for m in counts for s in range(sets)]
    rows: list[dict[str, Any]] = []
    report(progress, 0, len(tasks), "starting")
    if jobs <= 1:
        _init(spec)
        for i, (m, s) in enumerate(tasks):
            rows += _task(m, s, shuffles)
            report(progress, i + 1, len(tasks), f"m = {m}, set {s + 1}")
    else:
        ctx = multiprocessing.get_context("spawn")
        with (
            single_threaded_children(),
            ProcessPoolExecutor(jobs, ctx, initializer=_init, initargs=(spec,)) as pool,
        ):
            pending = {pool.submit(_task, m, s, shuffles): (m, s) for m, s in tasks}
            done_count = 0
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        m, s = pending.pop(fut)
                        rows += fut.result()
                        done_count += 1
                        report(progress, done_count, len(tasks), f"m = {m}, set {s + 1}")
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    rows.sort(key=lambda r: (r["m"], r["set"], r["shuffle"]))
    config = {
        "counts": [int(m) for m in counts],
        "sets": sets,
        "shuffles": shuffles,
        "jobs": jobs,
        "method": spec.planner.method,
        "c1": spec.planner.c1,
        "weights": list(spec.trajectory.weights),
        "v_max": spec.trajectory.v_max,
        "flow": spec.flow.source,
    }
    return SweepResult(rows, summarise(rows), time.perf_counter() - started, config)


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per ``m``: trajectories ``n``, ``failed``, and mean / std of E, F, D and J."""
    out = []
    for m in sorted({r["m"] for r in rows}):
        ok = [r for r in rows if r["m"] == m and r["success"]]
        entry: dict[str, Any] = {
            "m": m,
            "n": len(ok),
            "failed": sum(1 for r in rows if r["m"] == m and not r["success"]),
        }
        for key in ("E", "F", "D", "J"):
            vals = np.array([r[key] for r in ok], dtype=float)
            entry[f"{key}_mean"] = float(vals.mean()) if vals.size else None
            entry[f"{key}_std"] = float(vals.std()) if vals.size else None
        out.append(entry)
    return out


def _init(spec: MissionSpec) -> None:
    """Worker set-up: the flow, POD and harmonic model, once per process."""
    _worker.clear()
    _worker["spec"] = spec
    _worker["ctx"] = build_reference(spec)
    _worker["optimizers"] = {}


def _task(m: int, set_index: int, shuffles: int) -> list[dict[str, Any]]:
    """One waypoint set of ``m`` points flown in ``shuffles`` random orders."""
    spec: MissionSpec = _worker["spec"]
    ctx: Reference = _worker["ctx"]
    spec_m = replace(spec, planner=replace(spec.planner, m=m))
    seed = spec.planner.seed + set_index
    waypoints = select(spec_m, ctx, seed=seed).points
    optimizers = _worker["optimizers"]
    if m not in optimizers:
        optimizers[m] = make_optimizer(spec_m, ctx, m)
    solved: dict[tuple[int, ...], dict[str, Any]] = {}
    rows = []
    for k, order in enumerate(random_orders(m, shuffles, seed)):
        key = tuple(order)
        if key not in solved:
            t = time.perf_counter()
            try:
                res = solve_order(optimizers[m], spec_m, waypoints, order)
                solved[key] = {
                    "D": res.D,
                    "E": res.E,
                    "F": res.F,
                    "J": res.J,
                    "success": bool(res.success),
                }
            except InfeasibleError:
                solved[key] = {"D": np.nan, "E": np.nan, "F": np.nan, "J": np.nan}
                solved[key]["success"] = False
            solved[key]["seconds"] = time.perf_counter() - t
        rows.append({"m": m, "set": set_index, "shuffle": k, "order": order, **solved[key]})
    return rows


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
