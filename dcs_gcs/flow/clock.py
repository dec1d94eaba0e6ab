"""The flow clock: flow time <-> UTC, and how a vehicle reports its flow time on the wire.

A flow's time ``t`` is a number (flow-time units: seconds for flow files with units, 10 s
per unit for the built-in gyres by default). A flow with absolute times (CF ``seconds since
...``, a forecast) has an **epoch**, the UTC moment of ``t = 0``; with ``time_scale`` seconds
per flow-time unit, flow time ``t`` is UTC ``epoch + t * time_scale``. :class:`FlowClock` is
that mapping; a plan stores it (:attr:`dcs_gcs.plan.Plan.clock`). An analytic or
relative-time flow has no epoch until the operator starts a flight on it (the moment of the
start is then the plan's ``t0``).

On the wire (the built-in SITL; any client can read it):

- ``NAMED_VALUE_FLOAT`` ``"FLOW_T"`` (:data:`FLOW_TIME`): the vehicle's flow time at the
  message's ``time_boot_ms`` (flow-time units, float32: about 7 significant digits);
- ``NAMED_VALUE_FLOAT`` ``"FLOW_RATE"`` (:data:`FLOW_RATE`): flow-time units per second of
  the vehicle's clock, ``0`` while the flow clock is held (``1 / time_scale`` while it runs);
- ``NAMED_VALUE_INT`` ``"FLOW_EPOCH"`` (:data:`FLOW_EPOCH`): the UTC of the vehicle's flow
  time 0 in whole Unix seconds, sent only when the vehicle has one (int32: up to 2038);
- ``SYSTEM_TIME``: the vehicle's UTC (``time_unix_usec``) at ``time_boot_ms``.

Flow time at vehicle second ``s`` is ``FLOW_T + FLOW_RATE * (s - time_boot_ms / 1000)`` of
the latest report before ``s``; the vehicle sends all three once a second and at once when
its flow clock starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

#: NAMED_VALUE_FLOAT name of the vehicle's flow time.
FLOW_TIME = "FLOW_T"
#: NAMED_VALUE_FLOAT name of its rate (flow-time units per vehicle second; 0: held).
FLOW_RATE = "FLOW_RATE"
#: NAMED_VALUE_INT name of the UTC (Unix seconds) of its flow time 0.
FLOW_EPOCH = "FLOW_EPOCH"


def parse_utc(text: str) -> float:
    """Unix seconds of an ISO 8601 time (``2016-02-01T06:00:00Z``; no zone: UTC); a text
    that is not one raises ValueError naming it."""
    try:
        when = datetime.fromisoformat(str(text).strip())
    except ValueError:
        raise ValueError(
            f"{text!r} is not an ISO 8601 UTC time (e.g. 2016-02-01T06:00:00Z)"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.timestamp()


def format_utc(seconds: float) -> str:
    """``2016-02-01T06:00:00.5Z`` for Unix seconds (fractions shown when there are any)."""
    millis = round(float(seconds) * 1000)
    whole, frac = divmod(millis, 1000)
    text = datetime.fromtimestamp(whole, UTC).strftime("%Y-%m-%dT%H:%M:%S")
    if frac:
        text += f".{frac:03d}".rstrip("0")
    return text + "Z"


def flow_epoch(flow: Any) -> str | None:
    """The UTC (ISO 8601) of ``flow``'s time 0 when it has absolute times in the standard
    calendar; None otherwise (a model calendar, e.g. ``noleap``, is no UTC)."""
    epoch = getattr(flow, "epoch", None)
    if not epoch or "calendar" in str(epoch):
        return None
    return str(epoch)


@dataclass(frozen=True)
class FlowClock:
    """Flow time <-> UTC: flow time ``t`` is UTC ``epoch + t * time_scale``.

    ``epoch`` ISO 8601 UTC of flow time 0, or None (a relative-time flow: no UTC yet);
    ``time_scale`` seconds per flow-time unit; ``source`` where the epoch came from:
    ``"flow"`` (the flow file's own times), ``"operator"`` (the moment a flight started) or
    ``""`` (none).
    """

    epoch: str | None = None
    time_scale: float = 1.0
    source: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_scale) and self.time_scale > 0):
            raise ValueError(f"time_scale must be > 0, got {self.time_scale}")
        if self.epoch is not None:
            parse_utc(self.epoch)

    @classmethod
    def of_flow(cls, flow: Any, time_scale: float) -> FlowClock:
        """The clock of ``flow`` (:func:`flow_epoch`) with ``time_scale``."""
        epoch = flow_epoch(flow)
        return cls(epoch, float(time_scale), "flow" if epoch else "")

    @property
    def has_epoch(self) -> bool:
        return self.epoch is not None

    @property
    def epoch_seconds(self) -> float | None:
        """Unix seconds of flow time 0 (None without an epoch)."""
        return None if self.epoch is None else parse_utc(self.epoch)

    def utc(self, t: float) -> float | None:
        """Unix seconds of flow time ``t`` (None without an epoch)."""
        e = self.epoch_seconds
        return None if e is None else e + float(t) * self.time_scale

    def utc_text(self, t: float) -> str | None:
        seconds = self.utc(t)
        return None if seconds is None else format_utc(seconds)

    def flow_time(self, unix_seconds: float) -> float | None:
        """Flow time at Unix seconds ``unix_seconds`` (None without an epoch)."""
        e = self.epoch_seconds
        return None if e is None else (float(unix_seconds) - e) / self.time_scale

    def started_at(self, t0: float, unix_seconds: float) -> FlowClock:
        """The clock of a relative-time plan whose ``t0`` was flown at ``unix_seconds``
        (a clock with an epoch is returned as it is)."""
        if self.has_epoch:
            return self
        epoch = format_utc(unix_seconds - t0 * self.time_scale)
        return FlowClock(epoch, self.time_scale, "operator")

    def to_dict(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "time_scale": self.time_scale, "source": self.source}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FlowClock:
        epoch = data.get("epoch")
        return cls(
            None if epoch is None else str(epoch),
            float(data.get("time_scale", 1.0)),
            str(data.get("source", "") or ""),
        )
