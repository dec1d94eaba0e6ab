"""The analysis: one reference per flow, one noise rule, and the review of a flight."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from dask.callbacks import Callback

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
    spectrum,
)
from dcs_gcs.errors import DcsError, FlowDataError
from dcs_gcs.flow import DoubleGyre, FlowSamples, Snapshots, Track, gridded, netcdf, sample
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.planner import build_reference, plan_mission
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


# --------------------------------------------------------------------------- a lazy flow
#: The double gyre in metres and seconds: a 2 km x 1 km basin, 1000 s per time unit (0.3 m/s,
#: a period of 10^4 s), 401 snapshots 50 s apart, as a file of plain x/y in metres.
LENGTH, TIME = 1000.0, 1000.0


class LargestResult(Callback):
    """The largest result (bytes) any dask compute returned while active: what the local
    scheduler still holds when a compute finishes is exactly its result (``state["cache"]``,
    see :mod:`dask.local`), so a compute of the whole record would show its size."""

    def __init__(self):
        self.largest = 0
        self.computes = 0

    def _finish(self, dsk, state, errored):
        self.computes += 1
        held = sum(getattr(value, "nbytes", 0) for value in state["cache"].values())
        self.largest = max(self.largest, held)


@pytest.fixture(scope="module")
def gyre_file(tmp_path_factory):
    """The file, stored in chunks of 25 snapshots, and the size of its snapshots as float64."""
    xr = pytest.importorskip("xarray")
    g = DoubleGyre(nx=30, ny=15, dt=0.05)
    grid = g.grid()
    x, y, t = grid.x, grid.y, grid.t
    u, v = g.velocity(x[None, None, :], y[None, :, None], t[:, None, None])
    speed = {"units": "m s-1"}
    ds = xr.Dataset(
        {"u": (("time", "y", "x"), u * LENGTH / TIME, speed),
         "v": (("time", "y", "x"), v * LENGTH / TIME, speed)},
        coords={"time": ("time", t * TIME, {"units": "seconds since 2024-01-01"}),
                "y": ("y", y * LENGTH, {"units": "m"}), "x": ("x", x * LENGTH, {"units": "m"})},
    )  # fmt: skip
    path = tmp_path_factory.mktemp("lazy") / "gyre.nc"
    ds.to_netcdf(path, encoding={k: {"chunksizes": (25, y.size, x.size)} for k in ("u", "v")})
    return path, 16 * u.size


def _plan_file(path, load: str):
    """Reference, plan (2 waypoints, one ordering) and a review of the plan flown exactly,
    the file loaded ``load`` (eager or lazy), and what dask computed on the way."""
    spec = MissionSpec()
    spec.flow.source, spec.flow.load = str(path), load
    spec.planner.m, spec.planner.c2, spec.planner.ordering = 2, 1, "shuffle"
    spec.trajectory.nodes = 6
    with LargestResult() as seen:
        ref = build_reference(spec)
        plan = plan_mission(spec, context=ref)
        flown = reconstruct_path(plan, ref, 20.0)
        review = review_flight(plan, Flight(flown.samples, flown.track, 0.0), reference=ref)
    return ref, plan, review, seen


@pytest.fixture(scope="module")
def eager_plan(gyre_file):
    return _plan_file(gyre_file[0], "eager")


@pytest.fixture(scope="module")
def lazy_plan(gyre_file):
    """The plan on the file opened lazily with memory shares scaled to it: time chunks of 20
    snapshots (1/20 of the record), a frame cache of a quarter of it."""
    path, size = gyre_file
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(netcdf, "CHUNK_BYTES", size // 40)  # per component: 20 snapshots
        mp.setattr(gridded, "FRAME_CACHE_BYTES", size // 4)
        return _plan_file(path, "lazy")


def test_a_lazy_flow_plans_as_the_flow_in_memory(eager_plan, lazy_plan):
    """The same file loaded eagerly and lazily (dask, time chunks read as needed): the same
    temporal model, sigma, waypoints, order and J, and the same review of the plan."""
    (ref_e, plan_e, review_e, _), (ref_l, plan_l, review_l, seen) = eager_plan, lazy_plan
    assert not ref_e.snapshots.lazy and ref_l.flow.lazy and ref_l.snapshots.lazy
    assert ref_l.snapshots.lazy_matrix().numblocks == (2, 21)
    assert seen.computes > 20  # it was read lazily, a part at a time
    assert ref_l.model.describe() == ref_e.model.describe()
    assert ref_l.sigma == pytest.approx(ref_e.sigma, rel=1e-12)
    assert ref_l.model.floor_ == pytest.approx(ref_e.model.floor_, rel=1e-8)
    np.testing.assert_array_equal(plan_l.waypoints, plan_e.waypoints)
    np.testing.assert_array_equal(plan_l.indices, plan_e.indices)
    assert plan_l.order == plan_e.order
    for key in ("D", "E", "F", "J"):
        assert getattr(plan_l.costs, key) == pytest.approx(getattr(plan_e.costs, key), rel=1e-9)
    assert plan_l.selection["error"] == pytest.approx(plan_e.selection["error"], rel=1e-9)
    for name in ("error", "planned_error", "floor"):
        assert getattr(review_l, name) == pytest.approx(getattr(review_e, name), rel=1e-8)


def test_planning_on_a_lazy_flow_never_reads_the_whole_record(lazy_plan):
    """No dask compute from the file's opening to the review returned as much as a third of
    the record; the instrument does see the full-matrix materialisation it watches for."""
    ref, _, _, seen = lazy_plan
    size = 16 * ref.snapshots.n_locations * ref.snapshots.n_snapshots
    assert 0 < seen.largest < size / 3
    assert "_matrix" not in ref.snapshots.__dict__  # Snapshots.matrix() never called
    with LargestResult() as whole:
        ref.snapshots.matrix()
    assert whole.largest >= size / 2  # u, then v: each half of the record at once


def test_the_exact_spectrum_of_a_lazy_flow_is_refused_the_randomised_one_is_not():
    import dask.array as da

    s = sample(DoubleGyre(nx=12, ny=6, dt=0.5))
    lazy = Snapshots(s.x, s.y, s.t, da.from_array(s.u, chunks=10), da.from_array(s.v, chunks=10),
                     s.valid)  # fmt: skip
    with pytest.raises(DcsError, match=r"exact spectrum needs the whole snapshot matrix .*--load"):
        spectrum(lazy, exact=True)
    lazy_s, eager_s = spectrum(lazy).singular_values_, spectrum(s).singular_values_
    np.testing.assert_allclose(lazy_s, eager_s, rtol=0, atol=1e-12 * eager_s[0])


def test_the_sizing_design_of_a_huge_domain_is_bounded():
    """A crossing of a domain 10^6 times the gyre's at half v_max, every SAMPLE_DT: sampled
    more coarsely, at most MAX_DESIGN_SAMPLES points (was 5e8 samples, a 76 GiB allocation,
    found by the fuzz target), still from start to goal over the crossing's time."""
    from dcs_gcs.analysis import MAX_DESIGN_SAMPLES, straight_design

    spec = MissionSpec()
    spec.trajectory.start, spec.trajectory.goal = [0.0, 0.0], [2e6, 1e6]
    spec.trajectory.v_max = 0.7
    t, x, y = straight_design(spec)
    assert t.size == MAX_DESIGN_SAMPLES
    assert (x[0], y[0], x[-1], y[-1]) == (0.0, 0.0, 2e6, 1e6)
    assert t[-1] - t[0] == pytest.approx(np.hypot(2e6, 1e6) / (0.5 * spec.trajectory.v_max))


def test_a_flow_that_does_not_change_in_time_is_refused():
    """A steady or zero flow has nothing to sense: its error figures would be 0 / 0."""
    from dcs_gcs.analysis import spectrum
    from dcs_gcs.flow import GriddedFlow

    x, y, t = np.linspace(0, 2, 6), np.linspace(0, 1, 4), np.arange(5.0)
    steady = np.broadcast_to(np.sin(x)[None, None, :] + y[None, :, None], (5, 4, 6))
    for u, message in ((steady, "does not change in time"), (0 * steady, "zero everywhere")):
        snaps = sample(GriddedFlow(x, y, t, u, u, source="steady.npz"))
        for fit in (fit_pod, spectrum):
            with pytest.raises(FlowDataError, match=message):
                fit(snaps)
    changing = steady * (1 + 1e-6 * t)[:, None, None]  # a fluctuation of 1e-6: kept
    assert fit_pod(sample(GriddedFlow(x, y, t, changing, changing))).total_energy_ > 0
