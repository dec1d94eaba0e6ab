"""The reference model of a flow, and what the ground station computes on it: the planner's
information term, the reconstruction from any samples, and the review of a flight.

Every front end (CLI, TUI, MAVProxy) and the planner go through this module, so that the same
question gets the same answer everywhere. The reference chain of a flow is

    flow -> snapshots on its grid -> POD -> temporal model of the POD coefficients -> sigma

with one rule for each step:

- **modes**: the POD keeps :data:`POD_MODES` modes, or twice the modes a waypoint selection
  uses when that is more (fewer if the snapshots have fewer), randomised SVD with the fixed
  seed :data:`POD_SEED`, so the reference depends on the flow only; the temporal model picks
  the few it needs (:func:`fit_pod`); the energy spectrum keeps as many as hold 99 % of the
  energy (:func:`spectrum`);
- **temporal model**: :func:`temporal_model` is the one place that chooses and fits it:
  :func:`~dcs_gcs.reconstruct.fit_temporal_model`, the flow's own frequencies (or the
  harmonics of the spec's ``[flow] period``, else of ``flow.period``) sized by
  cross-validation and the noise part of 1 % noise along the mission's straight path from
  start to goal (:func:`straight_design`; not the spec's noise or seed);
- **noise**: :func:`noise_sigma`: the noise the sensor reports (WIND_COV ``var_horiz``, when
  positive), else the spec's ``planner.noise``, else :data:`DEFAULT_NOISE` (1 %) of the
  reference's RMS velocity.

Estimates from samples are the temporal model's MAP (ridge) fit for that noise
(:meth:`Reference.estimate`); :class:`LiveReconstruction` is the causal (Kalman) version for
samples that arrive one at a time. :func:`review_flight` reconstructs the field from a flight's
samples and from samples along the planned path at the same rate and noise (the paper's
Fig. 8 experiment), with the track's offset from the plan; reading a log is the link's part
(:func:`dcs_gcs.link.flight_log.read_flight`).

Flow time (:func:`screen_samples`): a flight's samples are checked against the plan's window
(the flow time the trajectory was optimised for: samples outside it are flagged, a late or
early flight) and against the flow record (a finite record without a period: outside it the
vehicle measured no recorded flow, so those samples are left out unless asked, and counted).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dcs_gcs.errors import DcsError, FlowDataError, make_directory
from dcs_gcs.flow import FlowField, FlowSamples, GriddedFlow, Snapshots, Track, load_flow, sample
from dcs_gcs.plan import Plan, track_offset
from dcs_gcs.pod import POD
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.reconstruct import (
    SAMPLE_DT,
    KalmanReconstructor,
    ModelWarning,
    MovingEstimate,
    ReconstructionReport,
    TemporalModel,
    fit_temporal_model,
    reconstruct_batch,
)
from dcs_gcs.sensing.problem import MIN_BASIS_MODES
from dcs_gcs.spec import MissionSpec

#: POD modes of the reference (at least; the temporal model uses the first few): the waypoint
#: selection's search basis.
POD_MODES = MIN_BASIS_MODES
#: Energy the modes of :func:`spectrum` hold.
SPECTRUM_ENERGY = 0.99
#: Seed of the reference's randomised POD (the reference of a flow is the same for every spec).
POD_SEED = 0
#: Noise sigma, as a fraction of the reference's RMS velocity, when neither the sensor nor the
#: spec gives one ("1 % noise").
DEFAULT_NOISE = 0.01
#: Where the noise sigma came from (the second value :func:`noise_sigma` returns).
NOISE_SOURCES = ("sensor", "planner.noise", "1 % of the RMS velocity")
#: A flow whose RMS speed is below this (domain velocity units) has nothing to sense (its 1 %
#: noise would underflow the solvers' squares).
MIN_RMS = 1e-9
#: A flow whose fluctuation about its temporal mean is below this share of its RMS speed does
#: not change in time but by rounding: there is nothing for a POD to find or a robot to sense
#: (its relative errors would be 0 / 0, or rounding over rounding).
MIN_FLUCTUATION = 1e-9
#: Figures :func:`review_flight` writes.
FIGURES = ("reconstruction.png", "error.png", "comparison.png")
#: A flight whose samples cover less of the planned time span than this was cut short: its
#: reconstruction is not the plan's (:func:`flight_warnings`).
MIN_COVERAGE = 0.9
#: The most samples the planned path of a review (or of the plan's figures) is sampled at (a
#: long plan at a flight's sampling rate is sampled more coarsely).
MAX_PATH_SAMPLES = 100_000
#: The most samples of the path the temporal model is sized for (:func:`straight_design`; a
#: long path is sampled more coarsely: the information it carries is counted per
#: ``SAMPLE_DT`` of flow time whatever the spacing, so only the quadrature coarsens).
MAX_DESIGN_SAMPLES = 2000


# --------------------------------------------------------------------------- the chain
def reference_flow(spec: MissionSpec) -> FlowField:
    """The spec's flow (``flow.source`` with the double-gyre parameters or a file's options);
    an unreadable source is a :class:`~dcs_gcs.errors.DcsError` naming it."""
    try:
        return load_flow(spec.flow.source, **spec.flow.load_params())
    except (OSError, ValueError) as exc:  # FlowDataError (a DcsError) passes through
        raise DcsError(f"{spec.flow.source}: {exc}") from None


def _rank_bound(snapshots: Snapshots) -> int:
    bound = min(2 * snapshots.n_locations, snapshots.n_snapshots - 1)  # the mean costs one
    if bound < 1:
        raise DcsError(f"{snapshots.n_snapshots} snapshots are too few for a POD")
    return bound


def _changing(pod: POD, snapshots: Snapshots) -> POD:
    """``pod``, if its snapshots change in time beyond :data:`MIN_FLUCTUATION`; else a
    :class:`FlowDataError` (a constant or zero flow, whose error figures would be 0 / 0)."""
    mean = float(pod.mean_ @ pod.mean_) * snapshots.n_snapshots
    total = mean + pod.total_energy_
    if not pod.total_energy_ > MIN_FLUCTUATION**2 * total:
        if total == 0:
            raise FlowDataError("the flow is zero everywhere: there is nothing to sense")
        raise FlowDataError(
            "the flow does not change in time (its fluctuation about the temporal mean is "
            f"{np.sqrt(pod.total_energy_ / total):.2g} of its RMS speed): there is nothing to "
            "sense"
        )
    return pod


def fit_pod(snapshots: Snapshots, modes: int = 0) -> POD:
    """The reference POD of ``snapshots``: :data:`POD_MODES` modes, or ``2 * modes`` (the
    modes a waypoint selection uses, and as many again for its search) when more; fewer if
    the rank bound is lower. Randomised, seed :data:`POD_SEED`. A flow that does not change
    in time is a :class:`FlowDataError`."""
    k = min(_rank_bound(snapshots), max(POD_MODES, 2 * modes))
    return _changing(POD(k, seed=POD_SEED).fit(snapshots), snapshots)  # blockwise when lazy


def spectrum(snapshots: Snapshots, exact: bool = False) -> POD:
    """The POD energy spectrum: the exact SVD (every mode; snapshots in memory), or
    randomised with :data:`POD_MODES` modes, doubled until they hold :data:`SPECTRUM_ENERGY`
    of the energy (blockwise for lazily loaded snapshots, each doubling a new POD)."""
    bound = _rank_bound(snapshots)
    if exact:
        if snapshots.lazy:
            size = 16 * snapshots.n_locations * snapshots.n_snapshots
            raise DcsError(
                f"the exact spectrum needs the whole snapshot matrix in memory ({size / 2**30:.2g}"
                " GiB) and the flow was loaded lazily: use the randomised one, or load it "
                'eagerly (--load eager, [flow] load = "eager")'
            )
        return _changing(POD(method="exact").fit(snapshots), snapshots)
    k = min(POD_MODES, bound)
    while True:
        pod = _changing(POD(k, seed=POD_SEED).fit(snapshots), snapshots)
        if pod.energy_[-1] >= SPECTRUM_ENERGY or k == bound:
            return pod
        k = min(2 * k, bound)


def temporal_model(
    pod: POD,
    snapshots: Snapshots,
    flow: FlowField,
    period: float | None = None,
    design: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> TemporalModel:
    """The temporal model of the POD coefficients of ``snapshots``: the one place that
    chooses it (everything else takes the model this returns). ``period`` (the spec's
    ``[flow] period``, what the user knows of the flow) overrides the flow's own; ``design``
    is the path it is sized for (default: a crossing of the domain)."""
    return fit_temporal_model(
        pod, snapshots, period if period is not None else flow.period, design=design
    )


def straight_design(spec: MissionSpec, dt: float = SAMPLE_DT) -> tuple[np.ndarray, ...] | None:
    """Samples ``(t, x, y)`` every ``dt`` (at most :data:`MAX_DESIGN_SAMPLES`) along the
    straight line from the spec's start to its goal at half ``v_max``, from ``t0``: the path
    the temporal model is sized for before any is planned (a mission's length sets how fine
    a model its samples can determine); None while start, goal or ``v_max`` are not set (not
    yet fitted to the flow)."""
    t = spec.trajectory
    if t.start is None or t.goal is None or not t.v_max:
        return None
    a, b = np.asarray(t.start, float), np.asarray(t.goal, float)
    duration = max(float(np.linalg.norm(b - a)) / (0.5 * t.v_max), dt)
    s = np.linspace(0.0, 1.0, int(np.clip(duration / dt, 2, MAX_DESIGN_SAMPLES)))
    xy = a + s[:, None] * (b - a)
    return t.t0 + s * duration, xy[:, 0], xy[:, 1]


def noise_sigma(
    model: TemporalModel, spec_noise: float = 0.0, measured: float = 0.0
) -> tuple[float, str]:
    """``(sigma, source)``: the measurement noise (domain velocity units) to assume, and which
    of :data:`NOISE_SOURCES` gave it: ``measured`` (the sensor's own report) if positive,
    else ``spec_noise`` (``planner.noise``) if positive, else :data:`DEFAULT_NOISE` times
    the model's RMS velocity."""
    if measured > 0 and np.isfinite(measured):
        return float(measured), NOISE_SOURCES[0]
    if spec_noise > 0:
        return float(spec_noise), NOISE_SOURCES[1]
    return DEFAULT_NOISE * float(model.velocity_rms_), NOISE_SOURCES[2]


@dataclass
class Reference:
    """The reference chain of one flow (see the module docstring): ``flow``, its
    ``snapshots``, their ``pod``, the temporal ``model`` and ``sigma``, the noise the spec
    assumes when no sensor reports one (:func:`noise_sigma` without a measurement).

    A flow loaded lazily (dask arrays: a record larger than memory) goes through the same
    steps to the same results without its snapshot matrix ever held whole: the POD and the
    temporal model's residual read it blockwise, the rest reads the POD or a few snapshots
    (and so do the selection, the planner and the scoring of :meth:`estimate`'s reports)."""

    flow: FlowField
    snapshots: Snapshots
    pod: POD
    model: TemporalModel
    sigma: float

    @classmethod
    def build(
        cls, spec: MissionSpec, flow: FlowField | None = None, progress: ProgressFn | None = None
    ) -> Reference:
        """The reference of the spec's flow (or of ``flow``), with the spec's noise and the
        modes its waypoint selection uses."""
        p = spec.planner
        return cls.fit(
            flow or reference_flow(spec),
            noise=p.noise,
            modes=p.modes or 2 * p.m,
            period=spec.flow.period,
            design=straight_design(spec),
            progress=progress,
        )

    @classmethod
    def fit(
        cls,
        flow: FlowField,
        *,
        noise: float = 0.0,
        modes: int = 0,
        period: float | None = None,
        design: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        progress: ProgressFn | None = None,
    ) -> Reference:
        """Sample ``flow`` on its grid, fit the POD (:func:`fit_pod` with ``modes``) and the
        temporal model (:func:`temporal_model` with ``period`` and ``design``); ``noise`` is
        ``planner.noise``."""
        report(progress, 0, 3, "sampling the reference flow")
        snapshots = sample(flow)
        report(progress, 1, 3, "POD of the reference")
        pod = fit_pod(snapshots, modes)
        report(progress, 2, 3, "fitting the temporal model")
        model = temporal_model(pod, snapshots, flow, period, design)
        if not model.velocity_rms_ > MIN_RMS:
            raise FlowDataError(
                f"{flow.source}: the flow's RMS speed is {model.velocity_rms_:.3g}: there is "
                "nothing to sense"
            )
        report(progress, 3, 3, "reference ready")
        return cls(flow, snapshots, pod, model, noise_sigma(model, noise)[0])

    def estimate(self, samples: FlowSamples, sigma: float | None = None) -> MovingEstimate:
        """The field from ``samples``: the model's MAP (ridge) fit for noise ``sigma``
        (default :attr:`sigma`)."""
        s = samples
        sigma = self.sigma if sigma is None else sigma
        return reconstruct_batch(self.model, s.t, s.x, s.y, s.u, s.v, sigma=sigma, ridge=True)

    def path_samples(
        self, plan: Plan, dt: float = SAMPLE_DT, sigma: float | None = None
    ) -> tuple[FlowSamples, Track]:
        """What a sensor along the planned path would measure: the flow every ``dt`` (flow
        time) along the trajectory with Gaussian noise ``sigma`` (default :attr:`sigma`) on u
        and v, seeded by the spec's ``planner.seed``; and that path as a track."""
        sigma = self.sigma if sigma is None else sigma
        t, pos, _ = plan.trajectory.sample(dt)
        u, v = self.flow.velocity(pos[:, 0], pos[:, 1], t)
        u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
        if sigma > 0:
            rng = np.random.default_rng(plan.spec.planner.seed)
            u = u + rng.normal(0.0, sigma, t.size)
            v = v + rng.normal(0.0, sigma, t.size)
        return FlowSamples(t, pos[:, 0], pos[:, 1], u, v), Track(t, pos[:, 0], pos[:, 1])


@dataclass
class PathReconstruction:
    """The field reconstructed from samples along a planned path (:func:`reconstruct_path`)."""

    samples: FlowSamples
    track: Track
    estimate: MovingEstimate
    report: ReconstructionReport
    sigma: float


def reconstruct_path(
    plan: Plan, reference: Reference, dt: float = SAMPLE_DT, sigma: float | None = None
) -> PathReconstruction:
    """Reconstruct the field from the planned path's samples (:meth:`Reference.path_samples`)
    and score it against the reference."""
    sigma = reference.sigma if sigma is None else sigma
    samples, track = reference.path_samples(plan, dt, sigma)
    estimate = reference.estimate(samples, sigma)
    return PathReconstruction(samples, track, estimate, estimate.report(reference.snapshots), sigma)


class LiveReconstruction:
    """A causal Kalman filter on the reference's temporal model, fed with samples as they
    arrive (:meth:`update` takes the samples so far and fuses the new ones)."""

    def __init__(self, reference: Reference, sigma: float):
        self.reference = reference
        self.sigma = float(sigma)
        self.filter = KalmanReconstructor(reference.model, self.sigma)
        self.fused = 0

    def update(self, samples: FlowSamples) -> tuple[MovingEstimate, ReconstructionReport]:
        """Fuse ``samples[self.fused:]``; the estimate and its report against the reference."""
        n = len(samples)
        if n > self.fused:
            sl = slice(self.fused, n)
            self.filter.update(
                samples.t[sl], samples.x[sl], samples.y[sl], samples.u[sl], samples.v[sl]
            )
            self.fused = n
        estimate = self.filter.estimate
        return estimate, estimate.report(self.reference.snapshots)


def reference_key(source: str, params: dict[str, float] | None = None) -> tuple:
    """What a cached reference of a flow is keyed by: its source, the double-gyre
    ``params`` and, for a file, its size and modification time."""
    path = Path(source)
    stamp = (path.stat().st_mtime_ns, path.stat().st_size) if path.is_file() else None
    return (source, tuple(sorted((params or {}).items())), stamp)


# --------------------------------------------------------------------------- a flight
def flow_record(flow: FlowField) -> tuple[float, float] | None:
    """The flow-time span of a finite record (a gridded flow without a period), else None
    (analytic and periodic flows have no end)."""
    if isinstance(flow, GriddedFlow) and flow.period is None:
        return float(flow.t[0]), float(flow.t[-1])
    return None


@dataclass(frozen=True)
class SampleScreen:
    """A flight's samples against the plan's window and the flow record (see
    :func:`screen_samples`): ``total`` samples in flow-time span ``flow_window``,
    ``outside_plan`` of them outside ``plan_window`` (by more than the start tolerance),
    ``outside_record`` outside ``record``
    (None: no end), ``left_out`` of those left out, ``held`` left out earlier because the
    vehicle's flow clock was held."""

    total: int
    flow_window: tuple[float, float] | None
    plan_window: tuple[float, float]
    record: tuple[float, float] | None
    outside_plan: int
    outside_record: int
    left_out: int
    held: int = 0

    def warnings(self) -> list[ModelWarning]:
        """What the operator must know of these samples' times: ``outside-plan``,
        ``outside-flow-record``."""
        out = []
        p0, p1 = self.plan_window
        flown = (
            "" if self.flow_window is None else
            f" (the flight's flow window is {self.flow_window[0]:.6g}-{self.flow_window[1]:.6g})"
        )  # fmt: skip
        if self.outside_plan:
            share = 100.0 * self.outside_plan / max(self.total, 1)
            text = (
                f"{self.outside_plan} of {self.total} samples ({share:.0f} %) are outside the "
                f"plan's flow window {p0:.6g}-{p1:.6g}{flown}: the trajectory was optimised for "
                "another flow time, so the errors are not the plan's (check the clock: --t0, "
                "--time-origin)"
            )
            out.append(ModelWarning("outside-plan", text, {"samples": self.outside_plan}))
        if self.outside_record:
            r0, r1 = self.record
            what = "left out" if self.left_out else "kept (asked)"
            text = (
                f"{self.outside_record} samples are outside the flow record {r0:.6g}-{r1:.6g} "
                f"and {what}: no recorded flow there (the built-in SITL holds the record's "
                "end value)"
            )
            data = {"samples": self.outside_record, "left_out": self.left_out}
            out.append(ModelWarning("outside-flow-record", text, data))
        return out

    def notes(self) -> list[str]:
        """What was left out as expected (not a warning)."""
        if not self.held:
            return []
        return [
            f"{self.held} samples from before the start (the vehicle's flow clock held) left out"
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "total": self.total,
            "flow_window": None if self.flow_window is None else list(self.flow_window),
            "plan_window": list(self.plan_window),
            "record": None if self.record is None else list(self.record),
            "outside_plan": self.outside_plan,
            "outside_record": self.outside_record,
            "left_out": self.left_out,
            "held": self.held,
        }


def screen_samples(
    samples: FlowSamples,
    plan_window: tuple[float, float],
    flow: FlowField,
    *,
    keep_outside_record: bool = False,
    held: int = 0,
    tolerance: float = 0.0,
) -> tuple[FlowSamples, SampleScreen]:
    """The samples to reconstruct from, and their :class:`SampleScreen`: those outside the
    flow record (:func:`flow_record`) left out unless ``keep_outside_record``; those more
    than ``tolerance`` (flow time) outside the plan's window flagged, kept. ``held`` counts
    samples the link left out."""
    t = samples.t
    tol = float(tolerance) + 1e-9 * max(1.0, abs(plan_window[1]))
    outside_plan = (t < plan_window[0] - tol) | (t > plan_window[1] + tol)
    record = flow_record(flow)
    outside_record = np.zeros(t.shape, dtype=bool)
    if record is not None:
        outside_record = (t < record[0]) | (t > record[1])
    window = (float(t.min()), float(t.max())) if t.size else None
    drop = outside_record if not keep_outside_record else np.zeros(t.shape, dtype=bool)
    screen = SampleScreen(
        int(t.size), window, (float(plan_window[0]), float(plan_window[1])), record,
        int(outside_plan.sum()), int(outside_record.sum()), int(drop.sum()), int(held),
    )  # fmt: skip
    return (samples.where(~drop) if drop.any() else samples), screen


class FlightData(Protocol):
    """What :func:`review_flight` needs of a flight (as
    :func:`dcs_gcs.link.flight_log.read_flight` reads it from a log): the flow ``samples``
    in flow time, the ``track`` in plan-aligned time, the sensor's reported ``noise``
    (domain velocity units, 0 if none), and the clock mapping used (``t0``, ``time_origin``);
    optionally ``dropped`` samples and ``rejected`` messages left out, for the warnings."""

    samples: FlowSamples
    track: Track
    noise: float
    t0: float
    time_origin: float


@dataclass
class FlightReview:
    """The reconstruction of one flight (see :func:`review_flight`).

    ``error`` / ``floor`` / ``ratio`` of the flown samples; ``planned_error`` of the planned
    path's samples; ``offset_mean`` / ``offset_max`` metres; ``sigma`` the noise assumed
    (domain velocity units) and ``noise_source`` where it came from (:data:`NOISE_SOURCES`);
    ``figures`` written PNG paths; ``report`` / ``planned_report`` the two
    :class:`~dcs_gcs.reconstruct.ReconstructionReport`; ``estimate`` the flown samples'
    :class:`~dcs_gcs.reconstruct.MovingEstimate` (the field, for display); ``coverage`` the
    fraction of the planned time span the samples cover; ``warnings`` why a figure may not be
    trusted: the flight's (:func:`flight_warnings`), then the flown samples' report's.
    """

    samples: int
    error: float
    floor: float
    planned_error: float
    planned_samples: int
    offset_mean: float | None
    offset_max: float | None
    sigma: float
    noise_source: str
    t0: float
    time_origin: float
    seconds: float
    figures: list[str] = field(default_factory=list)
    report: Any = None
    planned_report: Any = None
    estimate: Any = None
    coverage: float = 1.0
    warnings: list[ModelWarning] = field(default_factory=list)
    screen: SampleScreen | None = None

    @property
    def notes(self) -> list[str]:
        """What was left out as expected (:meth:`SampleScreen.notes`), not a warning."""
        return [] if self.screen is None else self.screen.notes()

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
            "noise_source": self.noise_source,
            "t0": self.t0,
            "time_origin": self.time_origin,
            "coverage": self.coverage,
            "warnings": [w.to_dict() for w in self.warnings],
            "figures": list(self.figures),
            "times": None if self.screen is None else self.screen.to_dict(),
            "notes": self.notes,
            # the flown samples' predicted error (floor and bias included), the sampled
            # window's figures (dcs_gcs.reconstruct.diagnostics)
            "predicted": None if self.report is None else self.report.predicted,
            "window": None if self.report is None else self.report.window,
        }


def coverage(plan: Plan, t: np.ndarray) -> float:
    """The fraction of the plan's time span that samples at flow times ``t`` cover (from the
    first to the last of them within the span)."""
    t0, t1 = float(plan.trajectory.t[0]), float(plan.trajectory.t[-1])
    inside = t[(t >= t0) & (t <= t1)]
    return float((inside.max() - inside.min()) / (t1 - t0)) if inside.size > 1 else 0.0


def flight_warnings(plan: Plan, flight: FlightData, review: FlightReview) -> list[ModelWarning]:
    """Why the figures of ``review`` may not be what they seem: a flight cut short (samples
    covering less than :data:`MIN_COVERAGE` of the planned time span), samples or messages
    left out (no position fix; values that cannot be real); codes ``cut-short``,
    ``samples-dropped``, ``messages-rejected``. Samples off the plan's clock are the
    :class:`SampleScreen`'s."""
    out = []
    t = np.asarray(flight.samples.t, dtype=float)
    t0, t1 = float(plan.trajectory.t[0]), float(plan.trajectory.t[-1])
    if review.coverage < MIN_COVERAGE:
        text = (
            f"the samples cover {100 * review.coverage:.0f} % of the planned time span "
            f"(flow time {t.min():.4g} to {t.max():.4g}, the plan {t0:.4g} to {t1:.4g}): "
            "a flight cut short"
        )
        if review.floor > 0:
            text += (
                f", whose error ({review.ratio:.3g}x the floor) is not the plan's "
                f"({review.planned_error / review.floor:.3g}x)"
            )
        out.append(ModelWarning("cut-short", text, {"coverage": review.coverage}))
    dropped, rejected = getattr(flight, "dropped", 0), getattr(flight, "rejected", 0)
    if dropped:
        text = f"{dropped} flow samples without a position fix were left out"
        out.append(ModelWarning("samples-dropped", text, {"samples": dropped}))
    if rejected:
        text = (
            f"{rejected} messages with values that cannot be real (not finite, latitude or "
            "longitude out of range) were left out"
        )
        out.append(ModelWarning("messages-rejected", text, {"messages": rejected}))
    return out


def review_flight(
    plan: Plan,
    flight: FlightData,
    *,
    reference: Reference | None = None,
    outdir: str | Path | None = None,
    progress: ProgressFn | None = None,
    keep_outside_record: bool = False,
) -> FlightReview:
    """Reconstruct the field from the flight's samples and from the planned path's samples
    taken at the same rate with the same noise (:func:`noise_sigma` of the sensor's report),
    both scored against the reference of the plan's flow (``reference``, built when not
    given); with ``outdir``, write :data:`FIGURES` there. The flight's samples are screened
    first (:func:`screen_samples`: outside the flow record left out unless
    ``keep_outside_record``; the review's :attr:`~FlightReview.warnings` say so)."""
    started = time.perf_counter()
    report(progress, 0, 4, "reference")
    ref = reference or Reference.build(plan.spec)
    sigma, source = noise_sigma(ref.model, plan.spec.planner.noise, flight.noise)
    report(progress, 1, 4, "reconstruct")
    flown, screen = screen_samples(
        flight.samples,
        plan.window,
        ref.flow,
        keep_outside_record=keep_outside_record,
        held=getattr(flight, "held", 0),
        tolerance=plan.spec.mission.start_tolerance / plan.spec.geo.time_scale,
    )
    if not len(flown):
        why = "; ".join(w.message for w in screen.warnings())
        raise DcsError(f"no flow samples left to reconstruct from: {why}")
    est_f = ref.estimate(flown, sigma)
    rep_f = est_f.report(ref.snapshots)
    dt = float(np.median(np.diff(flown.t))) if len(flown) > 1 else SAMPLE_DT
    dt = max(dt, 1e-3, plan.trajectory.duration / MAX_PATH_SAMPLES)
    planned = reconstruct_path(plan, ref, dt, sigma)
    report(progress, 2, 4, "track offset")
    t_off, dist = track_offset(plan, flight.track)
    review = FlightReview(
        samples=len(flown),
        error=rep_f.error,
        floor=rep_f.floor,
        planned_error=planned.report.error,
        planned_samples=len(planned.samples),
        offset_mean=float(dist.mean()) if dist.size else None,
        offset_max=float(dist.max()) if dist.size else None,
        sigma=sigma,
        noise_source=source,
        t0=flight.t0,
        time_origin=flight.time_origin,
        seconds=0.0,
        report=rep_f,
        planned_report=planned.report,
        estimate=est_f,
        coverage=coverage(plan, np.asarray(flown.t, dtype=float)),
        screen=screen,
    )
    review.warnings = screen.warnings() + flight_warnings(plan, flight, review)
    review.warnings += rep_f.warnings
    if outdir is not None:
        report(progress, 3, 4, "figures")
        review.figures = _write_figures(
            Path(outdir),
            plan,
            ref.snapshots,
            planned,
            (est_f, rep_f, flight.track),
            flown,
            (t_off, dist),
        )
    review.seconds = time.perf_counter() - started
    report(progress, 4, 4, "done")
    return review


def plan_figures(plan: Plan, reference: Reference, outdir: str | Path) -> tuple[list[str], dict]:
    """``waypoints.png``, ``trajectory.png`` and ``reconstruction.png`` (the field from the
    planned path's samples, every ``SAMPLE_DT`` or, on a long path, :data:`MAX_PATH_SAMPLES`
    of them) of ``plan`` in ``outdir``; returns their paths and the path's reconstruction
    (``error``, ``floor``, ``ratio``, ``predicted``, ``window``, ``noise``, ``text``: its
    account in words, ``warnings``)."""
    from dcs_gcs.viz.reconstruction import reconstruction_figure
    from dcs_gcs.viz.trajectory import plot_trajectory, plot_waypoints

    out = make_directory(outdir)
    paths = [out / "waypoints.png", out / "trajectory.png", out / "reconstruction.png"]
    path = reconstruct_path(
        plan, reference, max(SAMPLE_DT, plan.trajectory.duration / MAX_PATH_SAMPLES)
    )
    s, rep = path.samples, path.report
    when = float(min(s.t[-1], reference.snapshots.t[-1]))
    try:
        plot_waypoints(reference.snapshots, plan, paths[0])
        plot_trajectory(reference.flow, plan, paths[1])
        reconstruction_figure(
            reference.snapshots,
            path.estimate,
            when,
            (s.t, s.x, s.y),
            path=paths[2],
            report=rep,
            plan=plan,
        )
    except OSError as exc:
        raise DcsError(f"{out}: cannot write a figure ({exc.strerror})") from None
    recon = {
        "error": rep.error,
        "floor": rep.floor,
        "ratio": rep.ratio,
        "predicted": rep.predicted,
        "window": rep.window,
        "noise": path.sigma,
        "text": rep.describe(),
        "warnings": [w.to_dict() for w in rep.warnings],
    }
    return [str(p) for p in paths], recon


def _write_figures(
    outdir: Path,
    plan: Plan,
    snaps: Snapshots,
    planned: PathReconstruction,
    flown: tuple[MovingEstimate, ReconstructionReport, Track],
    flown_samples: FlowSamples,
    offset: tuple[np.ndarray, np.ndarray],
) -> list[str]:
    """The reconstruction (Fig. 6 style), error-over-time and planned-vs-flown (Fig. 8)
    figures, in the plan's units with its waypoints; ``offset`` the track's offset from the
    plan ``(times, metres)``; returns their paths."""
    from dcs_gcs.viz.axes import Units
    from dcs_gcs.viz.reconstruction import (
        comparison_figure,
        error_figure,
        reconstruction_figure,
    )

    est_f, rep_f, track = flown
    make_directory(outdir)
    s = flown_samples
    t_mid = float(np.median(s.t))
    paths = [outdir / name for name in FIGURES]
    try:
        reconstruction_figure(
            snaps, est_f, t_mid, track=(s.t, s.x, s.y), path=paths[0], report=rep_f, plan=plan
        )
        error_figure(
            {"planned path": planned.report, "flown track": rep_f},
            path=paths[1],
            units=Units.of(plan.spec.geo),
        )
        comparison_figure(
            snaps,
            (planned.estimate, planned.report, _tuple(planned.track)),
            (est_f, rep_f, _tuple(track)),
            t_mid,
            offset=offset,
            path=paths[2],
            plan=plan,
        )
    except OSError as exc:
        raise DcsError(f"{outdir}: cannot write a figure ({exc.strerror})") from None
    return [str(p) for p in paths]


def _tuple(track: Track) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (track.t, track.x, track.y)
