"""The paper's performance evaluation (Section IV-C, Fig. 7): E, F and D against m.

For every waypoint count ``m``, ``sets`` waypoint sets are selected (the spec's method and
``c1``, seeds ``planner.seed + 0, 1, ...``) and each is flown in ``shuffles`` seeded random
orders; every trajectory is optimised like the planner does (without, then with ``E``). An
order drawn twice for one set (m = 2 has two orders, m = 1 one) is one trajectory and one
row. The mean and 1-sigma of E, F and D over the distinct trajectories are reported per ``m``.

Each ``(m, set)`` is one task. ``jobs = 1`` runs them in this process; otherwise they go to
a ``dask.distributed`` cluster: a local one of ``jobs`` single-threaded worker processes
(one BLAS thread each) started and stopped here, or an existing scheduler (``scheduler``,
or dask's ``DASK_SCHEDULER_ADDRESS``). A worker builds the flow, POD and harmonic model once
per spec (per worker thread). Results stream back as tasks finish; with a ``directory``
they are appended to ``sweep.partial.csv`` there, and a later run of the same sweep resumes
from it. A worker lost mid-task costs that task only (the scheduler runs it elsewhere; after
``distributed.scheduler.allowed-failures`` deaths it is a failure row); a trajectory that
fails is a row with ``success`` false and its ``reason``, never an aborted sweep.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from distributed import WorkerPlugin

from dcs_gcs.analysis import Reference, reference_flow
from dcs_gcs.errors import DcsError, make_directory
from dcs_gcs.flow.defaults import fit_to_flow
from dcs_gcs.ordering import random_orders
from dcs_gcs.planner import build_reference, make_optimizer, order_budget, select, solve_order
from dcs_gcs.planner_process import THREAD_VARS
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

#: Columns of the per-trajectory CSV (``reason``: why a trajectory failed, else empty).
COLUMNS = ("m", "set", "shuffle", "order", "D", "E", "F", "J", "success", "seconds", "reason")
#: The rows of an unfinished sweep, and what it is a sweep of, in its output directory.
PARTIAL_CSV = "sweep.partial.csv"
PARTIAL_JSON = "sweep.partial.json"
#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT = 10.0

_local = threading.local()


@dataclass(frozen=True)
class Task:
    """One waypoint set: count ``m``, index ``set_index`` and its distinct ``orders``, as
    ``(shuffle index, order)`` (the first shuffle that drew each order)."""

    m: int
    set_index: int
    orders: tuple[tuple[int, tuple[int, ...]], ...]

    @property
    def key(self) -> tuple[int, int]:
        return self.m, self.set_index

    def failed(self, reason: str) -> list[dict[str, Any]]:
        """A failure row for each order."""
        return [_row(self, k, order, None, reason) for k, order in self.orders]


@dataclass
class SweepResult:
    """Per-trajectory ``rows`` (dicts with :data:`COLUMNS`), the per-``m`` ``summary``
    (``m``, ``n``, ``failed``, ``E_mean``, ``E_std``, ... ), the wall time of this run, and
    ``resumed``: the tasks taken from a partial sweep."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    seconds: float
    config: dict[str, Any] = field(default_factory=dict)
    resumed: int = 0

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write ``sweep.csv``, ``sweep.json`` and ``sweep.png`` into ``directory``, and
        remove the partial files there (the result holds their rows)."""
        from dcs_gcs.viz.axes import Units
        from dcs_gcs.viz.trajectory import plot_sweep

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        paths = {k: out / f"sweep.{k}" for k in ("csv", "json", "png")}
        with paths["csv"].open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(_csv_row(row) for row in self.rows)
        data = {
            "config": self.config,
            "seconds": self.seconds,
            "resumed_tasks": self.resumed,
            "summary": self.summary,
            "rows": [{k: _finite(v) for k, v in r.items()} for r in self.rows],
        }
        paths["json"].write_text(json.dumps(data, indent=1), encoding="utf-8")
        scales = self.config.get("length_scale"), self.config.get("time_scale")
        plot_sweep(self.summary, paths["png"], units=Units(*scales))
        for name in (PARTIAL_CSV, PARTIAL_JSON):
            (out / name).unlink(missing_ok=True)
        return paths


def run_sweep(
    spec: MissionSpec,
    counts: Sequence[int] = range(1, 11),
    sets: int = 10,
    shuffles: int = 7,
    jobs: int = 1,
    progress: ProgressFn | None = None,
    scheduler: str | None = None,
    directory: str | Path | None = None,
) -> SweepResult:
    """Run the evaluation for waypoint counts ``counts`` (see the module docstring).

    ``jobs`` worker processes of a local dask cluster (1: in this process), or the workers
    of the scheduler at ``scheduler`` (``tcp://HOST:PORT``; default dask's
    ``scheduler-address`` setting, i.e. ``DASK_SCHEDULER_ADDRESS``). With ``directory``
    finished tasks are appended to its ``sweep.partial.csv`` and the tasks already there
    are not run again. ``progress`` is called per finished ``(m, set)`` task and may raise
    :class:`~dcs_gcs.errors.Cancelled`, which stops the work (and a cluster started here)
    and propagates, as does ``KeyboardInterrupt``.
    """
    started = time.perf_counter()
    spec.validate()
    fit_to_flow(spec, reference_flow(spec))  # a bad flow fails here; every task's spec is whole
    scheduler = scheduler or _configured_scheduler()
    tasks = [_task(spec, int(m), s, shuffles) for m in counts for s in range(sets)]
    identity = {
        "counts": [int(m) for m in counts],
        "sets": sets,
        "shuffles": shuffles,
        **{k: v for k, v in spec.to_dict().items() if k in ("flow", "planner", "trajectory")},
    }
    partial = _Partial(make_directory(directory), identity) if directory is not None else None
    done = partial.load(tasks) if partial else {}
    resumed = len(done)
    todo = [t for t in tasks if t.key not in done]
    report(progress, len(done), len(tasks), f"resumed {resumed} sets" if resumed else "starting")
    workers: dict[str, Any] = {}
    with contextlib.closing(_solve(spec, todo, jobs, scheduler, workers)) as results:
        for task, rows in results:
            done[task.key] = rows
            if partial:
                partial.append(rows)
            report(progress, len(done), len(tasks), f"m = {task.m}, set {task.set_index + 1}")
    rows = sorted(
        (r for rs in done.values() for r in rs), key=lambda r: (r["m"], r["set"], r["shuffle"])
    )
    config = {
        "counts": identity["counts"],
        "sets": sets,
        "shuffles": shuffles,
        "jobs": jobs,
        **workers,
        "method": spec.planner.method,
        "c1": spec.planner.c1,
        "weights": list(spec.trajectory.weights),
        "v_max": spec.trajectory.v_max,
        "flow": spec.flow.source,
        "length_scale": spec.geo.length_scale,
        "time_scale": spec.geo.time_scale,
    }
    return SweepResult(rows, summarise(rows), time.perf_counter() - started, config, resumed)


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


def solve_set(spec: MissionSpec, task: Task) -> list[dict[str, Any]]:
    """The rows of ``task``: its waypoint set flown in each of its orders (run by a worker).

    Runs with one BLAS thread in any process (the POD, and so a randomised selection, can
    change with the thread count). The flow, POD and harmonic model are built on the first
    task of a spec in this thread and kept; a bad spec or flow raises (the sweep stops with
    that error). A failed selection or solve is a row with its reason.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        ctx, optimizers = _context(spec)
        spec_m = replace(spec, planner=replace(spec.planner, m=task.m))
        try:
            waypoints = select(spec_m, ctx, seed=spec.planner.seed + task.set_index).points
            if task.m not in optimizers:
                optimizers[task.m] = make_optimizer(spec_m, ctx, task.m)
        except Exception as exc:  # this set cannot be flown: every order fails with the reason
            return task.failed(_reason(exc))
        rows = []
        for k, order in task.orders:
            t = time.perf_counter()
            try:
                budget = order_budget(spec_m)  # a capped order is a failure row, its reason
                res = solve_order(optimizers[task.m], spec_m, waypoints, list(order), budget=budget)
            except Exception as exc:
                rows.append(_row(task, k, order, None, _reason(exc), time.perf_counter() - t))
            else:
                reason = "" if res.success else f"IPOPT: {res.status}"
                rows.append(_row(task, k, order, res, reason, time.perf_counter() - t))
        return rows


def _task(spec: MissionSpec, m: int, set_index: int, shuffles: int) -> Task:
    """The task of set ``set_index`` of ``m`` points: its distinct shuffles."""
    orders: dict[tuple[int, ...], int] = {}
    for k, order in enumerate(random_orders(m, shuffles, spec.planner.seed + set_index)):
        orders.setdefault(tuple(order), k)
    return Task(m, set_index, tuple((k, order) for order, k in orders.items()))


def _row(
    task: Task,
    shuffle: int,
    order: tuple[int, ...],
    res: Any,
    reason: str,
    seconds: float = float("nan"),
) -> dict[str, Any]:
    costs = {k: float(getattr(res, k)) if res is not None else float("nan") for k in "DEFJ"}
    return {
        "m": task.m,
        "set": task.set_index,
        "shuffle": shuffle,
        "order": list(order),
        **costs,
        "success": bool(res is not None and res.success),
        "seconds": seconds,
        "reason": reason,
    }


def _reason(exc: BaseException) -> str:
    """An exception as one line: our errors by message, others by type and message."""
    text = " ".join(str(exc).split())
    return text if isinstance(exc, DcsError) else f"{type(exc).__name__}: {text}"


def _context(spec: MissionSpec) -> tuple[Reference, dict[int, Any]]:
    """This thread's reference and NLPs (per ``m``) for ``spec``, built on first use; the
    spec's unset flow-dependent keys are filled for its flow as the planner does."""
    key = json.dumps(spec.to_dict(), sort_keys=True, default=str)
    cache = getattr(_local, "cache", None)
    if cache is None or cache[0] != key:
        _local.cache = cache = (key, build_reference(spec), {})
    else:
        fit_to_flow(spec, cache[1].flow)
    return cache[1], cache[2]


def _solve(
    spec: MissionSpec, tasks: list[Task], jobs: int, scheduler: str | None, info: dict[str, Any]
) -> Iterator[tuple[Task, list[dict[str, Any]]]]:
    """``(task, rows)`` as tasks finish: here, or on a dask cluster (``info`` gets where)."""
    if not tasks:
        return
    if scheduler is None and jobs <= 1:
        info["workers"] = 1
        for task in tasks:
            yield task, solve_set(spec, task)
        return
    from dask.distributed import as_completed

    with _client(jobs, scheduler) as client:
        info["scheduler"] = scheduler or "local"
        info["workers"] = len(client.scheduler_info(n_workers=-1)["workers"])
        # the largest sets first: the long tasks do not trail at the end
        futures = {
            client.submit(solve_set, spec, task, priority=task.m, pure=False): task
            for task in sorted(tasks, key=lambda t: -t.m)
        }
        try:
            for future in as_completed(futures):
                task = futures.pop(future)
                yield task, _result(future, task)
        finally:
            client.cancel(list(futures))


def _result(future: Any, task: Task) -> list[dict[str, Any]]:
    """A finished task's rows; a lost task as failure rows; a set-up failure raises."""
    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker:
        return task.failed("the worker running it died (distributed.scheduler.allowed-failures)")
    except DcsError:
        raise
    except Exception as exc:
        raise DcsError(f"sweep worker failed: {_reason(exc)}") from None


@contextlib.contextmanager
def _client(jobs: int, scheduler: str | None) -> Iterator[Any]:
    """A client of ``scheduler``, or of a local cluster of ``jobs`` single-threaded worker
    processes (one BLAS thread each) on loopback, closed on the way out. When the sweep is
    cut short (Ctrl-C, a cancel) the local workers are killed at once: closing waits up to
    4 s for a busy worker to end its task."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise DcsError(f"cannot reach the dask scheduler at {scheduler} ({exc})") from None
        with client:
            yield client
        return
    cluster = LocalCluster(
        n_workers=jobs,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=":0",  # its HTTP server on a free port of 127.0.0.1
        silence_logs=logging.ERROR,
        env=dict.fromkeys(THREAD_VARS, "1"),
    )
    try:
        with Client(cluster) as client:
            # a terminal's Ctrl-C reaches the workers too: this process stops them
            client.register_plugin(_IgnoreInterrupts())
            try:
                yield client
            except BaseException:
                _kill_workers(cluster)
                raise
    finally:
        cluster.close()


def _kill_workers(cluster: Any) -> None:
    """Kill the worker processes of a cluster started here (quietly: it is being closed)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    for nanny in list(cluster.workers.values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


class _IgnoreInterrupts(WorkerPlugin):
    """A worker plugin: SIGINT ignored in the worker process (the client stops it)."""

    name = "dcs-gcs-ignore-sigint"

    def setup(self, worker: Any) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _configured_scheduler() -> str | None:
    """dask's ``scheduler-address`` setting (``DASK_SCHEDULER_ADDRESS``), if any."""
    import dask.config

    address = dask.config.get("scheduler-address", None)
    return str(address) if address else None


class _Partial:
    """``sweep.partial.csv`` (rows of finished tasks) and ``sweep.partial.json`` (what the
    sweep is) in ``directory``."""

    def __init__(self, directory: Path, identity: dict[str, Any]):
        self.csv = directory / PARTIAL_CSV
        self.json = directory / PARTIAL_JSON
        self.identity = json.loads(json.dumps(identity, default=str))

    def load(self, tasks: list[Task]) -> dict[tuple[int, int], list[dict[str, Any]]]:
        """The finished tasks of an earlier run of this sweep (the file is rewritten with
        them only, so a row cut short by an interruption goes); a new file if none."""
        done: dict[tuple[int, int], list[dict[str, Any]]] = {}
        if self.csv.exists():
            self._check_identity()
            by_task = {t.key: t for t in tasks}
            rows: dict[tuple[int, int], list[dict[str, Any]]] = {}
            for row in self._read():
                rows.setdefault((row["m"], row["set"]), []).append(row)
            for key, found in rows.items():
                task = by_task.get(key)
                if task and sorted(r["shuffle"] for r in found) == sorted(
                    k for k, _ in task.orders
                ):
                    done[key] = found
        self.json.write_text(json.dumps({"identity": self.identity}, indent=1), encoding="utf-8")
        with self.csv.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(_csv_row(r) for rs in done.values() for r in rs)
        return done

    def append(self, rows: list[dict[str, Any]]) -> None:
        with self.csv.open("a", newline="", encoding="utf-8") as fh:
            csv.DictWriter(fh, fieldnames=COLUMNS).writerows(_csv_row(r) for r in rows)

    def _check_identity(self) -> None:
        try:
            theirs = json.loads(self.json.read_text(encoding="utf-8"))["identity"]
        except (OSError, ValueError, KeyError, TypeError):
            raise DcsError(
                f"{self.csv}: a partial sweep without a readable {self.json.name}; "
                "remove both to start anew, or choose another output directory"
            ) from None
        if theirs != self.identity:
            keys = sorted(
                k for k in set(theirs) | set(self.identity) if theirs.get(k) != self.identity.get(k)
            )
            raise DcsError(
                f"{self.csv}: a partial sweep of other settings (differing: {', '.join(keys)}); "
                "rerun it with its settings to resume, remove it, or choose another output "
                "directory"
            )

    def _read(self) -> Iterator[dict[str, Any]]:
        with self.csv.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != COLUMNS:
                raise DcsError(
                    f"{self.csv}: not a partial sweep (columns {reader.fieldnames}); remove it "
                    "or choose another output directory"
                )
            for line in reader:
                try:
                    yield _parse_row(line)
                except (TypeError, ValueError, AttributeError):
                    continue  # a row cut short by an interruption: its task runs again


def _csv_row(row: dict[str, Any]) -> dict[str, Any]:
    return {**row, "order": " ".join(map(str, row["order"]))}


def _parse_row(line: dict[str, str]) -> dict[str, Any]:
    if line["success"] not in ("True", "False") or line["reason"] is None:
        raise ValueError("incomplete row")
    return {
        "m": int(line["m"]),
        "set": int(line["set"]),
        "shuffle": int(line["shuffle"]),
        "order": [int(i) for i in line["order"].split()],
        **{k: float(line[k]) for k in ("D", "E", "F", "J")},
        "success": line["success"] == "True",
        "seconds": float(line["seconds"]),
        "reason": line["reason"],
    }


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
