"""Flow samples and the vehicle track, from a live link or from a ``.tlog``.

The vehicle's flow sensor reports WIND_COV (``wind_x`` north, ``wind_y`` east, m/s; no
MAVLink message carries water current), its position GLOBAL_POSITION_INT (preferred) or
LOCAL_POSITION_NED (assumed to be NED about the geo origin). :class:`SampleExtractor` turns
them into :class:`~dcs_gcs.flow.FlowSamples` (the reconstructor's input) and a
:class:`~dcs_gcs.flow.Track`, in flow time and domain units, through
:class:`~dcs_gcs.geo.GeoFrame` only; the sensor's own noise level (``var_horiz``, 1-STD m/s,
as the MAVLink message defines it) is kept too (:meth:`SampleExtractor.sensor_noise`).

Time: every stamp is the *vehicle's* clock (``WIND_COV.time_usec``, ``time_boot_ms``),
assumed to be one clock, in seconds since the vehicle started. Its flow time (``mapping``):

- ``"vehicle"``: the vehicle's own flow clock (NAMED_VALUE_FLOAT ``FLOW_T``/``FLOW_RATE``,
  :class:`~dcs_gcs.link.flow_clock.VehicleFlowClock`), converted to the plan's flow time
  through the epochs (``clock``, the plan's :class:`~dcs_gcs.flow.clock.FlowClock`); samples
  taken while that clock was *held* (the built-in SITL before the flight starts: the flow
  frozen, the vehicle moored) are no measurements of a moving flow and are left out
  (``held`` counts them);
- ``"utc"``: the vehicle's UTC (SYSTEM_TIME) through the plan's epoch;
- ``"origin"``: the vehicle's clock reads ``time_origin`` seconds (default 0: its start) at
  flow time ``t0`` (the plan's ``spec.trajectory.t0``), so a stamp ``s`` is flow time
  ``t0 + (s - time_origin) / time_scale``;
- ``"auto"`` (default): the first of these the messages allow
  (:attr:`SampleExtractor.mapping_used`).

Position of a sample: linear interpolation between the position fixes around its time
stamp, or, after the last fix, the last fix moved on by its velocity if it is at most
``max_age`` seconds old. Samples with no usable fix are dropped (``dropped`` counts them).

Messages whose values cannot be real are left out and counted (``rejected``): a non-finite
wind or local position, a latitude beyond 90 or a longitude beyond 180 degrees.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.flow.clock import FlowClock
from dcs_gcs.flow.measurements import FlowSamples, Track
from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.flow_clock import CLOCK_MESSAGES, VehicleFlowClock
from dcs_gcs.link.pump import MessagePump
from dcs_gcs.link.tlog import read_tlog

SAMPLE_MESSAGES = ("WIND_COV", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", *CLOCK_MESSAGES)
#: How stamps become flow time (see the module docstring).
MAPPINGS = ("auto", "vehicle", "utc", "origin")


class SampleExtractor:
    """Collect WIND_COV and position messages; :meth:`samples` and :meth:`track` convert.

    ``source`` is the (system, component) whose messages count (None: any); ``position`` is
    ``"auto"`` (GLOBAL_POSITION_INT if any arrived, else LOCAL_POSITION_NED), ``"global"`` or
    ``"local"``; ``clock`` the plan's flow clock and ``mapping`` how stamps become flow time
    (see the module docstring).
    """

    def __init__(
        self,
        geo: GeoFrame,
        *,
        t0: float = 0.0,
        time_origin: float = 0.0,
        source: tuple[int, int] | None = (1, 1),
        position: str = "auto",
        max_age: float = 1.0,
        clock: FlowClock | None = None,
        mapping: str = "auto",
    ):
        if position not in ("auto", "global", "local"):
            raise ValueError(f"position must be auto, global or local, got {position!r}")
        if mapping not in MAPPINGS:
            raise ValueError(f"mapping must be one of {MAPPINGS}, got {mapping!r}")
        self.geo = geo
        self.t0 = float(t0)
        self.time_origin = float(time_origin)
        self.source = source
        self.position = position
        self.max_age = float(max_age)
        self.mapping = mapping
        self.clock = VehicleFlowClock(clock or FlowClock(None, geo.time_scale), source)
        self._wind: list[tuple[float, float, float]] = []
        self._noise: list[float] = []
        self._global: list[tuple[float, float, float, float, float]] = []
        self._local: list[tuple[float, float, float, float, float]] = []
        self.dropped = 0
        self.rejected = 0
        self.held = 0

    def add(self, msg: Any) -> None:
        """Take one message (others than WIND_COV and the position messages are ignored)."""
        if self.source is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != tuple(
            self.source
        ):
            return
        kind = msg.get_type()
        if kind in CLOCK_MESSAGES:
            self.clock.add(msg)
        elif kind == "WIND_COV":
            row = (msg.time_usec * 1e-6, msg.wind_x, msg.wind_y)
            if self._real(row):
                self._wind.append(row)
                self._noise.append(msg.var_horiz)
        elif kind == "GLOBAL_POSITION_INT":
            fix = (msg.time_boot_ms * 1e-3, msg.lat * 1e-7, msg.lon * 1e-7)
            if abs(fix[1]) <= 90 and abs(fix[2]) <= 180:  # integers: finite
                self._global.append((*fix, msg.vx / 100, msg.vy / 100))
            else:
                self.rejected += 1
        elif kind == "LOCAL_POSITION_NED":
            row = (msg.time_boot_ms * 1e-3, msg.x, msg.y, msg.vx, msg.vy)
            if self._real(row):
                self._local.append(row)

    def _real(self, values: tuple[float, ...]) -> bool:
        """All ``values`` finite (else the message is counted in ``rejected``)."""
        if all(math.isfinite(v) for v in values):
            return True
        self.rejected += 1
        return False

    def __len__(self) -> int:
        return len(self._wind)

    def sensor_noise(self) -> float:
        """The sensor's noise as the vehicle reports it: the median WIND_COV ``var_horiz``
        (1-STD, m/s) in domain velocity units; 0.0 when it reports none (zero or invalid)."""
        noise = np.asarray(self._noise, dtype=float)
        noise = noise[np.isfinite(noise)]
        median = float(np.median(noise)) if noise.size else 0.0
        return median / self.geo.speed_scale if median > 0 else 0.0

    @property
    def mapping_used(self) -> str:
        """The mapping in force: ``mapping``, or for ``"auto"`` the vehicle's flow clock if it
        reported one, else UTC if the plan has an epoch and the vehicle a SYSTEM_TIME, else
        the time origin."""
        if self.mapping != "auto":
            return self.mapping
        if self.clock.known:
            return "vehicle"
        if self.clock.plan_clock.has_epoch and self.clock.has_utc:
            return "utc"
        return "origin"

    def _times(self, seconds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flow time of vehicle ``seconds`` and whether the vehicle's flow clock was held."""
        s = np.asarray(seconds, dtype=float)
        mapping = self.mapping_used
        if mapping == "vehicle":
            return self.clock.flow_times(s)
        held = np.zeros(s.shape, dtype=bool)
        if mapping == "utc":
            pc = self.clock.plan_clock
            unix = np.array([self.clock.utc_at(float(v)) for v in s.ravel()], dtype=float)
            if np.isnan(unix).any() or not pc.has_epoch:
                raise ValueError("UTC flow times need the plan's epoch and SYSTEM_TIME")
            return (unix.reshape(s.shape) - pc.epoch_seconds) / pc.time_scale, held
        return self.t0 + self.geo.to_flow_time(s - self.time_origin), held

    def flow_time(self, seconds: np.ndarray) -> np.ndarray:
        """Vehicle seconds -> flow time (see the module docstring)."""
        return self._times(seconds)[0]

    def _fixes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position fixes as (seconds, north, east, v_north, v_east), sorted, one per stamp."""
        use_global = self.position == "global" or (self.position == "auto" and self._global)
        rows = np.array(self._global if use_global else self._local, dtype=float).reshape(-1, 5)
        if use_global and rows.size:
            north, east, _ = self.geo.geodetic_to_ned(rows[:, 1], rows[:, 2])
            rows[:, 1], rows[:, 2] = north, east
        order = np.argsort(rows[:, 0], kind="stable")
        rows = rows[order]
        keep = np.append(np.diff(rows[:, 0]) > 0, True)[: len(rows)]  # last of equal stamps
        rows = rows[keep]
        return rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4]

    def track(self) -> Track:
        """The fixes in flow time (the mapping in force)."""
        s, north, east, _, _ = self._fixes()
        x, y = self.geo.ned_to_domain(north, east)
        return Track(self.flow_time(s), np.asarray(x, float), np.asarray(y, float))

    def aligned_track(self, start: float) -> Track:
        """The fixes in plan-aligned time: vehicle second ``start`` (when the flight began)
        is the plan's ``t0``, whatever the flow clock said (to measure the offset from the
        plan at equal plan times)."""
        s, north, east, _, _ = self._fixes()
        x, y = self.geo.ned_to_domain(north, east)
        t = self.t0 + self.geo.to_flow_time(s - start)
        return Track(t, np.asarray(x, float), np.asarray(y, float))

    def samples(self) -> FlowSamples:
        wind = np.array(self._wind, dtype=float).reshape(-1, 3)
        s, north, east, vn, ve = self._fixes()
        ws = wind[:, 0]
        n_pos = np.full(ws.size, np.nan)
        e_pos = np.full(ws.size, np.nan)
        if s.size:
            k = np.searchsorted(s, ws, side="right") - 1
            inside = (k >= 0) & (k < s.size - 1)
            ki = k[inside]
            gap_ok = s[ki + 1] - s[ki] <= 2 * self.max_age
            idx = np.flatnonzero(inside)[gap_ok]
            ki = ki[gap_ok]
            w = (ws[idx] - s[ki]) / (s[ki + 1] - s[ki])
            n_pos[idx] = north[ki] + w * (north[ki + 1] - north[ki])
            e_pos[idx] = east[ki] + w * (east[ki + 1] - east[ki])
            after = (k == s.size - 1) & (ws - s[-1] <= self.max_age)
            dt = ws[after] - s[-1]
            n_pos[after] = north[-1] + vn[-1] * dt
            e_pos[after] = east[-1] + ve[-1] * dt
        t, held = self._times(ws)
        ok = ~np.isnan(n_pos)
        self.dropped = int(ws.size - ok.sum())
        self.held = int((ok & held).sum())
        ok &= ~held
        x, y = self.geo.ned_to_domain(n_pos[ok], e_pos[ok])
        u, v = self.geo.ned_to_flow(wind[ok, 1], wind[ok, 2])
        return FlowSamples(
            t[ok],
            np.asarray(x, float),
            np.asarray(y, float),
            np.asarray(u, float),
            np.asarray(v, float),
        )


def samples_from_tlog(
    path: str | Path,
    geo: GeoFrame,
    *,
    t0: float = 0.0,
    time_origin: float = 0.0,
    source: tuple[int, int] | None = (1, 1),
    position: str = "auto",
    clock: FlowClock | None = None,
    mapping: str = "auto",
) -> tuple[FlowSamples, Track]:
    """Flow samples and track from a ``.tlog`` (a log cut off mid-record is read up to its
    last complete record)."""
    extractor = SampleExtractor(
        geo,
        t0=t0,
        time_origin=time_origin,
        source=source,
        position=position,
        clock=clock,
        mapping=mapping,
    )
    for _, msg in read_tlog(path):
        if msg.get_type() in SAMPLE_MESSAGES:
            extractor.add(msg)
    return extractor.samples(), extractor.track()


class SampleRecorder(MessagePump):
    """Feed a :class:`SampleExtractor` from a live ``MavConnection`` on a background thread.

    Use as a context manager; :meth:`samples` / :meth:`track` may be called at any time.
    """

    def __init__(self, conn: Any, extractor: SampleExtractor):
        super().__init__(conn, SAMPLE_MESSAGES, self._add, "samples")
        self.extractor = extractor
        self._lock = threading.Lock()

    def _add(self, msg: Any) -> None:
        with self._lock:
            self.extractor.add(msg)

    def samples(self) -> FlowSamples:
        with self._lock:
            return self.extractor.samples()

    def track(self) -> Track:
        with self._lock:
            return self.extractor.track()

    def sensor_noise(self) -> float:
        with self._lock:
            return self.extractor.sensor_noise()
