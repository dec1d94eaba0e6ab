"""Worker-thread jobs: progress, one outcome, cancel through the progress callback."""

from __future__ import annotations

import threading

from dcs_gcs.errors import SpecError
from dcs_gcs.mavproxy.jobs import Job


def finish(job: Job) -> list:
    job.join(5)
    assert not job.running
    return job.poll()


def test_progress_then_result():
    def work(n, *, progress):
        for i in range(n):
            progress(i, n, f"step {i}")
        return n * 2

    events = finish(Job("count", work, 3).start())
    assert [e.kind for e in events] == ["progress"] * 3 + ["done"]
    assert events[-1].result == 6 and events[1].label == "step 1"


def test_errors_become_one_line():
    def bad_spec(*, progress):
        raise SpecError("spec.toml: planner.m must be an integer >= 1, got 0")

    def bug(*, progress):
        raise ZeroDivisionError("division by zero\nsecond line")

    (event,) = finish(Job("plan", bad_spec).start())
    assert (event.kind, event.message) == (
        "error",
        "spec.toml: planner.m must be an integer >= 1, got 0",
    )
    (event,) = finish(Job("plan", bug).start())
    assert (event.kind, event.message) == (
        "error",
        "ZeroDivisionError: division by zero; second line",
    )


def test_cancel_stops_at_the_next_progress_report():
    go = threading.Event()

    def work(*, progress):
        progress(0, 2, "first")
        go.wait(5)
        progress(1, 2, "second")
        return "not reached"

    job = Job("plan", work).start()
    job.cancel()
    go.set()
    events = finish(job)
    assert events[-1].kind == "cancelled" and "plan cancelled" in events[-1].message
    assert all(e.kind != "done" for e in events)
