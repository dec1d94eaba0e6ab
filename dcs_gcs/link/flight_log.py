"""A recorded flight, read back from its ``.tlog``: the flow samples, the track and the noise
the sensor reported, on the clock the reconstruction needs (:func:`dcs_gcs.analysis.review_flight`
takes what :func:`read_flight` returns).

Times (``time_origin``): ``"auto"`` (the default) takes the flow-time mapping the log carries:
the vehicle's own flow clock (its NAMED_VALUE_FLOAT ``FLOW_T`` / ``FLOW_RATE`` messages are in
the log; samples taken while it was held are left out and counted), else the vehicle's UTC
through the plan's epoch, else the start of the flight as the plan's ``t0`` (``LOG.json``,
:func:`dcs_gcs.link.fly.flight_start`), else the vehicle's boot. ``time_origin=0`` (boot),
``"start"`` or a number of vehicle seconds forces ``t0 + (s - time_origin) / time_scale``
(``t0`` default: the plan's first time). The track is always in plan-aligned time (its
offset from the plan is measured at equal plan times). A flight re-timed at its start flew
the plan ``LOG.plan.json`` its sidecar names (:func:`flown_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import FlowSamples, Track
from dcs_gcs.link.fly import flight_start, read_sidecar, sidecar_path
from dcs_gcs.link.samples import SAMPLE_MESSAGES, SampleExtractor
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan

#: What :attr:`FlightLog.mapping` may say, for people.
MAPPING_TEXT = {
    "vehicle": "the vehicle's flow clock",
    "utc": "the vehicle's UTC and the plan's epoch",
    "start": "the flight's start as the plan's t0",
    "origin": "t0 + (s - time_origin) / time_scale",
    "boot": "the vehicle's boot as the plan's t0 (no flow clock in the log)",
}


@dataclass
class FlightLog:
    """A flight read from a log (see the module docstring): ``samples`` in flow time,
    ``track`` in plan-aligned time, ``noise`` the sensor's reported 1-STD noise in domain
    velocity units (0: it reported none), the clock mapping ``t0``, ``time_origin`` and
    ``mapping`` (a key of :data:`MAPPING_TEXT`), what was left out: ``dropped`` flow samples
    without a position fix, ``rejected`` messages with values that cannot be real
    (:class:`~dcs_gcs.link.samples.SampleExtractor`), ``held`` samples taken while the
    vehicle's flow clock was held; and ``sidecar`` (``LOG.json``, empty without one)."""

    path: Path
    samples: FlowSamples
    track: Track
    noise: float
    t0: float
    time_origin: float
    mapping: str = "origin"
    dropped: int = 0
    rejected: int = 0
    held: int = 0
    sidecar: dict[str, Any] = field(default_factory=dict)


def flown_plan(log: str | Path) -> Plan | None:
    """The plan a re-timed flight flew (``LOG.plan.json``, named by its sidecar), or None."""
    name = (read_sidecar(log) or {}).get("plan_file")
    if name is None:
        return None
    if Path(name).name != name:
        raise DcsError(f"{sidecar_path(log)}: plan_file must be a file name, got {name!r}")
    return Plan.load(Path(log).with_name(name))


def read_flight(
    log: str | Path,
    plan: Plan,
    *,
    t0: float | None = None,
    time_origin: float | str = "auto",
    source: tuple[int, int] = (1, 1),
) -> FlightLog:
    """The flight in ``log`` of vehicle ``source`` flying ``plan``; an unreadable log, one
    without flow samples or positions, or ``time_origin="start"`` without a known start is a
    :class:`~dcs_gcs.errors.DcsError` naming the log."""
    path = Path(log)
    if not path.is_file():
        raise DcsError(f"{path}: no such log file")
    plan_t0 = float(plan.trajectory.t[0])
    extractor = SampleExtractor(plan.spec.geo, t0=plan_t0, source=source, clock=plan.clock)
    try:
        for _, msg in read_tlog(path):
            if msg.get_type() in SAMPLE_MESSAGES:
                extractor.add(msg)
        start = flight_start(path, source)
    except OSError as exc:
        raise DcsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not len(extractor):
        raise DcsError(f"{path}: no flow samples (WIND_COV) from vehicle {source[0]}:{source[1]}")
    track = extractor.aligned_track(start if start is not None else 0.0)
    extractor.t0 = plan_t0 if t0 is None else float(t0)
    mapping = "origin"
    if time_origin == "auto" and t0 is None:
        mapping = extractor.mapping_used
        if mapping == "origin":
            mapping = "start" if start is not None else "boot"
            extractor.time_origin = start if start is not None else 0.0
    elif time_origin in ("auto", "start"):
        if start is None and time_origin == "start":
            raise DcsError(f"{path}: the flight's start is not in the log (no {path}.json)")
        extractor.time_origin = start if start is not None else 0.0
    else:
        extractor.time_origin = float(time_origin)
    if mapping in ("origin", "start", "boot"):
        extractor.mapping = "origin"
    samples = extractor.samples()
    if not len(samples) and extractor.held:
        raise DcsError(
            f"{path}: no flow sample of a flight: all {extractor.held} with a position fix were "
            "taken while the vehicle's flow clock was held (the flight never started)"
        )
    if not len(samples):
        raise DcsError(f"{path}: no flow sample has a position fix")
    return FlightLog(
        path,
        samples,
        track,
        extractor.sensor_noise(),
        extractor.t0,
        extractor.time_origin,
        mapping,
        dropped=extractor.dropped,
        rejected=extractor.rejected,
        held=extractor.held,
        sidecar=read_sidecar(path) or {},
    )
