"""Algorithm 1 in a child process, for callers that must stay responsive (the TUI).

A planner on a thread shares the interpreter lock with its caller: the Python parts of
planning (sampling, building the NLP) then slow an event loop down to answering a key in a
second on a busy machine. In a spawned process the caller's threads run freely, and
cancelling ends the child at once instead of at the planner's next step.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue as queue_module
import sys
import threading
import time
from collections.abc import Iterator
from multiprocessing import resource_tracker
from typing import Any

from dcs_gcs.errors import Cancelled, DcsError
from dcs_gcs.plan import Plan
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

#: Environment variables that set the BLAS / OpenMP thread count of a child.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: Seconds between the child's progress messages within a step.
PROGRESS_EVERY = 0.1


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Processes spawned within the block start with one BLAS / OpenMP thread each (on a
    few cores, a thread pool per process oversubscribes them: measured, twice the wall time
    of a solve under load)."""
    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    os.environ.update(dict.fromkeys(THREAD_VARS, "1"))
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def plan_in_process(
    spec: MissionSpec,
    progress: ProgressFn | None = None,
    cancel: threading.Event | None = None,
    poll: float = 0.05,
) -> Plan:
    """:func:`~dcs_gcs.planner.plan_mission` for ``spec``, run in a spawned process.

    ``progress`` is called in the calling thread with the child's progress; setting
    ``cancel`` ends the child and raises :class:`~dcs_gcs.errors.Cancelled`. The planner's
    :class:`~dcs_gcs.errors.DcsError` is raised as it is; any other failure, or a child that
    dies, as a DcsError naming it. The child's output goes to /dev/null.
    """
    _start_resource_tracker()
    ctx = multiprocessing.get_context("spawn")
    messages = ctx.Queue()
    child = ctx.Process(target=_child, args=(spec, messages), name="dcs-planner", daemon=True)
    with single_threaded_children():
        child.start()
    answered = False
    try:
        while True:
            if cancel is not None and cancel.is_set():
                raise Cancelled("planning cancelled by the operator")
            try:
                kind, payload = messages.get(timeout=poll)
            except queue_module.Empty:
                if child.is_alive():
                    continue
                try:  # it may have put its result just before it ended, after our wait
                    kind, payload = messages.get(timeout=1.0)
                except queue_module.Empty:
                    raise DcsError(
                        f"the planner process ended without a result (exit code {child.exitcode})"
                    ) from None
            if kind == "progress":
                report(progress, *payload)
                continue
            answered = True
            if kind == "plan":
                return payload
            raise payload
    finally:
        _stop(child, grace=1.0 if answered else 0.0)
        messages.close()


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker on the real stderr: it hands the descriptor
    of ``sys.stderr`` to its process, and a terminal UI replaces ``sys.stderr`` by a capture
    that has none (Textual's gives -1, which the spawn refuses)."""
    saved = sys.stderr
    if sys.__stderr__ is not None:
        sys.stderr = sys.__stderr__
    try:
        resource_tracker.ensure_running()
    finally:
        sys.stderr = saved


def _stop(child: Any, grace: float) -> None:
    """End the child: it exits by itself within ``grace`` seconds after sending its answer;
    otherwise (cancelled, failed) it is terminated, then killed."""
    child.join(grace)
    if child.is_alive():
        child.terminate()
        child.join(2.0)
    if child.is_alive():
        child.kill()
        child.join()


class _ChildProgress:
    """The child's progress callback: forwards a step at most every ``PROGRESS_EVERY``
    seconds (progress comes at every IPOPT iteration) and whenever a new step starts, and
    ends the planning (:class:`Cancelled`, raised inside the solve) once the parent is gone,
    so that a killed caller leaves no planner behind."""

    def __init__(self, messages: Any):
        self.messages = messages
        self.parent = os.getppid()
        self._sent = (-1, 0.0)

    def __call__(self, done: float, total: int, label: str) -> None:
        if os.getppid() != self.parent:
            raise Cancelled("the process that started the planner is gone")
        now = time.monotonic()
        step, sent = self._sent
        if int(done) != step or now - sent >= PROGRESS_EVERY or done >= total:
            self._sent = (int(done), now)
            self.messages.put(("progress", (done, total, label)))


def _child(spec: MissionSpec, messages: Any) -> None:
    """The child: plan, sending ("progress", (done, total, label)), then ("plan", plan) or
    ("error", DcsError)."""
    from dcs_gcs.planner import plan_mission

    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):  # IPOPT and numpy warnings must not draw over a terminal UI
        os.dup2(devnull, fd)
    try:
        plan = plan_mission(spec, progress=_ChildProgress(messages))
    except DcsError as exc:
        messages.put(("error", exc))
    except Exception as exc:  # a solver failure, reported by name
        messages.put(("error", DcsError(f"planning failed: {type(exc).__name__}: {exc}")))
    else:
        messages.put(("plan", plan))
