"""A recorded flight, read back from its ``.tlog``: the flow samples, the track and the noise
the sensor reported, on the clock the reconstruction needs (:func:`dcs_gcs.analysis.review_flight`
takes what :func:`read_flight` returns).

Times: the flown samples' flow time is ``t0 + (s - time_origin) / time_scale`` for vehicle
seconds ``s``; ``t0`` defaults to the plan's first time. ``time_origin=0`` (the default)
takes the vehicle's boot as that moment, which is the built-in SITL's clock (started with
``--t0`` the plan's first time, as ``dcs-gcs demo`` does); ``time_origin="start"`` takes
the moment the flight began (:func:`dcs_gcs.link.fly.flight_start`), i.e. a vehicle that
started on the planned time. The track is always in plan-aligned time (its offset from the
plan is measured at equal plan times).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import FlowSamples, Track
from dcs_gcs.link.fly import flight_start
from dcs_gcs.link.samples import SAMPLE_MESSAGES, SampleExtractor
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan


@dataclass
class FlightLog:
    """A flight read from a log (see the module docstring): ``samples`` in flow time,
    ``track`` in plan-aligned time, ``noise`` the sensor's reported 1-STD noise in domain
    velocity units (0: it reported none), the clock mapping ``t0``, ``time_origin``, and what
    was left out: ``dropped`` flow samples without a position fix, ``rejected`` messages with
    values that cannot be real (:class:`~dcs_gcs.link.samples.SampleExtractor`)."""

    path: Path
    samples: FlowSamples
    track: Track
    noise: float
    t0: float
    time_origin: float
    dropped: int = 0
    rejected: int = 0


def read_flight(
    log: str | Path,
    plan: Plan,
    *,
    t0: float | None = None,
    time_origin: float | str = 0.0,
    source: tuple[int, int] = (1, 1),
) -> FlightLog:
    """The flight in ``log`` of vehicle ``source`` flying ``plan``; an unreadable log, one
    without flow samples or positions, or ``time_origin="start"`` without a known start is a
    :class:`~dcs_gcs.errors.DcsError` naming the log."""
    path = Path(log)
    if not path.is_file():
        raise DcsError(f"{path}: no such log file")
    extractor = SampleExtractor(plan.spec.geo, source=source)
    try:
        for _, msg in read_tlog(path):
            if msg.get_type() in SAMPLE_MESSAGES:
                extractor.add(msg)
        start = flight_start(path, source)
    except OSError as exc:
        raise DcsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not len(extractor):
        raise DcsError(f"{path}: no flow samples (WIND_COV) from vehicle {source[0]}:{source[1]}")
    plan_t0 = float(plan.trajectory.t[0])
    extractor.t0, extractor.time_origin = plan_t0, (start if start is not None else 0.0)
    track = extractor.track()
    extractor.t0 = plan_t0 if t0 is None else float(t0)
    if time_origin == "start":
        if start is None:
            raise DcsError(f"{path}: the flight's start is not in the log (no {path}.json)")
    else:
        extractor.time_origin = float(time_origin)
    samples = extractor.samples()
    if not len(samples):
        raise DcsError(f"{path}: no flow sample has a position fix")
    return FlightLog(
        path,
        samples,
        track,
        extractor.sensor_noise(),
        extractor.t0,
        extractor.time_origin,
        dropped=extractor.dropped,
        rejected=extractor.rejected,
    )
