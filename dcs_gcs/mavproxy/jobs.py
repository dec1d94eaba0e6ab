"""Long work (planning, reconstruction) on a daemon thread, its news collected by polling.

MAVProxy's main loop must never wait, so a :class:`Job` runs ``fn(*args, progress=...)`` on
its own thread and queues what happens: progress reports, then exactly one outcome. The
module drains the queue from ``idle_task`` with :meth:`Job.poll` and prints there. A job is
cancelled through its progress callback, which raises :class:`~dcs_gcs.errors.Cancelled`
at the next report.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dcs_gcs.errors import Cancelled, DcsError


@dataclass(frozen=True)
class Event:
    """One piece of news from a job.

    ``kind`` is ``"progress"`` (``done``, ``total``, ``label``), ``"done"`` (``result``),
    ``"cancelled"`` or ``"error"`` (``message``, one line).
    """

    kind: str
    done: int = 0
    total: int = 0
    label: str = ""
    result: Any = None
    message: str = ""


class Job:
    """``fn(*args, progress=callback)`` on a daemon thread named ``name``."""

    def __init__(self, name: str, fn: Callable[..., Any], *args: Any):
        self.name = name
        self._fn = fn
        self._args = args
        self._events: queue.Queue[Event] = queue.Queue()
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"dcs-{name}", daemon=True)
        self.started = 0.0
        self.last_progress: Event | None = None

    def start(self) -> Job:
        self.started = time.monotonic()
        self._thread.start()
        return self

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def cancel(self) -> None:
        """Ask the job to stop at its next progress report."""
        self._cancel.set()

    def progress(self, done: int, total: int, label: str = "") -> None:
        if self._cancel.is_set():
            raise Cancelled(f"{self.name} cancelled")
        self._events.put(Event("progress", done, total, label))

    def poll(self) -> list[Event]:
        """Everything that happened since the last poll (never blocks)."""
        out = []
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                return out
            if event.kind == "progress":
                self.last_progress = event
            out.append(event)

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _run(self) -> None:
        try:
            result = self._fn(*self._args, progress=self.progress)
        except Cancelled as exc:
            self._events.put(Event("cancelled", message=str(exc)))
        except DcsError as exc:
            self._events.put(Event("error", message=one_line(str(exc))))
        except Exception as exc:  # a solver or plotting failure must not reach MAVProxy
            self._events.put(Event("error", message=one_line(f"{type(exc).__name__}: {exc}")))
        else:
            self._events.put(Event("done", result=result))


def one_line(text: str) -> str:
    """``text`` on one line (multi-line messages joined with ``; ``)."""
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())
