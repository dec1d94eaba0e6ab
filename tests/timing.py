"""Time in the tests: waits on conditions, and the slack an upper bound on elapsed time gets.

A timeout cannot fire early, so lower bounds are exact; how late the woken thread runs is the
scheduler's business, so an upper bound is the stated bound plus :data:`LATE`. That still
catches what the bounds are for (a timeout of the wrong size, a wait that never ends) without
failing on a machine with both cores busy.
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: Seconds a busy machine may take to run a thread after its timeout or event.
LATE = 3.0


def wait_until(ready: Callable[[], object], timeout: float = 10.0, what: str = "the condition"):
    """Poll ``ready()`` until it is true (returned) or ``timeout`` s pass (AssertionError)."""
    deadline = time.monotonic() + timeout
    while not (value := ready()):
        assert time.monotonic() < deadline, f"{what} did not happen within {timeout} s"
        time.sleep(0.01)
    return value
