import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dcs_gcs.errors import SpecError
from dcs_gcs.flow import Track
from dcs_gcs.flow.clock import FlowClock
from dcs_gcs.plan import Costs, OrderingResult, Plan, Trajectory, track_offset
from dcs_gcs.spec import MissionSpec


def _trajectory(waypoint_nodes=(0, 4, 8)) -> Trajectory:
    t = np.linspace(0.0, 2.0, 9)
    xy = np.column_stack([0.1 + 0.9 * t, 0.1 + 0.4 * np.sin(t)])
    vel = np.column_stack([np.full_like(t, 0.9), 0.4 * np.cos(t)])
    return Trajectory(t, xy, vel, list(waypoint_nodes))


def test_hermite_is_exact_at_nodes_and_c1():
    traj = _trajectory()
    pos, vel = traj.at(traj.t)
    np.testing.assert_allclose(pos, traj.xy, atol=1e-12)
    np.testing.assert_allclose(vel, traj.velocity, atol=1e-12)
    eps = 1e-7
    left = traj.at(traj.t[3] - eps)[1]
    right = traj.at(traj.t[3] + eps)[1]
    np.testing.assert_allclose(left, right, atol=1e-5)


def test_hermite_reproduces_cubic_exactly():
    t = np.array([0.0, 0.7, 1.5, 3.0])
    f = lambda s: np.column_stack([s**3 - s, 2 * s**2])  # noqa: E731
    df = lambda s: np.column_stack([3 * s**2 - 1, 4 * s])  # noqa: E731
    traj = Trajectory(t, f(t), df(t), [0, 3])
    s = np.linspace(0, 3, 101)
    pos, vel = traj.at(s)
    np.testing.assert_allclose(pos, f(s), atol=1e-12)
    np.testing.assert_allclose(vel, df(s), atol=1e-11)


def test_velocity_is_derivative_of_position():
    traj = _trajectory()
    s = np.linspace(0.01, 1.99, 57)
    h = 1e-6
    numeric = (traj.at(s + h)[0] - traj.at(s - h)[0]) / (2 * h)
    np.testing.assert_allclose(traj.at(s)[1], numeric, atol=1e-6)


def test_sample_includes_last_node():
    times, pos, _ = _trajectory().sample(0.3)
    assert times[-1] == 2.0 and np.allclose(pos[-1], _trajectory().xy[-1])


def test_rejects_inconsistent_nodes():
    with pytest.raises(ValueError):
        Trajectory([0.0, 0.0], [[0, 0], [1, 1]], [[0, 0], [0, 0]], [0, 1])
    with pytest.raises(ValueError):
        Trajectory([0.0, 1.0], [[0, 0]], [[0, 0], [0, 0]], [0, 1])


def _plan() -> Plan:
    return Plan(
        spec=MissionSpec(),
        waypoints=[[0.5, 0.5], [1.2, 0.3]],
        indices=[10, 20],
        order=[1, 0],
        trajectory=_trajectory((0, 3, 5, 8)),  # start, 2 waypoints, goal
        costs={"D": 2.0, "E": 0.1, "F": 0.5, "J": 2.15},
        selection={"method": "optimal", "error": np.float64(1e-3)},
    )


def test_plan_json_round_trip(tmp_path):
    plan = _plan()
    path = tmp_path / "new" / "plan.json"  # parent directories are created
    plan.save(path)
    back = Plan.load(path)
    assert back.spec == plan.spec
    np.testing.assert_array_equal(back.waypoints, plan.waypoints)
    np.testing.assert_array_equal(back.trajectory.xy, plan.trajectory.xy)
    np.testing.assert_array_equal(back.ordered_waypoints, [[1.2, 0.3], [0.5, 0.5]])
    assert back.costs == plan.costs and back.selection["error"] == 1e-3


@pytest.mark.parametrize(
    ("mutate", "fragment"),
    [
        (lambda d: d.update(schema_version=99), "schema_version 99"),
        (lambda d: d.pop("trajectory"), "missing field 'trajectory'"),
        (lambda d: d["trajectory"].update(t=[0, 0]), "trajectory.xy must be a list of 2 rows"),
        (lambda d: d["trajectory"].update(t=[0, 0, *range(1, 8)]), "strictly increasing"),
        (lambda d: d["trajectory"].update(t=[0.5]), "trajectory.t must be a list of at least 2"),
        (lambda d: d["spec"]["planner"].update(m=-1), "planner.m"),
    ],
)
def test_bad_plan_files(tmp_path, mutate, fragment):
    data = _plan().to_dict()
    mutate(data)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SpecError) as info:
        Plan.load(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


def test_not_json(tmp_path):
    path = tmp_path / "plan.json"
    path.write_text("{not json")
    with pytest.raises(SpecError, match="not valid JSON"):
        Plan.load(path)


def test_costs_are_a_typed_record():
    plan = _plan()
    assert isinstance(plan.costs, Costs) and plan.costs.J == plan.costs["J"] == 2.15
    assert plan.costs.known and plan.costs.line() == "D 2  E 0.1  F 0.5  J 2.15"
    partial = Costs.of({"D": 2.0, "J": float("nan")})  # missing and non-finite: not known
    assert (partial.E, partial.J) == (None, None) and not partial.known
    assert partial.text("J") == "-"
    with pytest.raises(ValueError, match="unknown cost 'K'"):
        Costs.of({"K": 1.0})
    with pytest.raises(KeyError):
        plan.costs["K"]


def test_failed_orderings_are_saved_with_null_costs(tmp_path):
    plan = _plan()
    plan.orderings = [
        OrderingResult([1, 0], "search", 2.0, 0.1, 0.5, 2.15, True, 10, 0.1),
        OrderingResult([0, 1], "shuffle", float("nan"), None, None, None, False),
    ]
    path = tmp_path / "plan.json"
    plan.save(path)
    saved = json.loads(path.read_text())  # strict JSON: no NaN
    assert saved["schema_version"] == 3
    assert [saved["orderings"][1][k] for k in "DEFJ"] == [None] * 4
    back = Plan.load(path)
    assert back.orderings[1].costs == Costs() and back.orderings[0].costs == plan.costs


def test_a_version_1_plan_still_loads(tmp_path):
    """Version 1 saved a failed ordering's costs as 0.0: they are read as unknown."""
    data = _plan().to_dict()
    data["schema_version"] = 1
    failed = {"order": [0, 1], "source": "shuffle", "success": False, "iterations": 0}
    data["orderings"] = [
        {"order": [1, 0], "source": "search", "D": 2.0, "E": 0.1, "F": 0.5, "J": 2.15,
         "success": True, "iterations": 10, "seconds": 0.1},
        {**failed, "D": 0.0, "E": 0.0, "F": 0.0, "J": 0.0, "seconds": 0.0},
    ]  # fmt: skip
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    back = Plan.load(path)
    assert back.costs == _plan().costs
    assert back.orderings[0].J == 2.15 and back.orderings[1].costs == Costs()


def test_track_offset():
    """Metres from each flown fix to the planned position at its time; fixes outside the
    plan's span are left out."""
    t = np.linspace(0, 4, 41)
    xy = np.column_stack([t * 0.5, np.zeros_like(t)])
    plan = _plan()
    plan.trajectory = Trajectory(t, xy, np.tile([0.5, 0.0], (t.size, 1)), [0, 20, 40])
    scale = plan.spec.geo.length_scale
    flown = Track(t[5:-5], t[5:-5] * 0.5 + 0.03, np.full(31, 0.04))
    times, offset = track_offset(plan, flown)
    assert np.allclose(times, t[5:-5]) and np.allclose(offset, 0.05 * scale)
    early = Track(np.array([-1.0, 1.0]), np.array([0.0, 0.5]), np.array([0.0, 0.0]))
    times, offset = track_offset(plan, early)
    assert times.tolist() == [1.0] and offset.tolist() == [0.0]


def test_waypoints_are_numbered_in_visiting_order():
    plan = _plan()  # order [1, 0]: the second selected waypoint is visited first
    assert plan.visit_numbers.tolist() == [2, 1]
    assert plan.order_text() == "1-2" and plan.order_text([0, 1]) == "2-1"


# --------------------------------------------------------------------------- properties
JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.text(max_size=5)
    | st.sampled_from([10**400, 1e308, -1, 0, 2, 1e7]),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner, max_size=2)
    ),
    max_leaves=10,
)


def _paths(tree, prefix=()):
    out = []
    items = (
        tree.items()
        if isinstance(tree, dict)
        else enumerate(tree)
        if isinstance(tree, list)
        else []
    )
    for k, v in items:
        out.append((*prefix, k))
        out += _paths(v, (*prefix, k))
    return out


PLAN_DICT = _plan().to_dict()
PLAN_PATHS = [p for p in _paths(PLAN_DICT) if p[0] != "spec"]  # the spec: tests/test_spec.py


@st.composite
def plan_dicts(draw):
    data = json.loads(json.dumps(PLAN_DICT))
    for path in draw(st.lists(st.sampled_from(PLAN_PATHS), min_size=1, max_size=3)):
        node = data
        try:
            for k in path[:-1]:
                node = node[k]
            if draw(st.integers(0, 9)) == 0 and isinstance(node, dict):
                node.pop(path[-1], None)
            else:
                node[path[-1]] = draw(JSON_VALUES)
        except (KeyError, IndexError, TypeError):
            continue
    return data


@given(plan_dicts())
def test_any_plan_is_consistent_or_an_error_naming_the_key(data):
    try:
        plan = Plan.from_dict(data, where="p.json")
    except SpecError as exc:
        text = str(exc)
        assert text.startswith("p.json: ") and "\n" not in text and len(text) < 500
        return
    traj, m = plan.trajectory, len(plan.waypoints)
    for array in (plan.waypoints, traj.t, traj.xy, traj.velocity):
        assert np.all(np.isfinite(array))
    assert sorted(plan.order) == list(range(m)) and plan.indices.shape == (m,)
    assert traj.xy.shape == traj.velocity.shape == (traj.t.size, 2) and np.all(np.diff(traj.t) > 0)
    nodes = traj.waypoint_nodes
    assert nodes.size == m + 2 and nodes[0] == 0 and nodes[-1] == traj.t.size - 1
    for o in plan.orderings:
        assert sorted(o.order) == list(range(m))
        assert all(v is None or math.isfinite(v) for v in (o.D, o.E, o.F, o.J))
    assert all(v is None or math.isfinite(v) for v in plan.costs.to_dict().values())
    plan.to_dict()  # and it writes back


@given(st.binary(max_size=200))
def test_any_bytes_are_a_plan_or_an_error(tmp_path_factory, raw):
    path = tmp_path_factory.getbasetemp() / "any.json"
    path.write_bytes(raw)
    with pytest.raises(SpecError) as info:
        Plan.load(path)
    assert str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("mutate", "fragment"),
    [
        (lambda d: d["spec"]["mission"].update(altitude=math.nan), "spec: mission.altitude"),
        (lambda d: d["waypoints"][0].__setitem__(0, "0.5"), "waypoints must be a list"),
        (lambda d: d.update(waypoints=[0.5, 0.5, 1.2, 0.3]), "waypoints must be a list"),
        (lambda d: d.update(order=[0, 0]), "order must be a permutation of 0..1"),
        (lambda d: d.update(order=[1.0, 0.0]), "order must be a list of 2 integers"),
        (lambda d: d["trajectory"]["xy"].pop(), "trajectory.xy must be a list of 9 rows"),
        (lambda d: d["trajectory"]["t"].__setitem__(4, math.inf), "trajectory.t must be"),
        (lambda d: d["trajectory"]["xy"][2].__setitem__(1, 1e6), "within 2e+07 m of the origin"),
        (lambda d: d["trajectory"]["xy"][2].__setitem__(1, 1e4), "nodes 1 and 2: 4e+05 m/s"),
        (
            lambda d: d["trajectory"].update(t=[i * 2e4 for i in range(9)]),
            "span of at most 1e+06 s",
        ),
        (lambda d: d["trajectory"].update(waypoint_nodes=[0, 5, 3, 8]), "waypoint_nodes must be"),
        (lambda d: d["costs"].update(J="8.7"), "costs.J: expected a number, got '8.7'"),
        (lambda d: d["costs"].update(K=1.0), "costs: unknown cost 'K'"),
        (lambda d: d.update(orderings=[{"order": [1, 0]}]), "missing field 'orderings[0].source'"),
        (lambda d: d["selection"].update(error=[1]), "selection.error: expected a number"),
        (lambda d: d.update(seconds=True), "seconds: expected a number, got True"),
    ],
)
def test_each_bad_value_is_named_with_its_key(tmp_path, mutate, fragment):
    data = _plan().to_dict()
    mutate(data)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))  # Python writes NaN as NaN: the reader names the key
    with pytest.raises(SpecError) as info:
        Plan.load(path)
    assert str(info.value).startswith(f"{path}: ") and fragment in str(info.value)


def test_json_that_python_accepts_and_the_plan_does_not(tmp_path):
    path = tmp_path / "plan.json"
    text = json.dumps(_plan().to_dict())
    path.write_text(text.replace('"order": [1, 0]', '"order": [1, 0], "order": [0, 1]'))
    with pytest.raises(SpecError, match="the key 'order' appears twice"):
        Plan.load(path)
    path.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(SpecError, match="nested deeper than 32 levels"):
        Plan.load(path)


def test_saved_plans_hold_no_nan(tmp_path):
    plan = _plan()
    plan.selection["ratio"] = np.float64(np.inf)
    plan.solver["gain"] = [np.nan, 1.0]
    plan.save(tmp_path / "plan.json")
    text = (tmp_path / "plan.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = Plan.load(tmp_path / "plan.json")
    assert back.selection["ratio"] is None and back.solver["gain"] == [None, 1.0]


def test_the_plan_keeps_its_flow_clock(tmp_path):
    """Schema 3: the epoch and time scale, with the UTC of t0 and the window for readers."""
    plan = _plan()
    assert not plan.clock.has_epoch and plan.clock.time_scale == plan.spec.geo.time_scale
    plan.clock = FlowClock("2016-02-01T06:00:00Z", plan.spec.geo.time_scale, "flow")
    path = tmp_path / "plan.json"
    plan.save(path)
    saved = json.loads(path.read_text())["clock"]
    t0, t1 = plan.window
    assert saved["window"] == [t0, t1] and saved["t0"] == t0 == plan.schedule[0]
    assert saved["start_utc"] == plan.start_utc == "2016-02-01T06:00:00Z"  # t0 = 0
    assert Plan.load(path).clock == plan.clock
    assert plan.schedule.tolist() == plan.trajectory.t[[0, 3, 5, 8]].tolist()  # ends, waypoints


def test_a_version_2_plan_loads_as_a_relative_time_plan(tmp_path):
    data = _plan().to_dict()
    data["schema_version"] = 2
    del data["clock"]
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    back = Plan.load(path)
    assert not back.clock.has_epoch and back.start_utc is None


@pytest.mark.parametrize(
    "clock, message",
    [
        ({"epoch": "soon", "time_scale": 10.0}, "'soon' is not an ISO 8601 UTC time"),
        ({"epoch": None, "time_scale": 3.0}, "clock.time_scale 3 differs from the spec's"),
        ({"epoch": None, "time_scale": -1}, "time_scale must be > 0"),
    ],
)
def test_a_bad_clock_is_named(tmp_path, clock, message):
    data = _plan().to_dict()
    data["clock"] = clock
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SpecError, match=message):
        Plan.load(path)
