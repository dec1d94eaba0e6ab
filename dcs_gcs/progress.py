"""Progress reporting shared by the library, the CLI and the TUI.

Long-running library calls take an optional ``progress`` callable, called as
``progress(done, total, label)``. A callback may raise :class:`dcs_gcs.errors.Cancelled`
to abort the work.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

#: ``progress(done, total, label)``; ``done`` may be fractional (within a step).
ProgressFn = Callable[[float, int, str], None]


def report(progress: ProgressFn | None, done: float, total: int, label: str = "") -> None:
    """Call ``progress`` if one was given."""
    if progress is not None:
        progress(done, total, label)


class ProgressBar:
    """A one-line text progress bar on stderr, for the CLI.

    Draws only on a terminal (or when ``force``); redraws at most every 0.1 s; ``width``
    characters of bar, ``label_width`` of label. With ``lines``, a stream that is not a
    terminal gets a line per step instead (when the whole part of ``done`` changes) and one
    every ``every`` seconds in between, so that piped output of long work shows it is alive.
    ``done`` may be fractional (progress within a step). Use as a context manager and pass
    the instance as a ``progress`` callback.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        width: int = 30,
        force: bool = False,
        lines: bool = False,
        every: float = 10.0,
        label_width: int = 30,
    ):
        self.stream = stream or sys.stderr
        self.width = width
        self.label_width = label_width
        self.enabled = force or self.stream.isatty()
        self.lines = lines and not self.enabled
        self.every = every
        self._last = 0.0
        self._start = time.perf_counter()
        self._drawn = False
        self._step: int | None = None

    def __call__(self, done: float, total: int, label: str = "") -> None:
        now = time.perf_counter()
        elapsed = now - self._start
        if self.lines:
            step = int(done)
            if step != self._step or now - self._last >= self.every:
                self._step, self._last = step, now
                self.stream.write(f"[{step}/{total}] {label} ({elapsed:.1f} s)\n")
                self.stream.flush()
            return
        if not self.enabled:
            return
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        frac = 0.0 if total <= 0 else min(1.0, done / total)
        filled = round(frac * self.width)
        bar = "#" * filled + "-" * (self.width - filled)
        w = self.label_width
        self.stream.write(f"\r[{bar}] {int(done)}/{total} {label[:w]:<{w}} {elapsed:6.1f}s")
        self.stream.flush()
        self._drawn = True

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
