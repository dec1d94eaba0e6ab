"""The performance sweep: in this process and on a real dask.distributed cluster (scheduler
and worker processes on 127.0.0.1, started here), a worker killed mid-sweep, resuming a
partial sweep, failures as rows, a duplicate shuffle counted once."""

from __future__ import annotations

import csv
import os
import threading
import time

import numpy as np
import psutil
import pytest

from dcs_gcs.errors import Cancelled, DcsError
from dcs_gcs.spec import MissionSpec
from dcs_gcs.sweep import PARTIAL_CSV, PARTIAL_JSON, _client, _task, run_sweep

COUNTS, SETS, SHUFFLES = (1, 2), 1, 2  # two tasks: one per worker
COSTS = ("D", "E", "F", "J")


def small_spec(**trajectory) -> MissionSpec:
    spec = MissionSpec()
    spec.planner.method = "cs"
    spec.trajectory.nodes = 4
    for key, value in trajectory.items():
        setattr(spec.trajectory, key, value)
    return spec


def assert_same_rows(rows, reference):
    """The same trajectories (costs to solver tolerance), apart from the timings."""
    assert [(r["m"], r["set"], r["shuffle"], r["order"]) for r in rows] == [
        (r["m"], r["set"], r["shuffle"], r["order"]) for r in reference
    ]
    for row, ref in zip(rows, reference, strict=True):
        assert (row["success"], row["reason"]) == (ref["success"], ref["reason"]), row["reason"]
        for key in COSTS:
            assert row[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-9), (row, key)


@pytest.fixture(scope="module")
def serial():
    """The sweep in this process: the reference."""
    result = run_sweep(small_spec(), COUNTS, sets=SETS, shuffles=SHUFFLES, jobs=1)
    assert all(r["success"] for r in result.rows)
    return result


@pytest.fixture(scope="module")
def cluster():
    """A local cluster of two worker processes, as the sweep starts one (loopback TCP)."""
    with _client(2, None) as client:
        yield client


def worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


def kill_a_busy_worker(client, done: threading.Event, killed: list[int]) -> threading.Thread:
    """A thread that kills the process of the first worker seen running a sweep task."""
    pids = worker_pids(client)

    def watch():
        deadline = time.monotonic() + 120
        while not done.is_set() and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                killed.append(pids[busy[0]])
                psutil.Process(pids[busy[0]]).kill()
                return
            done.wait(0.02)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_distinct_orders_only():
    spec = small_spec()
    one = _task(spec, 1, 0, 7)
    assert one.orders == ((0, (0,)),)  # m = 1: seven shuffles, one trajectory
    two = _task(spec, 2, 0, 7)
    assert sorted(order for _, order in two.orders) == [(0, 1), (1, 0)]
    shuffles = [k for k, _ in two.orders]
    assert shuffles[0] == 0 and len(set(shuffles)) == 2
    five = _task(spec, 5, 3, 7)
    assert len({order for _, order in five.orders}) == len(five.orders) <= 7


def test_serial_summary_counts_each_trajectory_once(serial):
    by_m = {s["m"]: s for s in serial.summary}
    for m in COUNTS:
        rows = [r for r in serial.rows if r["m"] == m]
        assert by_m[m]["n"] == len(rows) == len({(r["set"], tuple(r["order"])) for r in rows})
        assert by_m[m]["D_mean"] == pytest.approx(np.mean([r["D"] for r in rows]))
    assert by_m[1]["n"] == SETS  # one order per set for m = 1, however many shuffles


def test_workers_are_single_threaded_and_ignore_sigint(cluster):
    env = cluster.run(lambda: os.environ.get("OPENBLAS_NUM_THREADS"))
    assert len(env) == 2 and set(env.values()) == {"1"}

    def state():
        import signal

        from threadpoolctl import threadpool_info

        blas = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
        return blas, signal.getsignal(signal.SIGINT) == signal.SIG_IGN

    assert all(s == ({1}, True) for s in cluster.run(state).values())
    assert all(a.startswith("tcp://127.0.0.1:") for a in worker_pids(cluster))


def test_cluster_sweep_equals_the_serial_one(cluster, serial):
    address = cluster.scheduler.address
    seen = []
    result = run_sweep(
        small_spec(), COUNTS, sets=SETS, shuffles=SHUFFLES, scheduler=address,
        progress=lambda done, total, label: seen.append((done, total)),
    )  # fmt: skip
    assert result.config["scheduler"] == address and result.config["workers"] == 2
    assert_same_rows(result.rows, serial.rows)
    assert seen == [(0, 2), (1, 2), (2, 2)]


def test_a_worker_killed_mid_sweep_costs_only_its_task(cluster, serial, tmp_path):
    done, killed = threading.Event(), []
    watcher = kill_a_busy_worker(cluster, done, killed)
    try:
        result = run_sweep(
            small_spec(), COUNTS, sets=SETS, shuffles=SHUFFLES,
            scheduler=cluster.scheduler.address, directory=tmp_path,
        )  # fmt: skip
    finally:
        done.set()
        watcher.join(10)
    assert killed, "no worker was seen running a task"
    assert not psutil.pid_exists(killed[0]) or psutil.Process(killed[0]).status() == "zombie"
    assert_same_rows(result.rows, serial.rows)  # the lost task ran again elsewhere


def test_a_task_that_keeps_killing_workers_is_a_failure_row(cluster, serial):
    def allow(dask_scheduler, failures):
        previous, dask_scheduler.allowed_failures = dask_scheduler.allowed_failures, failures
        return previous

    previous = cluster.run_on_scheduler(allow, failures=0)  # the first death fails a task
    done, killed = threading.Event(), []
    watcher = kill_a_busy_worker(cluster, done, killed)
    try:
        result = run_sweep(
            small_spec(), COUNTS, sets=SETS, shuffles=SHUFFLES,
            scheduler=cluster.scheduler.address,
        )  # fmt: skip
    finally:
        done.set()
        watcher.join(10)
        cluster.run_on_scheduler(allow, failures=previous)
    assert killed
    failed = [r for r in result.rows if not r["success"]]
    assert failed and all("worker running it died" in r["reason"] for r in failed)
    lost = {(r["m"], r["set"]) for r in failed}
    for key in lost:  # a lost task fails whole, and the others are as in the serial run
        assert all(not r["success"] for r in result.rows if (r["m"], r["set"]) == key)
    kept = [r for r in serial.rows if (r["m"], r["set"]) not in lost]
    assert_same_rows([r for r in result.rows if r["success"]], kept)
    assert sum(s["failed"] for s in result.summary) == len(failed)


def test_failures_are_rows_with_their_reason():
    result = run_sweep(small_spec(v_max=0.05), (1,), sets=2, shuffles=2, jobs=1)
    assert len(result.rows) == 2 and not any(r["success"] for r in result.rows)
    for row in result.rows:
        assert "faster than v_max = 0.05" in row["reason"] and np.isnan(row["J"])
    assert result.summary == [
        {"m": 1, "n": 0, "failed": 2, **{f"{k}_{s}": None for k in "EFDJ" for s in ("mean", "std")}}
    ]


def test_an_interrupted_sweep_resumes_from_its_partial_csv(tmp_path, serial):
    spec = small_spec()

    def stop_after_one(done, total, label):
        if done == 1:
            raise Cancelled("stopped by the test")

    with pytest.raises(Cancelled):
        run_sweep(spec, COUNTS, sets=SETS, shuffles=SHUFFLES, progress=stop_after_one,
                  directory=tmp_path)  # fmt: skip
    with (tmp_path / PARTIAL_CSV).open() as fh:
        first = list(csv.DictReader(fh))
    assert first and len({(r["m"], r["set"]) for r in first}) == 1
    # another sweep in the same place is refused, naming what differs; nothing is lost
    with pytest.raises(DcsError, match=r"partial sweep of other settings \(differing: sets\)"):
        run_sweep(spec, COUNTS, sets=SETS + 1, shuffles=SHUFFLES, directory=tmp_path)
    seen = []
    result = run_sweep(
        spec, COUNTS, sets=SETS, shuffles=SHUFFLES, directory=tmp_path,
        progress=lambda done, total, label: seen.append((done, label)),
    )  # fmt: skip
    assert result.resumed == 1 and seen[0] == (1, "resumed 1 sets") and len(seen) == 2
    assert_same_rows(result.rows, serial.rows)
    resumed = [
        r for r in result.rows if (str(r["m"]), str(r["set"])) == (first[0]["m"], first[0]["set"])
    ]
    assert [repr(r["seconds"]) for r in resumed] == [r["seconds"] for r in first]  # not re-solved
    paths = result.save(tmp_path)
    assert not (tmp_path / PARTIAL_CSV).exists() and not (tmp_path / PARTIAL_JSON).exists()
    with paths["csv"].open() as fh:
        assert len(list(csv.DictReader(fh))) == len(serial.rows)


def test_a_row_cut_short_is_solved_again(tmp_path, serial):
    spec = small_spec()
    run_sweep(spec, COUNTS, sets=SETS, shuffles=SHUFFLES, directory=tmp_path)
    partial = tmp_path / PARTIAL_CSV
    text = partial.read_text()
    partial.write_text(text[: text.rstrip("\n").rfind(",") - 3])  # the last row loses its end
    seen = []
    result = run_sweep(spec, COUNTS, sets=SETS, shuffles=SHUFFLES, directory=tmp_path,
                       progress=lambda done, total, label: seen.append(done))  # fmt: skip
    assert result.resumed == 1 and seen == [1, 2]
    assert_same_rows(result.rows, serial.rows)


def test_unreachable_scheduler_is_a_clear_error(monkeypatch):
    monkeypatch.setattr("dcs_gcs.sweep.CONNECT_TIMEOUT", 1.0)
    with pytest.raises(DcsError, match=r"cannot reach the dask scheduler at tcp://127\.0\.0\.1:9 "):
        run_sweep(small_spec(), (1,), sets=1, shuffles=1, scheduler="tcp://127.0.0.1:9")
