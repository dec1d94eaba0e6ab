"""The analysis: one reference per flow, one noise rule, and the review of a flight."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from dcs_gcs.analysis import (
    DEFAULT_NOISE,
    FIGURES,
    NOISE_SOURCES,
    POD_MODES,
    LiveReconstruction,
    Reference,
    fit_pod,
    noise_sigma,
    reconstruct_path,
    review_flight,
)
from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import DoubleGyre, FlowSamples, Track, sample
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.reconstruct import KalmanReconstructor
from dcs_gcs.spec import MissionSpec


@pytest.fixture(scope="module")
def reference():
    return Reference.fit(DoubleGyre(dt=0.1))


@pytest.fixture
def plan():
    t = np.linspace(0.0, 6.0, 25)
    xy = np.column_stack([0.1 + 0.3 * t, 0.5 + 0.3 * np.sin(t)])
    vel = np.column_stack([np.full_like(t, 0.3), 0.3 * np.cos(t)])
    traj = Trajectory(t, xy, vel, [0, 12, 24])
    return Plan(MissionSpec(), xy[[12]], [0], [0], traj, {"D": 6.0, "E": 0.0, "F": 0.0, "J": 6.0})


@dataclass
class Flight:
    """A flight as the link reads it from a log (analysis.FlightData)."""

    samples: FlowSamples
    track: Track
    noise: float
    t0: float = 0.0
    time_origin: float = 0.0


def test_one_noise_rule(reference):
    model = reference.model
    assert noise_sigma(model, 0.02, 0.005) == (0.005, NOISE_SOURCES[0])  # the sensor first
    assert noise_sigma(model, 0.02, 0.0) == (0.02, NOISE_SOURCES[1])
    assert noise_sigma(model, 0.0, float("nan")) == (
        DEFAULT_NOISE * model.velocity_rms_,
        NOISE_SOURCES[2],
    )
    assert reference.sigma == pytest.approx(DEFAULT_NOISE * model.velocity_rms_)


def test_the_reference_depends_on_the_flow_only():
    """Specs that differ in seed (or anything but the modes they select with) get the same
    reference; a selection of more modes gets a POD of twice as many."""
    flow = DoubleGyre(dt=0.1)
    a, b = MissionSpec(), MissionSpec()
    b.planner.seed, b.planner.noise = 7, 0.03
    ra, rb = Reference.build(a, flow), Reference.build(b, flow)
    assert ra.pod.modes_.shape[1] == POD_MODES
    np.testing.assert_array_equal(ra.pod.modes_, rb.pod.modes_)
    assert ra.model.describe() == rb.model.describe() and rb.sigma == 0.03
    assert fit_pod(sample(flow), modes=30).modes_.shape[1] == 60


def test_a_flight_that_flew_the_plan_reviews_as_the_plan(reference, plan, tmp_path):
    """The flown samples are the planned path's (same rate, noise and seed) and the track is
    the plan: the flown error is the planned one, the offset zero, the figures written."""
    sigma = 0.004
    path = reconstruct_path(plan, reference, 0.02, sigma)
    flight = Flight(path.samples, path.track, noise=sigma)
    review = review_flight(plan, flight, reference=reference, outdir=tmp_path)
    assert review.noise_source == "sensor" and review.sigma == sigma
    assert review.error == pytest.approx(review.planned_error, rel=1e-12)
    assert review.planned_error == pytest.approx(path.report.error, rel=1e-12)
    predicted = review.report.predicted  # floor, propagated bias and noise
    assert review.floor <= review.error and predicted / 1.5 <= review.error <= 1.5 * predicted
    assert review.offset_max == pytest.approx(0.0, abs=1e-9)
    assert [p.rsplit("/", 1)[-1] for p in review.figures] == list(FIGURES)
    assert all((tmp_path / name).read_bytes()[:4] == b"\x89PNG" for name in FIGURES)
    data = review.to_dict()
    assert data["noise_source"] == "sensor" and data["offset"]["max"] == review.offset_max


def test_a_flight_without_reported_noise_takes_the_spec_noise(reference, plan):
    path = reconstruct_path(plan, reference, 0.05)
    off = Track(path.track.t, path.track.x + 0.01, path.track.y)  # 0.01 units east
    plan.spec.planner.noise = 0.006
    review = review_flight(plan, Flight(path.samples, off, noise=0.0), reference=reference)
    assert (review.sigma, review.noise_source) == (0.006, "planner.noise")
    assert review.offset_mean == pytest.approx(0.01 * plan.spec.geo.length_scale)


def test_live_reconstruction_fuses_new_samples_only(reference, plan):
    """Fed in two parts, the causal filter ends where the same filter fed all samples at
    once does."""
    path = reconstruct_path(plan, reference, 0.05)
    s = path.samples
    live = LiveReconstruction(reference, reference.sigma)
    half = FlowSamples(*(a[: len(s) // 2] for a in (s.t, s.x, s.y, s.u, s.v)))
    live.update(half)
    assert live.fused == len(half)
    estimate, report = live.update(s)
    assert live.fused == len(s) and report.samples == len(s)
    once = KalmanReconstructor(reference.model, reference.sigma).update(s.t, s.x, s.y, s.u, s.v)
    np.testing.assert_allclose(estimate.theta, once.estimate.theta, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(estimate.state, once.estimate.state, rtol=1e-6, atol=1e-9)


def _part(samples: FlowSamples, keep: np.ndarray) -> FlowSamples:
    return FlowSamples(
        *(np.asarray(a)[keep] for a in (samples.t, samples.x, samples.y, samples.u, samples.v))
    )


def test_a_flow_with_nothing_to_sense_is_refused():
    """A vanishing flow (1 % of its RMS speed would underflow the E term's squares)."""
    with pytest.raises(FlowDataError, match=r"^double-gyre\(A=1e-12, .*there is nothing to sense"):
        Reference.fit(DoubleGyre(A=1e-12, dt=0.1))


def test_a_flight_cut_short_is_reviewed_with_a_warning(reference, plan):
    """A log that covers part of the planned span (the flight was cut short) gives an error
    far above the plan's: the review says so, with its coverage."""
    path = reconstruct_path(plan, reference, 0.05)
    whole = review_flight(plan, Flight(path.samples, path.track, 0.0), reference=reference)
    assert whole.coverage == pytest.approx(1.0) and whole.warnings == []
    early = path.samples.t <= 1.2  # a fifth of the 6-unit plan
    cut = review_flight(
        plan, Flight(_part(path.samples, early), path.track, 0.0), reference=reference
    )
    assert cut.coverage == pytest.approx(0.2, abs=0.02)
    share = f"cover {100 * cut.coverage:.0f} % of the planned time span"
    flight = [w for w in cut.warnings if w.code == "cut-short"]
    assert len(flight) == 1 and share in flight[0].message
    assert "a flight cut short" in flight[0].message and f"{cut.ratio:.3g}x" in flight[0].message
    assert cut.to_dict()["warnings"] == [w.to_dict() for w in cut.warnings]
    assert cut.to_dict()["coverage"] == cut.coverage


def test_samples_off_the_plans_clock_and_left_out_are_warned(reference, plan):
    path = reconstruct_path(plan, reference, 0.05)
    s = path.samples
    late = FlowSamples(s.t + 100.0, s.x, s.y, s.u, s.v)  # the wrong --t0
    review = review_flight(plan, Flight(late, path.track, 0.0), reference=reference)
    assert any("are outside the plan's flow window" in w.message for w in review.warnings)
    flight = Flight(s, path.track, 0.0)
    flight.dropped, flight.rejected = 3, 2
    review = review_flight(plan, flight, reference=reference)
    assert [w.message for w in review.warnings if w.code != "outside-record"][:2] == [
        "3 flow samples without a position fix were left out",
        "2 messages with values that cannot be real (not finite, latitude or longitude out "
        "of range) were left out",
    ]
