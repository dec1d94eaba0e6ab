"""After a flight: reconstruct the flow from a ``.tlog`` and compare it with the plan.

:func:`review_flight` reads the flow samples (WIND_COV) and the track from a log, fits the
harmonic model of the plan's flow (:mod:`dcs_gcs.reconstruct`), and reconstructs the whole
field twice, as the paper's experiment (its Fig. 8) does: from the *flown* samples and from
samples taken along the *planned* path at the same rate and noise level. Both errors are
relative full-field errors over the reference snapshots, next to the model's floor; the
track's offset from the plan (metres, at equal plan-aligned times) is reported too.

Times: the flown samples' flow time is ``t0 + (s - time_origin) / time_scale`` for vehicle
seconds ``s``; ``t0`` defaults to the plan's first time. ``time_origin=0`` (the default)
takes the vehicle's boot as that moment, which is the built-in SITL's clock (started with
``--t0`` the plan's first time, as ``dcs-gcs demo`` does); ``time_origin="start"`` takes
the moment the flight began (:func:`dcs_gcs.link.fly.flight_start`), i.e. a vehicle that
started on the planned time. The track's offset is always measured in plan-aligned time.

Estimator: batch least squares; with a noisy sensor (WIND_COV ``var_horiz`` > 0, the 1-STD
noise in m/s) the MAP (ridge) estimate for that noise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.errors import DcsError, make_directory
from dcs_gcs.link.fly import flight_start, track_offset
from dcs_gcs.link.samples import SAMPLE_MESSAGES, FlowSamples, SampleExtractor, Track
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan
from dcs_gcs.progress import ProgressFn, report

#: POD modes computed for the harmonic model (it picks the few it needs).
POD_MODES = 12
FIGURES = ("reconstruction.png", "error.png", "comparison.png")


@dataclass
class FlightReview:
    """The reconstruction of one flight (see the module docstring).

    ``error`` / ``floor`` / ``ratio`` of the flown samples; ``planned_error`` of the planned
    path's samples; ``offset_mean`` / ``offset_max`` metres; ``sigma`` the sensor noise in
    domain velocity units (0: none); ``figures`` written PNG paths; ``report`` /
    ``planned_report`` the two :class:`~dcs_gcs.reconstruct.ReconstructionReport`; ``estimate``
    the flown samples' :class:`~dcs_gcs.reconstruct.MovingEstimate` (the field, for display).
    """

    samples: int
    error: float
    floor: float
    planned_error: float
    planned_samples: int
    offset_mean: float | None
    offset_max: float | None
    sigma: float
    t0: float
    time_origin: float
    seconds: float
    figures: list[str] = field(default_factory=list)
    report: Any = None
    planned_report: Any = None
    estimate: Any = None

    @property
    def ratio(self) -> float:
        return self.error / self.floor if self.floor > 0 else float("inf")

    def to_dict(self) -> dict[str, Any]:
        return {
            "samples": self.samples,
            "error": self.error,
            "floor": self.floor,
            "ratio": self.ratio,
            "seconds": self.seconds,
            "planned": {
                "error": self.planned_error,
                "samples": self.planned_samples,
                "ratio": self.planned_error / self.floor if self.floor > 0 else None,
            },
            "offset": {"mean": self.offset_mean, "max": self.offset_max},
            "sigma": self.sigma,
            "t0": self.t0,
            "time_origin": self.time_origin,
            "figures": list(self.figures),
        }


def read_flight(
    log: str | Path, plan: Plan, source: tuple[int, int] = (1, 1)
) -> tuple[SampleExtractor, float]:
    """The log's messages in a :class:`SampleExtractor`, and the sensor's 1-STD noise in m/s
    (median WIND_COV ``var_horiz``)."""
    path = Path(log)
    if not path.is_file():
        raise DcsError(f"{path}: no such log file")
    extractor = SampleExtractor(plan.spec.geo, source=source)
    noise = []
    try:
        for _, msg in read_tlog(path):
            if msg.get_type() in SAMPLE_MESSAGES:
                extractor.add(msg)
                if msg.get_type() == "WIND_COV" and (
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                ) == tuple(source):
                    noise.append(msg.var_horiz)
    except OSError as exc:
        raise DcsError(f"{path}: cannot read ({exc.strerror})") from None
    if not len(extractor):
        raise DcsError(f"{path}: no flow samples (WIND_COV) from vehicle {source[0]}:{source[1]}")
    sigma = float(np.median(noise)) if noise else 0.0
    return extractor, sigma if np.isfinite(sigma) else 0.0


def planned_samples(
    plan: Plan, flow: Any, dt: float, sigma: float, seed: int = 0
) -> tuple[FlowSamples, Track]:
    """Samples every ``dt`` (flow time) along the planned path, with Gaussian noise
    ``sigma`` (domain velocity units) on u and v."""
    t, pos, _ = plan.trajectory.sample(dt)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    if sigma > 0:
        rng = np.random.default_rng(seed)
        u = u + rng.normal(0.0, sigma, t.size)
        v = v + rng.normal(0.0, sigma, t.size)
    samples = FlowSamples(t, pos[:, 0], pos[:, 1], np.asarray(u), np.asarray(v))
    return samples, Track(t, pos[:, 0], pos[:, 1])


def review_flight(
    log: str | Path,
    plan: Plan,
    *,
    t0: float | None = None,
    time_origin: float | str = 0.0,
    outdir: str | Path | None = None,
    source: tuple[int, int] = (1, 1),
    progress: ProgressFn | None = None,
) -> FlightReview:
    """Reconstruct the flow from ``log`` and from the planned path (see the module
    docstring); with ``outdir``, write :data:`FIGURES` there."""
    from dcs_gcs.flow import load_flow, sample
    from dcs_gcs.pod import POD
    from dcs_gcs.reconstruct import HarmonicModel, reconstruct_batch

    started = time.perf_counter()
    spec = plan.spec
    geo = spec.geo
    plan_t0 = float(plan.trajectory.t[0])
    report(progress, 0, 4, "read log")
    extractor, noise = read_flight(log, plan, source)
    start = flight_start(log, source)
    # plan-aligned track (offset) and the samples in world flow time
    extractor.t0, extractor.time_origin = plan_t0, (start if start is not None else 0.0)
    track = extractor.track()
    extractor.t0 = plan_t0 if t0 is None else float(t0)
    if time_origin == "start":
        if start is None:
            raise DcsError(f"{log}: the flight's start is not in the log (no {log}.json)")
    else:
        extractor.time_origin = float(time_origin)
    flown = extractor.samples()
    if not len(flown):
        raise DcsError(f"{log}: no flow sample has a position fix")
    report(progress, 1, 4, "harmonic model")
    flow = load_flow(spec.flow.source, **spec.flow.double_gyre_params())
    snaps = sample(flow)
    pod = POD(min(POD_MODES, snaps.t.size - 1), seed=spec.planner.seed).fit(snaps)
    model = HarmonicModel().fit(pod, snaps, period=flow.period)
    sigma = noise / geo.speed_scale
    report(progress, 2, 4, "reconstruct")

    def estimate(s: FlowSamples):
        kw = {"sigma": sigma, "ridge": True} if sigma > 0 else {}
        return reconstruct_batch(model, s.t, s.x, s.y, s.u, s.v, **kw)

    est_f = estimate(flown)
    rep_f = est_f.report(snaps)
    dt = float(np.median(np.diff(flown.t))) if len(flown) > 1 else 0.01
    plan_s, plan_track = planned_samples(plan, flow, max(dt, 1e-3), sigma)
    est_p = estimate(plan_s)
    rep_p = est_p.report(snaps)
    _, dist = track_offset(plan, track)
    review = FlightReview(
        samples=len(flown),
        error=rep_f.error,
        floor=rep_f.floor,
        planned_error=rep_p.error,
        planned_samples=len(plan_s),
        offset_mean=float(dist.mean()) if dist.size else None,
        offset_max=float(dist.max()) if dist.size else None,
        sigma=sigma,
        t0=extractor.t0,
        time_origin=extractor.time_origin,
        seconds=0.0,
        report=rep_f,
        planned_report=rep_p,
        estimate=est_f,
    )
    if outdir is not None:
        report(progress, 3, 4, "figures")
        review.figures = write_figures(
            Path(outdir),
            snaps,
            (est_p, _tuple(plan_track)),
            (est_f, _tuple(track)),
            {"planned path": rep_p, "flown track": rep_f},
            _tuple(flown),
        )
    review.seconds = time.perf_counter() - started
    report(progress, 4, 4, "done")
    return review


def _tuple(track: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (track.t, track.x, track.y)


def write_figures(outdir: Path, snaps, planned, flown, reports, flown_samples) -> list[str]:
    """The reconstruction (Fig. 6 style), error-over-time and planned-vs-flown (Fig. 8)
    figures; returns their paths."""
    from dcs_gcs.viz.reconstruction import (
        comparison_figure,
        error_figure,
        reconstruction_figure,
    )

    make_directory(outdir)
    t_mid = float(np.median(flown_samples[0]))
    paths = [outdir / name for name in FIGURES]
    try:
        reconstruction_figure(snaps, flown[0], t_mid, track=flown_samples, path=paths[0])
        error_figure(reports, path=paths[1])
        comparison_figure(snaps, planned, flown, t_mid, path=paths[2])
    except OSError as exc:
        raise DcsError(f"{outdir}: cannot write a figure ({exc.strerror})") from None
    return [str(p) for p in paths]
