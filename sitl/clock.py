"""The simulation clock: fixed physics steps, paced against the wall clock by a speed-up.

Every duration inside the vehicle (hold times, the offboard stream-loss timeout, mission
protocol timeouts, telemetry intervals, link latency) is measured on this clock, so that at
``--speedup K`` all of them scale together, as PX4 SITL does with its speed factor. Clients
that keep their own timers must scale them too; the vehicle publishes its clock as
``time_boot_ms`` (SYSTEM_TIME and every timestamped message).
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: Most physics steps per wall-clock second in free-running mode; above it steps get longer.
MAX_WALL_STEP_RATE = 1000.0
#: How far (wall seconds) the loop may fall behind before free-running time slips.
MAX_LAG = 0.2
#: A late loop catches up at most this many times faster than ``speedup`` (no bursts, so that
#: protocol timeouts never pass much faster than a client on the wall clock can answer).
CATCH_UP = 4.0


class SimClock:
    """Simulation time ``now = steps * dt`` in seconds since start (exact, no drift)."""

    def __init__(self, dt: float):
        if not dt > 0:
            raise ValueError(f"step must be positive, got {dt}")
        self.dt = float(dt)
        self.steps = 0

    @property
    def now(self) -> float:
        return self.steps * self.dt

    @property
    def time_boot_ms(self) -> int:
        return round(self.steps * self.dt * 1000.0)

    @property
    def time_usec(self) -> int:
        return round(self.steps * self.dt * 1e6)

    def tick(self) -> None:
        self.steps += 1


def physics_step(rate: float, speedup: float, lockstep: bool) -> float:
    """Physics step in simulation seconds.

    ``1 / rate``, except in free-running mode at high speed-up, where the step grows so that
    at most :data:`MAX_WALL_STEP_RATE` steps run per wall second. Lockstep keeps ``1 / rate``.
    """
    if not rate > 0:
        raise ValueError(f"physics rate must be positive, got {rate}")
    dt = 1.0 / rate
    if not lockstep:
        dt = max(dt, speedup / MAX_WALL_STEP_RATE)
    return dt


class Pacer:
    """Maps simulation time to wall deadlines at ``speedup`` times real time.

    A late loop catches up at :data:`CATCH_UP` times the speed-up, never in a burst.
    Free-running (``lockstep=False``): when the loop falls more than :data:`MAX_LAG` wall
    seconds behind (a loaded host), the clock slips (simulation time runs slower than
    requested); ``slips`` counts it. Lockstep never slips: simulation time stays exactly
    ``speedup`` times wall time on average. ``clock`` is the wall clock (seconds).
    """

    def __init__(
        self,
        speedup: float,
        lockstep: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = float(speedup)
        self.lockstep = lockstep
        self.slips = 0
        self._clock = clock
        self._wall0 = clock()
        self._sim0 = 0.0
        self._last_step = -float("inf")

    def anchor(self, sim_now: float) -> None:
        """Declare that simulation time ``sim_now`` is now."""
        self._wall0 = self._clock()
        self._sim0 = sim_now

    def deadline(self, sim_t: float) -> float:
        """Wall (``clock``) time at which simulation time ``sim_t`` is due."""
        return self._wall0 + (sim_t - self._sim0) / self.speedup

    def next_step(self, sim_t: float, dt: float) -> float:
        """Wall deadline of the step that ends at ``sim_t`` (``dt`` long), catch-up limited."""
        return max(self.deadline(sim_t), self._last_step + dt / (CATCH_UP * self.speedup))

    def step_started(self) -> None:
        """Record that a step is starting now."""
        self._last_step = self._clock()

    def check_lag(self, sim_now: float) -> None:
        """Slip the clock if the loop is too far behind (free-running mode only)."""
        if self.lockstep:
            return
        if self._clock() - self.deadline(sim_now) > MAX_LAG:
            self.slips += 1
            self.anchor(sim_now)


#: How the vehicle's flow clock starts: ``held`` (frozen at its t0 until the mission or the
#: offboard stream starts) or ``free`` (running from boot).
FLOW_CLOCK_MODES = ("held", "free")


class FlowClock:
    """The vehicle's flow clock: the flow time of each simulation second.

    ``held`` (the default): flow time ``t0`` until :meth:`release` at simulation second
    ``s_r``, then ``t0 + (s - s_r) / time_scale``, so that connecting and uploading cost no
    flow time; ``free``: ``t0 + s / time_scale`` from boot. ``epoch`` is the UTC (Unix
    seconds) of flow time 0 in the vehicle's world, or None.
    """

    def __init__(
        self, t0: float, time_scale: float, mode: str = "held", epoch: float | None = None
    ):
        if mode not in FLOW_CLOCK_MODES:
            raise ValueError(f"flow clock must be one of {FLOW_CLOCK_MODES}, got {mode!r}")
        if not time_scale > 0:
            raise ValueError(f"time scale must be positive, got {time_scale}")
        self.t0 = float(t0)
        self.time_scale = float(time_scale)
        self.mode = mode
        self.epoch = epoch
        self.released_at: float | None = 0.0 if mode == "free" else None

    @property
    def held(self) -> bool:
        return self.released_at is None

    @property
    def rate(self) -> float:
        """Flow-time units per simulation second (0 while held)."""
        return 0.0 if self.held else 1.0 / self.time_scale

    def flow_time(self, sim_t: float) -> float:
        """Flow time at simulation second ``sim_t``."""
        if self.released_at is None or sim_t <= self.released_at:
            return self.t0
        return self.t0 + (sim_t - self.released_at) / self.time_scale

    def release(self, sim_t: float) -> bool:
        """Start a held clock at simulation second ``sim_t``; False if it runs already."""
        if not self.held:
            return False
        self.released_at = float(sim_t)
        return True
