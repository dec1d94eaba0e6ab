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
from collections.abc import Iterator
from multiprocessing import resource_tracker
from typing import Any

from dcs_gcs.errors import Cancelled, DcsError
from dcs_gcs.plan import Plan
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

#: Environment variables that set the BLAS / OpenMP thread count of a child.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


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
    try:
        while True:
            if cancel is not None and cancel.is_set():
                raise Cancelled("planning cancelled by the operator")
            try:
                kind, payload = messages.get(timeout=poll)
            except queue_module.Empty:
                if not child.is_alive():
                    raise DcsError(
                        f"the planner process ended without a result (exit code {child.exitcode})"
                    ) from None
                continue
            if kind == "progress":
                report(progress, *payload)
            elif kind == "plan":
                return payload
            else:
                raise payload
    finally:
        _stop(child)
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


def _stop(child: Any) -> None:
    child.join(1.0)  # it exits by itself after sending its result
    if child.is_alive():
        child.terminate()
        child.join(2.0)
    if child.is_alive():
        child.kill()
        child.join()


def _child(spec: MissionSpec, messages: Any) -> None:
    """The child: plan, sending ("progress", (done, total, label)), then ("plan", plan) or
    ("error", DcsError)."""
    from dcs_gcs.planner import plan_mission

    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):  # IPOPT and numpy warnings must not draw over a terminal UI
        os.dup2(devnull, fd)
    try:
        plan = plan_mission(spec, progress=lambda *step: messages.put(("progress", step)))
    except DcsError as exc:
        messages.put(("error", exc))
    except Exception as exc:  # a solver failure, reported by name
        messages.put(("error", DcsError(f"planning failed: {type(exc).__name__}: {exc}")))
    else:
        messages.put(("plan", plan))
