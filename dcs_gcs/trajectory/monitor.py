"""Watching IPOPT while it solves: progress, caps and interrupts at every iteration.

Every built solver has an :class:`IterationCallback` (IPOPT's intermediate callback). At
each iteration it asks the optimiser's :class:`Monitor`, which counts the iteration against
the current :class:`Budget` (an ordering's limits on wall time and iterations, over all
its solves), reports progress, and stops the solve when a cap is reached, when the progress
callback raised (e.g. :class:`~dcs_gcs.errors.Cancelled`) or when an interrupt was recorded
(:mod:`dcs_gcs.interrupt`). After the solve, :meth:`Monitor.check` raises what stopped it:
:class:`SolveLimitReached`, the progress callback's exception, or ``KeyboardInterrupt``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca

from dcs_gcs import interrupt
from dcs_gcs.errors import DcsError


class SolveLimitReached(DcsError):
    """An ordering's solves reached ``planner.max_seconds_per_order`` or
    ``planner.max_iterations``."""

    exit_code = 4


@dataclass
class Budget:
    """One ordering's limits (None: no limit) and what its solves have used.

    ``progress(iterations, seconds)`` is called at every IPOPT iteration (it may raise to
    stop the work).
    """

    seconds: float | None = None
    iterations: int | None = None
    progress: Callable[[int, float], None] | None = None
    started: float = field(default_factory=time.perf_counter)
    used: int = 0

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def exceeded(self) -> str | None:
        """Why the budget is spent, or None."""
        if self.seconds is not None and self.elapsed > self.seconds:
            return (
                f"max_seconds_per_order = {self.seconds:g} s reached after "
                f"{self.used} IPOPT iterations"
            )
        if self.iterations is not None and self.used >= self.iterations:
            return f"max_iterations = {self.iterations} reached after {self.elapsed:.1f} s"
        return None


class Monitor:
    """The state the iteration callbacks of one optimiser share (see the module doc)."""

    def __init__(self) -> None:
        self.budget: Budget | None = None
        self._stop: BaseException | None = None

    def iteration(self) -> bool:
        """Count one IPOPT iteration; True: stop the solve."""
        if self._stop is not None:
            return True
        if interrupt.requested():
            self._stop = KeyboardInterrupt("interrupted")
            return True
        budget = self.budget
        if budget is None:
            return False
        budget.used += 1
        try:
            if budget.progress is not None:
                budget.progress(budget.used, budget.elapsed)
        except BaseException as exc:  # raised again by check(), after IPOPT returned
            self._stop = exc
            return True
        reason = budget.exceeded()
        if reason is not None:
            self._stop = SolveLimitReached(reason)
            return True
        return False

    def check(self) -> None:
        """Raise what stopped the last solve (if anything), or a recorded interrupt."""
        stop, self._stop = self._stop, None
        if stop is not None:
            raise stop
        interrupt.check()


class IterationCallback(ca.Callback):
    """IPOPT's intermediate callback for a solver with ``n_x`` variables, ``n_g`` rows and
    ``n_p`` parameters: asks the :class:`Monitor` whether to go on."""

    def __init__(self, monitor: Monitor, n_x: int, n_g: int, n_p: int):
        ca.Callback.__init__(self)
        self.monitor = monitor
        self._sizes = {"x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "f": 1, "lam_p": n_p}
        self.construct("iteration", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg):
        return [1 if self.monitor.iteration() else 0]
