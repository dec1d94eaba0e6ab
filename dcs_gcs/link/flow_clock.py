"""The vehicle's flow clock as the ground station sees it: what flow time it is on the
vehicle, whether a flight starts on the plan's time, and how far ahead or behind schedule it
is.

:class:`VehicleFlowClock` reads the vehicle's reports (:mod:`dcs_gcs.flow.clock`:
NAMED_VALUE_FLOAT ``FLOW_T`` / ``FLOW_RATE``, NAMED_VALUE_INT ``FLOW_EPOCH``) and its
SYSTEM_TIME, from a live link or a log, and maps any vehicle second to the *plan's* flow time
(through the two epochs when both are known: a vehicle whose flow time 0 is another UTC moment
than the plan's is converted, not trusted). A vehicle without a flow clock (a real autopilot)
is on UTC when the plan has an epoch (SYSTEM_TIME, else this computer's clock), and on no
clock at all otherwise: the plan's ``t0`` is then the moment the flight starts.

:func:`check_start` compares the flow time at the start with the plan's ``t0``
(:class:`StartCheck`: on time within ``mission.start_tolerance`` seconds, else late or
early, with what can be done: wait for the scheduled start while the clock runs, or re-time
the plan to the flow time at the start). :class:`FlightClock` follows a flight: the flow time
now, the plan's window and the arrival at each sensing waypoint against the plan's schedule
(:class:`FlowClockStatus`, what the TUI, ``fly`` and ``dcs status`` show).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dcs_gcs.errors import InfeasibleError
from dcs_gcs.flow.clock import FLOW_EPOCH, FLOW_RATE, FLOW_TIME, FlowClock
from dcs_gcs.link.offboard import VehicleClock
from dcs_gcs.plan import Plan

#: Messages the flow clock is read from.
CLOCK_MESSAGES = ("NAMED_VALUE_FLOAT", "NAMED_VALUE_INT", "SYSTEM_TIME")
#: Where the flow time at the start comes from (:attr:`StartCheck.source`).
CLOCK_SOURCES = ("vehicle", "utc", "start")
#: Wall seconds after the check a re-timed plan starts on a clock that runs (re-timing and
#: uploading take at most that long; a held clock starts where it is held).
RETIME_MARGIN = 20.0


def _name(msg: Any) -> str:
    name = msg.name
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    return str(name).rstrip("\x00").strip()


class VehicleFlowClock:
    """The vehicle's flow clock from its messages (see the module docstring).

    ``plan_clock`` is the plan's :class:`~dcs_gcs.flow.clock.FlowClock` (its epoch converts
    the vehicle's flow time to the plan's); ``source`` the vehicle's (system, component)
    (None: any). Feed it with :meth:`add`; thread-safe.
    """

    def __init__(
        self, plan_clock: FlowClock | None = None, source: tuple[int, int] | None = (1, 1)
    ):
        self.plan_clock = plan_clock or FlowClock()
        self.source = None if source is None else tuple(source)
        self._lock = threading.Lock()
        self._reports: list[tuple[float, float, float]] = []  # (s, vehicle flow t, rate)
        self._pending: dict[float, dict[str, float]] = {}
        self._utc: list[tuple[float, float]] = []  # (s, unix seconds)
        self.epoch: float | None = None  # the vehicle's, Unix seconds of its flow time 0
        self.latest_stamp: float | None = None  # the vehicle's latest time_boot_ms, s
        self.reported = threading.Event()  # set at the first report
        self.vehicle_clock = VehicleClock()  # its time_boot_ms against the wall clock

    def add(self, msg: Any) -> None:
        """Take one message (others than the vehicle's clock messages only stamp the time)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.source is not None and src != self.source:
            return
        stamp = getattr(msg, "time_boot_ms", None)
        kind = msg.get_type()
        with self._lock:
            if stamp is not None:
                self.latest_stamp = stamp * 1e-3
                self.vehicle_clock.add(self.latest_stamp)
            if kind == "NAMED_VALUE_FLOAT":
                name = _name(msg)
                if name in (FLOW_TIME, FLOW_RATE):
                    self._take(msg.time_boot_ms * 1e-3, name, float(msg.value))
            elif kind == "NAMED_VALUE_INT" and _name(msg) == FLOW_EPOCH:
                self.epoch = float(msg.value)
            elif kind == "SYSTEM_TIME" and msg.time_unix_usec > 0:
                self._utc.append((msg.time_boot_ms * 1e-3, msg.time_unix_usec * 1e-6))

    def _take(self, s: float, name: str, value: float) -> None:
        entry = self._pending.setdefault(s, {})
        entry[name] = value
        if len(entry) == 2:
            del self._pending[s]
            rows = self._reports
            if rows and s < rows[-1][0] - 1.0:
                rows.clear()  # the vehicle rebooted
            rows.append((s, entry[FLOW_TIME], entry[FLOW_RATE]))
            self.reported.set()
            for old in [k for k in self._pending if k < s]:
                del self._pending[old]

    # ------------------------------------------------------------------ reading it
    @property
    def known(self) -> bool:
        """Whether the vehicle reports a flow clock."""
        with self._lock:
            return bool(self._reports)

    @property
    def speedup(self) -> float:
        """Vehicle seconds per wall second (1.0 until it can be told)."""
        return self.vehicle_clock.rate if self.vehicle_clock.ready else 1.0

    @property
    def has_utc(self) -> bool:
        """Whether the vehicle sent its UTC (SYSTEM_TIME)."""
        with self._lock:
            return bool(self._utc)

    @property
    def offset(self) -> float:
        """Plan flow time minus vehicle flow time (0 unless both epochs are known)."""
        plan_epoch = self.plan_clock.epoch_seconds
        if self.epoch is None or plan_epoch is None:
            return 0.0
        return (self.epoch - plan_epoch) / self.plan_clock.time_scale

    def reports(self) -> list[tuple[float, float, float]]:
        """``(vehicle seconds, vehicle flow time, rate)`` as reported."""
        with self._lock:
            return list(self._reports)

    def flow_times(self, seconds: Any) -> tuple[np.ndarray, np.ndarray]:
        """The plan's flow time at vehicle ``seconds`` and whether the clock was held then
        (before the first report: the first report's rate backwards). ValueError if the
        vehicle reported no flow clock."""
        rows = np.array(self.reports(), dtype=float).reshape(-1, 3)
        if not rows.size:
            raise ValueError("the vehicle reported no flow clock")
        s = np.asarray(seconds, dtype=float)
        k = np.clip(np.searchsorted(rows[:, 0], s, side="right") - 1, 0, len(rows) - 1)
        t = rows[k, 1] + rows[k, 2] * (s - rows[k, 0])
        return t + self.offset, rows[k, 2] == 0

    def utc_at(self, s: float) -> float | None:
        """The vehicle's UTC (Unix seconds) at vehicle second ``s`` (its latest SYSTEM_TIME
        before ``s``, or the first), None without one."""
        with self._lock:
            pairs = list(self._utc)
        if not pairs:
            return None
        stamps = [p[0] for p in pairs]
        k = max(0, int(np.searchsorted(stamps, s, side="right")) - 1)
        s_k, unix = pairs[k]
        return unix + (s - s_k)

    def now(self) -> tuple[float, float, bool] | None:
        """``(plan flow time, rate, held)`` at the vehicle's latest stamp, None unknown."""
        with self._lock:
            if not self._reports:
                return None
            s, t, rate = self._reports[-1]
            latest = self.latest_stamp if self.latest_stamp is not None else s
        return t + rate * max(latest - s, 0.0) + self.offset, rate, rate == 0

    def breakpoints(self) -> list[tuple[float, float, float]]:
        """The reports where the rate changed (first, each change, last): the whole mapping
        in a few rows (the flight's sidecar keeps them)."""
        rows = self.reports()
        keep = [r for i, r in enumerate(rows) if i == 0 or r[2] != rows[i - 1][2]]
        if rows and rows[-1] is not keep[-1]:
            keep.append(rows[-1])
        return keep


# --------------------------------------------------------------------------- the start
@dataclass(frozen=True)
class StartCheck:
    """The flow time at the start against the plan's ``t0`` (see :func:`check_start`).

    ``at_start`` the (plan's) flow time at the start, ``offset`` how late (> 0) or early
    (< 0) that is in seconds (flow time times ``time_scale``), ``tolerance`` seconds;
    ``source`` one of :data:`CLOCK_SOURCES`; ``held`` the vehicle's clock waits for the
    start (waiting cannot help, re-timing to ``at_start`` can); ``rate`` plan flow-time
    units per vehicle second while it runs; ``utc`` the UTC of ``at_start`` when known;
    ``notes`` what the operator should know (an epoch the vehicle lacks, ...);
    ``speedup`` vehicle seconds per wall second (a simulation's speed-up).
    """

    t0: float
    at_start: float
    offset: float
    tolerance: float
    source: str
    held: bool = False
    rate: float = 0.0
    time_scale: float = 1.0
    utc: str | None = None
    notes: tuple[str, ...] = ()
    speedup: float = 1.0

    @property
    def on_time(self) -> bool:
        return abs(self.offset) <= self.tolerance

    @property
    def late(self) -> bool:
        return self.offset > self.tolerance

    @property
    def early(self) -> bool:
        return self.offset < -self.tolerance

    @property
    def can_wait(self) -> bool:
        """Early on a running clock: waiting brings the scheduled start."""
        return self.early and not self.held and self.rate > 0

    @property
    def wait_seconds(self) -> float:
        """Vehicle seconds until the clock reaches ``t0`` (0 unless :attr:`can_wait`)."""
        return (self.t0 - self.at_start) / self.rate if self.can_wait else 0.0

    def retime_target(self, margin: float) -> float:
        """The ``t0`` to re-time to, for a start ``margin`` wall seconds from now: where a
        held clock waits, else the flow time then (re-timing and uploading take time)."""
        if self.held or self.rate <= 0:
            return self.at_start
        return self.at_start + self.rate * self.speedup * margin

    def describe(self) -> str:
        """One line: the flow time at the start, the plan's t0, the offset."""
        where = {
            "vehicle": "the vehicle's flow clock",
            "utc": "UTC",
            "start": "the start (the plan has no epoch)",
        }[self.source]
        clock = " (held until the start)" if self.held else ""
        utc = f" = {self.utc}" if self.utc else ""
        if self.on_time:
            verdict = f"on time ({self.offset:+.1f} s, tolerance {self.tolerance:g} s)"
        else:
            verdict = (
                f"{abs(self.offset):.1f} s {'late' if self.late else 'early'} "
                f"(tolerance {self.tolerance:g} s)"
            )
        return (
            f"flow time at the start {self.at_start:.6g}{utc} by {where}{clock}, plan t0 "
            f"{self.t0:.6g}: {verdict}"
        )

    def options(self) -> str:
        """What can be done about an off-schedule start, as a sentence."""
        ways = []
        if self.can_wait:
            ways.append(f"wait {self.wait_seconds:.1f} s (vehicle time) for the scheduled start")
        ways.append(f"re-time the plan to t0 = {self.at_start:.6g}")
        return "; or ".join(ways)

    def to_dict(self) -> dict[str, Any]:
        return {
            "t0": self.t0,
            "at_start": self.at_start,
            "offset": self.offset,
            "tolerance": self.tolerance,
            "source": self.source,
            "held": self.held,
            "on_time": self.on_time,
            "utc": self.utc,
            "notes": list(self.notes),
        }


class OffSchedule(InfeasibleError):
    """A flight that would start off the plan's time (exit code 4); ``check`` says by how
    much and what could be done."""

    def __init__(self, check: StartCheck, why: str = ""):
        self.check = check
        text = f"{why}: " if why else ""
        super().__init__(f"{text}{check.describe()}; refused (nothing started): {check.options()}")


def check_start(
    plan: Plan,
    clock: VehicleFlowClock,
    *,
    lead: float = 0.0,
    tolerance: float | None = None,
    now: float | None = None,
    speedup: float | None = None,
) -> StartCheck:
    """Whether a flight of ``plan`` that starts ``lead`` vehicle seconds from now (vehicle
    second ``now``; default its latest stamp) starts on the plan's time.

    The flow time at the start is the vehicle's (:class:`VehicleFlowClock`; a held clock
    starts where it is held), else, for a plan with an epoch, the UTC's (the vehicle's
    SYSTEM_TIME, else this computer's clock); a plan without an epoch on a vehicle without
    a flow clock starts on time by definition (its epoch is the moment of the start).
    ``tolerance`` seconds (default ``mission.start_tolerance``); ``speedup`` the vehicle
    clock's rate against the wall clock (default: as measured from its stamps).
    """
    t0 = plan.window[0]
    pc = plan.clock
    tol = float(plan.spec.mission.start_tolerance if tolerance is None else tolerance)
    notes: list[str] = []
    reading = clock.now()
    if reading is not None:
        flow_now, rate, held = reading
        at_start = flow_now + rate * lead
        source = "vehicle"
        if pc.has_epoch and clock.epoch is None:
            notes.append(
                "the vehicle reports no epoch: its flow time is taken to be the plan's "
                f"(flow time 0 = {pc.epoch})"
            )
    elif pc.has_epoch:
        stamp = clock.latest_stamp if now is None else now
        unix = None if stamp is None else clock.utc_at(stamp)
        if unix is None:
            unix = time.time()
            notes.append("the vehicle reports no UTC (SYSTEM_TIME): this computer's clock used")
        rate, held, source = 1.0 / pc.time_scale, False, "utc"
        at_start = pc.flow_time(unix + lead)
    else:
        at_start, rate, held, source = t0, 0.0, False, "start"
    offset = (at_start - t0) * pc.time_scale
    return StartCheck(
        t0, at_start, offset, tol, source, held, rate, pc.time_scale, pc.utc_text(at_start),
        tuple(notes), float(clock.speedup if speedup is None else speedup),
    )  # fmt: skip


# --------------------------------------------------------------------------- the flight
_ACTIVE = 3  # MISSION_CURRENT.mission_state MISSION_STATE_ACTIVE


@dataclass(frozen=True)
class Arrival:
    """A sensing waypoint reached: its visit number (1-based), the planned and the actual
    flow time, and ``behind`` seconds behind schedule (< 0: ahead)."""

    waypoint: int
    planned: float
    actual: float
    behind: float

    def text(self) -> str:
        way = "behind" if self.behind >= 0 else "ahead"
        return (
            f"waypoint {self.waypoint} at flow time {self.actual:.6g} (planned "
            f"{self.planned:.6g}): {abs(self.behind):.1f} s {way}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "waypoint": self.waypoint,
            "planned": self.planned,
            "actual": self.actual,
            "behind": self.behind,
        }


@dataclass(frozen=True)
class FlowClockStatus:
    """What to show of the flow clock: the flow time now (plan's; None unknown) and
    whether the vehicle holds it, where it comes from (:data:`CLOCK_SOURCES`, or ``""``),
    its UTC, the plan's window and the last sensing waypoint reached against the schedule."""

    flow_time: float | None = None
    held: bool = False
    source: str = ""
    utc: str | None = None
    window: tuple[float, float] | None = None
    last: Arrival | None = None
    arrivals: tuple[Arrival, ...] = field(default_factory=tuple)

    def line(self) -> str:
        """``flow t 3.42 (held) | plan 0-4.74 | wp 2: 0.8 s behind``."""
        if self.flow_time is None:
            now = "flow t -" if self.source != "start" else "flow t: starts with the flight"
        else:
            now = f"flow t {self.flow_time:.6g}" + (" (held)" if self.held else "")
        parts = [now]
        if self.window is not None:
            parts.append(f"plan {self.window[0]:.6g}-{self.window[1]:.6g}")
        if self.last is not None:
            a = self.last
            parts.append(
                f"wp {a.waypoint}: {abs(a.behind):.1f} s {'behind' if a.behind >= 0 else 'ahead'}"
            )
        return " | ".join(parts)


class FlightClock:
    """Follow a flight's flow clock and schedule (see the module docstring).

    Feed it every message from the vehicle (:meth:`add`); :meth:`set_plan` gives the plan
    (and, flying a mission, its :class:`~dcs_gcs.mission.items.Mission`: sensing waypoints
    are reached when the vehicle says so, MISSION_ITEM_REACHED, or when an active mission's
    MISSION_CURRENT has moved past them (a REACHED lost on a busy link); without one, when it
    comes within the spec's acceptance radius of the next). Thread-safe.
    """

    def __init__(
        self, plan: Plan | None = None, mission: Any = None, source: tuple[int, int] = (1, 1)
    ):
        self.source = tuple(source)
        self._lock = threading.Lock()
        self.clock = VehicleFlowClock(source=self.source)
        self.plan: Plan | None = None
        self._sensing: list[int] = []
        self.arrivals: list[Arrival] = []
        if plan is not None:
            self.set_plan(plan, mission)

    def set_plan(self, plan: Plan | None, mission: Any = None) -> None:
        """Follow ``plan`` (its arrivals start afresh)."""
        with self._lock:
            self.plan = plan
            self._sensing = list(mission.sensing_seq) if mission is not None else []
            self.arrivals = []
            self.clock.plan_clock = plan.clock if plan is not None else FlowClock()

    def add(self, msg: Any) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.source:
            return
        self.clock.add(msg)
        kind = msg.get_type()
        if kind == "MISSION_ITEM_REACHED":
            with self._lock:
                if msg.seq in self._sensing:
                    self._arrive(self._sensing.index(msg.seq))
        elif kind == "MISSION_CURRENT" and getattr(msg, "mission_state", 0) == _ACTIVE:
            with self._lock:
                k = len(self.arrivals)
                while k < len(self._sensing) and msg.seq > self._sensing[k]:
                    self._arrive(k)
                    if len(self.arrivals) == k:
                        break
                    k += 1
        elif kind == "GLOBAL_POSITION_INT":
            with self._lock:
                if self.plan is not None and not self._sensing:
                    self._near(msg)

    def _near(self, msg: Any) -> None:
        plan = self.plan
        k = len(self.arrivals)
        points = plan.ordered_waypoints
        if k >= len(points):
            return
        geo = plan.spec.geo
        x, y = geo.geodetic_to_domain(msg.lat * 1e-7, msg.lon * 1e-7)
        metres = float(np.hypot(float(x) - points[k, 0], float(y) - points[k, 1]))
        if metres * geo.length_scale <= plan.spec.mission.acceptance_radius:
            self._arrive(k)

    def _arrive(self, k: int) -> None:
        """Sensing waypoint ``k`` (0-based, visiting order) reached at the latest stamp."""
        plan = self.plan
        if plan is None or k != len(self.arrivals) or self.clock.latest_stamp is None:
            return
        actual = self.flow_time_at(self.clock.latest_stamp)
        if actual is None:
            return
        planned = float(plan.schedule[k + 1])
        behind = (actual - planned) * plan.clock.time_scale
        self.arrivals.append(Arrival(k + 1, planned, actual, behind))

    def flow_time_at(self, s: float) -> float | None:
        """The plan's flow time at vehicle second ``s`` (the vehicle's clock, else UTC with
        the plan's epoch); None when neither is known."""
        if self.clock.known:
            return float(self.clock.flow_times([s])[0][0])
        plan = self.plan
        if plan is not None and plan.clock.has_epoch:
            unix = self.clock.utc_at(s)
            return plan.clock.flow_time(time.time() if unix is None else unix)
        return None

    def status(self) -> FlowClockStatus:
        with self._lock:
            plan, arrivals = self.plan, tuple(self.arrivals)
        reading = self.clock.now()
        held, source = False, ""
        if reading is not None:
            flow, _, held = reading
            source = "vehicle"
        elif plan is not None and plan.clock.has_epoch and self.clock.latest_stamp is not None:
            flow, source = self.flow_time_at(self.clock.latest_stamp), "utc"
        else:
            flow = None
            source = "start" if plan is not None else ""
        utc = None if flow is None or plan is None else plan.clock.utc_text(flow)
        return FlowClockStatus(
            flow_time=flow,
            held=bool(held),
            source=source,
            utc=utc,
            window=None if plan is None else plan.window,
            last=arrivals[-1] if arrivals else None,
            arrivals=arrivals,
        )
