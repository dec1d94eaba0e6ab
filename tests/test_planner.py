"""Algorithm 1 end to end on a coarse double gyre (a shared context keeps it quick)."""

import json
import re

import numpy as np
import pytest
import shapely

from dcs_gcs.analysis import Reference
from dcs_gcs.errors import Cancelled, InfeasibleError, SpecError
from dcs_gcs.flow import DoubleGyre, GriddedFlow, load_flow, sample, save_npz
from dcs_gcs.plan import Plan
from dcs_gcs.planner import build_reference, plan_mission
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct import HarmonicModel
from dcs_gcs.spec import MissionSpec


@pytest.fixture(scope="module")
def ctx(gyre_reference):
    return gyre_reference


def small_spec(**planner) -> MissionSpec:
    spec = MissionSpec()
    spec.planner.m = 3
    spec.planner.c2 = 3
    spec.planner.candidates = 2
    spec.trajectory.nodes = 6
    for key, value in planner.items():
        setattr(spec.planner, key, value)
    return spec


@pytest.fixture(scope="module")
def planned(ctx):
    calls = []
    plan = plan_mission(small_spec(), progress=lambda *a: calls.append(a), context=ctx)
    return plan, calls


def test_plan_is_the_best_ordering(planned):
    plan, _ = planned
    ok = [o for o in plan.orderings if o.success]
    best = min(ok, key=lambda o: o.J)
    assert plan.order == best.order
    assert plan.costs["J"] == pytest.approx(best.J)
    assert sorted(plan.order) == [0, 1, 2]
    assert {o.source for o in plan.orderings} == {"search", "shuffle"}
    traj = plan.trajectory
    np.testing.assert_allclose(traj.xy[traj.waypoint_nodes[1:-1]], plan.ordered_waypoints)
    np.testing.assert_allclose(traj.xy[0], [0.1, 0.1])
    np.testing.assert_allclose(traj.xy[-1], [1.9, 0.9])
    np.testing.assert_array_equal(traj.velocity[[0, -1]], 0.0)  # rest_at_ends, the default
    c = plan.costs
    assert c["J"] == pytest.approx(c["D"] + 1000 * c["E"] + c["F"])


def test_ordering_summary_reports_the_winner_and_the_gain(planned):
    plan, _ = planned
    s = plan.solver["ordering"]
    search = min(o.J for o in plan.orderings if o.source == "search" and o.success)
    shuffle = min(o.J for o in plan.orderings if o.source == "shuffle" and o.success)
    assert s["best_search_J"] == pytest.approx(search)
    assert s["best_shuffle_J"] == pytest.approx(shuffle)
    assert s["search_gain"] == pytest.approx(shuffle - search)
    assert s["winner"] == ("search" if search <= shuffle else "shuffle")


def test_selection_report_and_solver_stats(planned):
    plan, _ = planned
    assert plan.selection["method"] == "optimal"
    assert len(plan.selection["waypoints"]) == 3
    assert plan.selection["sigma"] > 0
    assert plan.solver["solves"] == len({tuple(o.order) for o in plan.orderings if o.success})
    assert plan.solver["max_speed_excess"] <= 1e-6
    assert plan.solver["max_acceleration"] <= plan.spec.trajectory.a_max + 1e-6
    assert plan.solver["build_seconds"] > 0


def test_progress_reaches_the_total(planned):
    _, calls = planned
    assert calls[0][0] == 0
    done, total, label = calls[-1]
    assert done == total and label == "done"
    assert all(d <= t for d, t, _ in calls)
    assert any(label.startswith("search") for _, _, label in calls)


def test_plan_survives_json(planned, tmp_path):
    plan, _ = planned
    plan.save(tmp_path / "plan.json")
    back = Plan.load(tmp_path / "plan.json")
    np.testing.assert_array_equal(back.trajectory.xy, plan.trajectory.xy)
    np.testing.assert_array_equal(back.trajectory.velocity, plan.trajectory.velocity)
    assert back.order == plan.order and back.costs == plan.costs
    assert [o.order for o in back.orderings] == [o.order for o in plan.orderings]
    assert back.spec.to_dict() == plan.spec.to_dict()


def test_shuffles_only_like_the_paper(ctx):
    plan = plan_mission(small_spec(ordering="shuffle", method="cs", c1=3), context=ctx)
    assert {o.source for o in plan.orderings} == {"shuffle"}
    assert 1 <= len(plan.orderings) <= 3
    assert plan.selection["method"] == "cs" and plan.selection["trials"] == 3


def test_cancel_from_the_progress_callback(ctx):
    def cancel(done, total, label):
        if label.startswith("search"):
            raise Cancelled("cancelled by the operator")

    with pytest.raises(Cancelled):
        plan_mission(small_spec(), progress=cancel, context=ctx)


def test_start_outside_the_domain_is_named_as_bad_input(ctx):
    spec = small_spec()
    spec.trajectory.start = [-0.5, 0.2]
    with pytest.raises(SpecError, match=r"trajectory.start \(-0.5, 0.2\) is outside") as info:
        plan_mission(spec, context=ctx)
    assert info.value.exit_code == 2


def test_a_start_within_the_keep_out_margin_is_named(ctx):
    spec = small_spec(keep_out=[[0.2, 0.4, 0.0, 0.3]])  # 10 m from the start (0.1, 0.1)
    spec.planner.keep_out_margin = 12.0
    with pytest.raises(InfeasibleError) as info:
        plan_mission(spec, context=ctx)
    assert str(info.value) == (
        "trajectory.start (0.1, 0.1) is 10 m from a keep-out area or a masked cell, closer "
        "than planner.keep_out_margin = 12 m (move it, or lower the margin)"
    )


def test_waypoints_are_chosen_beyond_the_keep_out_margin(ctx):
    from dcs_gcs.planner import select

    box = [0.8, 1.2, 0.2, 0.8]  # over the double gyre's most informative middle

    def metres(margin: float) -> np.ndarray:  # from the box, at 100 m per domain unit
        points = select(small_spec(keep_out=[box], keep_out_margin=margin), ctx).points
        return 100 * shapely.distance(shapely.points(points), shapely.box(0.8, 0.2, 1.2, 0.8))

    assert metres(20.0).min() > 20.0
    assert metres(0.0).min() < 20.0  # without the margin a waypoint was that close


def test_a_mission_longer_than_the_record_is_refused_before_the_nlp(tmp_path):
    from tests.flow import ocean_files as of

    path = tmp_path / "eddy.nc"
    of.write_cmems(path)  # 24 h over 120 km: five waypoints at 2 m/s need longer
    spec = MissionSpec.from_dict({"flow": {"source": str(path)}})
    labels = []
    with pytest.raises(InfeasibleError) as info:
        plan_mission(spec, progress=lambda d, n, label: labels.append(label))
    text = str(info.value)
    assert "the mission needs about" in text and "only 8.64e+04 s of flow are left" in text
    assert "86400 s, 9 snapshots" in text
    assert not any(label.startswith(("search ", "shuffle ")) for label in labels)  # no NLP ran
    spec.trajectory.t0 = 90000.0
    with pytest.raises(InfeasibleError, match=r"trajectory\.t0 = 90000 is outside the flow record"):
        plan_mission(spec)


def test_a_gridded_copy_of_the_gyre_plans_like_the_analytic_one(planned, tmp_path):
    """The double gyre saved as a .npz file on its own grid: the same snapshots, so the
    same waypoints and the same E model; the NLP sees the file's spline, and J is within 2 %
    (the optimum is local: D and F trade off by several per cent between the two flows)."""
    analytic, _ = planned
    path = tmp_path / "gyre.npz"
    save_npz(path, DoubleGyre(dt=0.1))
    flow = load_flow(path)
    assert isinstance(flow, GriddedFlow)
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    model = HarmonicModel().fit(pod, snaps, period=flow.period)
    ctx = Reference(flow, snaps, pod, model, 0.01 * model.velocity_rms_)
    plan = plan_mission(small_spec(), context=ctx)
    np.testing.assert_array_equal(plan.waypoints, analytic.waypoints)
    assert plan.costs["J"] == pytest.approx(analytic.costs["J"], rel=0.02)
    assert plan.solver["max_speed_excess"] <= 1e-6


def test_an_ordering_over_the_iteration_cap_is_skipped_and_the_plan_goes_on(ctx, planned):
    """The cap is set to what the longest ordering took uncapped (the iterations the cap
    counts): exactly the orderings that need that many are skipped, with the reason, and
    the plan is the best of the others."""
    uncapped, _ = planned
    counts = {tuple(o.order): o.iterations for o in uncapped.orderings}
    cap = max(counts.values())
    assert min(counts.values()) < cap  # the default set has orderings of unequal effort
    plan = plan_mission(small_spec(max_iterations=cap), context=ctx)
    for o in plan.orderings:
        if counts[tuple(o.order)] >= cap:
            assert not o.success and o.iterations == cap
            assert re.fullmatch(rf"max_iterations = {cap} reached after [\d.]+ s", o.skipped)
        else:
            assert o.success and o.skipped is None and o.iterations == counts[tuple(o.order)]
    finished = [o for o in uncapped.orderings if counts[tuple(o.order)] < cap]
    best = min(finished, key=lambda o: o.J)
    assert plan.order == best.order and plan.costs["J"] == pytest.approx(best.J)
    assert plan.solver["skipped"] == len({k for k, c in counts.items() if c >= cap})
    back = Plan.from_dict(json.loads(json.dumps(plan.to_dict())))
    assert [o.skipped for o in back.orderings] == [o.skipped for o in plan.orderings]


def test_no_ordering_within_the_caps_is_an_infeasible_plan(ctx):
    with pytest.raises(InfeasibleError, match=r"no ordering finished within the caps \(2 of 2"):
        plan_mission(small_spec(max_iterations=1, c2=0, candidates=2), context=ctx)


def test_progress_moves_within_an_ordering(planned):
    _, calls = planned
    inside = [(d, label) for d, _, label in calls if " it, " in label]
    assert inside and all(d != int(d) for d, _ in inside)  # between the orderings' steps
    assert re.fullmatch(r"search 1/\d+: \d+ it, [\d.]+ s", inside[0][1])


def test_context_chooses_the_temporal_model_and_the_plan_states_its_error():
    from dcs_gcs.reconstruct import SpectralModel

    spec = small_spec()
    spec.flow.period = 10.0  # the double gyre's, given by the user
    ctx = build_reference(spec, flow=DoubleGyre(nx=30, ny=15, dt=0.1))
    assert isinstance(ctx.model, SpectralModel) and ctx.model.period_ == 10.0
    assert ctx.model.cross_validation_.estimation is not None  # sized for a typical path
    plan = plan_mission(spec, context=ctx)
    model = plan.selection["temporal_model"]
    assert model["kind"] == "spectral" and model["floor"] == pytest.approx(ctx.model.floor_)
    parts = plan.selection["expected_error"]
    assert parts["record"]["total"] == pytest.approx(plan.costs["E"], rel=1e-6)
    assert parts["record"]["floor"] == pytest.approx(ctx.model.floor_)
    t = plan.trajectory.t
    assert parts["window"]["span"] == [pytest.approx(t[0]), pytest.approx(t[-1])]
    assert isinstance(plan.warnings, list)
    assert all({"code", "message", "data"} <= set(w) for w in plan.warnings)
    back = Plan.from_dict(plan.to_dict())
    assert back.warnings == plan.warnings
