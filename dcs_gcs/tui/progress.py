"""Progress from a worker thread to the UI, at a rate the UI can draw.

A worker that posted a message for every step of a fast loop (every item of a mission
upload) kept the event loop drawing: the thread it served then waited for the interpreter
lock at every round trip, and a 92-item upload took 20 times as long as from the CLI.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from textual.message import Message

#: Seconds between two progress messages of one stage.
INTERVAL = 0.1


class PostedProgress:
    """A ``progress(done, total, label)`` callback that posts ``make(done, total, label)``
    to ``target`` (a widget) at most every ``interval`` seconds (default :data:`INTERVAL`,
    read when it is made), and always at the end of a
    stage (``done >= total``), so that the last state is always shown. Thread-safe as far as
    one worker calls it (``post_message`` is)."""

    def __init__(
        self,
        target,
        make: Callable[[float, int, str], Message],
        interval: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.target = target
        self.make = make
        self.interval = INTERVAL if interval is None else interval
        self.clock = clock
        self.posted = 0
        self._last = -float("inf")

    def __call__(self, done: float, total: int, label: str = "") -> None:
        now = self.clock()
        if done < total and now - self._last < self.interval:
            return
        self._last = now
        self.posted += 1
        self.target.post_message(self.make(done, total, label))
