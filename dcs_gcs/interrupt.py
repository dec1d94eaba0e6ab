"""Ctrl-C and SIGTERM that end long work promptly, also inside a native solver.

Python runs a signal handler only between bytecodes, and CasADi catches the
``KeyboardInterrupt`` such a handler raises inside IPOPT's callbacks (it logs a warning and
the solve goes on). So a signal is *recorded* (:func:`request`), and within
:func:`deferred` (around a native solve) the handler raises nothing: the solver's iteration
callback sees :func:`requested` and stops, and :func:`check` raises ``KeyboardInterrupt``
once the solver has returned.

Commands wrap their work in :func:`signals_interrupt`; SIGTERM then behaves like Ctrl-C
(``KeyboardInterrupt``, exit code 130 in the CLI).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

_requested = threading.Event()
_deferred = [0]


def request() -> None:
    """Record an interrupt (a signal handler calls this before raising)."""
    _requested.set()


def requested() -> bool:
    """True once an interrupt was recorded (until :func:`clear`)."""
    return _requested.is_set()


def clear() -> None:
    _requested.clear()


def interrupted(signum: int) -> None:
    """What a signal handler does: record the interrupt and raise ``KeyboardInterrupt``,
    unless within :func:`deferred`."""
    request()
    if not _deferred[0]:
        raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block a signal is only recorded: for native code that would swallow the
    exception (the caller polls :func:`requested` and calls :func:`check` afterwards)."""
    _deferred[0] += 1
    try:
        yield
    finally:
        _deferred[0] -= 1


def check() -> None:
    """Raise ``KeyboardInterrupt`` if an interrupt was recorded."""
    if _requested.is_set():
        raise KeyboardInterrupt("interrupted")


@contextlib.contextmanager
def handling(handler: Callable[[int, Any], None]) -> Iterator[None]:
    """Within the block (main thread only: elsewhere nothing changes) ``handler`` handles
    SIGINT and SIGTERM; the previous handlers come back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """Within the block SIGINT and SIGTERM record an interrupt and raise
    ``KeyboardInterrupt`` (see :func:`interrupted`)."""
    try:
        with handling(lambda signum, frame: interrupted(signum)):
            yield
    finally:
        clear()
