"""Ctrl-C and SIGTERM that end long work promptly, also inside a native solver.

Python runs a signal handler only between bytecodes, and CasADi catches the
``KeyboardInterrupt`` such a handler raises inside IPOPT's callbacks (it logs a warning and
the solve goes on). So a signal is also *recorded*: :func:`requested` tells long-running
native work (the trajectory NLP's iteration callback, :func:`check` after every solve) to
stop, whoever consumed the exception.

Commands wrap their work in :func:`signals_interrupt`; SIGTERM then behaves like Ctrl-C
(``KeyboardInterrupt``, exit code 130 in the CLI).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

_requested = threading.Event()


def request() -> None:
    """Record an interrupt (a signal handler calls this before raising)."""
    _requested.set()


def requested() -> bool:
    """True once an interrupt was recorded (until :func:`clear`)."""
    return _requested.is_set()


def clear() -> None:
    _requested.clear()


def check() -> None:
    """Raise ``KeyboardInterrupt`` if an interrupt was recorded."""
    if _requested.is_set():
        raise KeyboardInterrupt("interrupted")


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """Within the block (main thread only), SIGINT and SIGTERM record an interrupt and raise
    ``KeyboardInterrupt``; the previous handlers come back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        request()
        raise KeyboardInterrupt(f"signal {signum}")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        clear()
