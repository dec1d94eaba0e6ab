"""QGC .plan export/import: exact round trips and errors naming file, line and field."""

from __future__ import annotations

import json
from dataclasses import astuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcs_gcs.errors import SpecError
from dcs_gcs.mission import MissionFileError, plan_to_mission, read_plan, write_plan
from dcs_gcs.mission.wire import wire_problem
from tests.mission.strategies import JSON_VALUES, missions
from tests.mission.strategies import same_items as same_missions


def same_items(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        ta, tb = astuple(x), astuple(y)
        assert [str(v) for v in ta] == [str(v) for v in tb]  # NaN == NaN, ints stay ints


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_round_trip_keeps_every_item_and_coordinate(tmp_path, plan_factory, autopilot):
    mission = plan_to_mission(plan_factory(autopilot=autopilot, hold_time=1.5, spacing=4.0))
    path = write_plan(tmp_path / "m.plan", mission)
    back = read_plan(path)
    assert back.autopilot == autopilot
    same_items(mission.items, back.items)
    assert back.home == pytest.approx(mission.home, abs=1e-7)
    for a, b in zip(mission.items, back.items, strict=True):
        assert abs(a.lat - b.lat) < 1e-7 and abs(a.lon - b.lon) < 1e-7


def test_layout_is_qgc_compatible(tmp_path, ardupilot_plan):
    mission = plan_to_mission(ardupilot_plan)
    doc = json.loads(write_plan(tmp_path / "m.plan", mission).read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    m = doc["mission"]
    assert m["firmwareType"] == 3 and m["version"] == 2
    assert len(m["items"]) == len(mission) - 1  # home goes to plannedHomePosition
    assert m["plannedHomePosition"] == [mission.items[0].lat, mission.items[0].lon, 0.0]
    first = m["items"][0]
    assert first["type"] == "SimpleItem" and first["frame"] == 3 and len(first["params"]) == 7
    assert first["params"][3] is None  # NaN yaw
    assert [it["doJumpId"] for it in m["items"]] == list(range(1, len(m["items"]) + 1))


def _plan_text(tmp_path, plan):
    path = write_plan(tmp_path / "good.plan", plan_to_mission(plan))
    return path.read_text().splitlines()


def _line_of(lines, needle, start=0):
    return next(i for i in range(start, len(lines)) if needle in lines[i]) + 1


def test_bad_param_names_item_line_and_field(tmp_path, plan):
    lines = _plan_text(tmp_path, plan)
    doc_items_start = _line_of(lines, '"items"')
    third = [i for i in range(doc_items_start, len(lines)) if lines[i].strip() == "{"][2] + 1
    doc = json.loads("\n".join(lines))
    doc["mission"]["items"][2]["params"][4] = "north"
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc, indent=4))
    with pytest.raises(MissionFileError) as err:
        read_plan(bad)
    e = err.value
    assert isinstance(e, SpecError)
    assert e.path == str(bad) and e.line == third and e.field == "mission.items[2].params[4]"
    assert str(e).startswith(f"{bad}:{third}: mission.items[2].params[4]: expected a number")


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d.update(fileType="Mission"), "fileType"),
        (lambda d: d.pop("mission"), "mission"),
        (lambda d: d["mission"].pop("plannedHomePosition"), "mission.plannedHomePosition"),
        (lambda d: d["mission"].update(plannedHomePosition=[1, 2]), "mission.plannedHomePosition"),
        (lambda d: d["mission"]["items"][1].update(type="ComplexItem"), "mission.items[1].type"),
        (lambda d: d["mission"]["items"][0].update(command=16.5), "mission.items[0].command"),
        (lambda d: d["mission"]["items"][0].pop("frame"), "mission.items[0].frame"),
        (lambda d: d["mission"]["items"][0].update(params=[0, 0]), "mission.items[0].params"),
        (
            lambda d: d["mission"]["items"][3]["params"].__setitem__(4, 95.0),
            "mission.items[3].params[4:6]",
        ),
    ],
)
def test_malformed_fields_are_named(tmp_path, plan, edit, field):
    doc = json.loads("\n".join(_plan_text(tmp_path, plan)))
    edit(doc)
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc, indent=4))
    with pytest.raises(MissionFileError) as err:
        read_plan(bad)
    assert err.value.field == field and err.value.line >= 1
    assert str(err.value).startswith(f"{bad}:{err.value.line}: {field}: ")


def test_bad_json_and_missing_file(tmp_path):
    bad = tmp_path / "broken.plan"
    bad.write_text('{\n  "fileType": "Plan",\n  "mission": {,\n}\n')
    with pytest.raises(MissionFileError, match=r"broken.plan:3: json: "):
        read_plan(bad)
    with pytest.raises(MissionFileError, match="no such file"):
        read_plan(tmp_path / "nope.plan")


# --------------------------------------------------------------------------- properties
#: Examples per property (each writes and reads a small file: milliseconds).
EXAMPLES = 30


def _strict(text: str) -> None:
    """``text`` is JSON without NaN or Infinity (what QGC and any strict reader take)."""

    def refuse(constant: str):
        raise AssertionError(f"the file holds {constant}")

    json.loads(text, parse_constant=refuse)


@settings(max_examples=EXAMPLES)
@given(mission=missions())
def test_any_mission_round_trips(tmp_path_factory, mission):
    """Every item a MISSION_ITEM_INT carries, in any frame, with NaN ("unset") params, comes
    back the same from its .plan; the file is strict JSON."""
    path = write_plan(tmp_path_factory.mktemp("p") / "m.plan", mission)
    _strict(path.read_text())
    assert same_missions(mission, read_plan(path)) is None


@settings(max_examples=2 * EXAMPLES)
@given(mission=missions(max_items=4), data=st.data())
def test_a_field_of_any_value_is_read_or_named(tmp_path_factory, mission, data):
    """One field of a .plan replaced by any JSON value (NaN, Infinity, 10**400, strings,
    lists, objects): the reader either refuses it naming the file, its line and the field,
    or gives a mission every item of which a MISSION_ITEM_INT carries, written back as
    strict JSON that reads back the same."""
    folder = tmp_path_factory.mktemp("p")
    doc = json.loads(write_plan(folder / "good.plan", mission).read_text())
    nodes = _leaves(doc)
    where = data.draw(st.sampled_from(nodes))
    parent, key = _parent(doc, where)
    parent[key] = data.draw(JSON_VALUES)
    bad = folder / "bad.plan"
    bad.write_text(json.dumps(doc, indent=4))
    try:
        read = read_plan(bad)
    except MissionFileError as exc:
        assert str(exc).startswith(f"{bad}:") and "\n" not in str(exc)
        assert len(str(exc)) < 400  # the value cut short, whatever its size
        return
    assert all(wire_problem(it) is None for it in read.items)
    again = write_plan(folder / "again.plan", read)
    _strict(again.read_text())
    assert same_missions(read, read_plan(again)) is None


def _leaves(tree, path=()):
    """Paths to every node of a JSON tree (keys and indices)."""
    out = [path] if path else []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _leaves(v, (*path, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _leaves(v, (*path, i))
    return out


def _parent(tree, path):
    for k in path[:-1]:
        tree = tree[k]
    return tree, path[-1]


@pytest.mark.parametrize(
    "text, problem",
    [
        ("[" * 5000 + "]" * 5000, "nested deeper than 32 levels"),
        ('{"fileType": "Plan", "fileType": "Plan"}', "the key 'fileType' appears twice"),
        ('{"n": ' + "9" * 5000 + "}", "json: "),
    ],
)
def test_hostile_json_is_named(tmp_path, text, problem):
    bad = tmp_path / "bad.plan"
    bad.write_text(text)
    with pytest.raises(MissionFileError, match=problem) as err:
        read_plan(bad)
    assert str(err.value).startswith(str(bad))


@pytest.mark.parametrize(
    "edit, field, problem",
    [
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(0, "NaN"), "params[0]", "NaN"),
        (
            lambda d: d["mission"]["items"][0]["params"].__setitem__(1, 1e39),
            "params[1]",
            r"1e\+39 is not",
        ),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(6, None), "params[6]", "NaN"),
        (lambda d: d["mission"]["items"][0].update(frame=99), "frame", "not a MAV_FRAME"),
        (lambda d: d["mission"]["items"][0].update(command=70000), "command", "not a MAV_CMD"),
        (lambda d: d["geoFence"].update(circles=[{}]), "geoFence.circles", "not supported"),
        (lambda d: d["rallyPoints"].update(points=[[1, 2, 3]]), "rallyPoints", "not supported"),
    ],
)
def test_values_a_mission_cannot_carry_are_named(tmp_path, plan, edit, field, problem):
    """What the wire cannot carry (a float beyond float32, an unknown frame, a position
    without an altitude) and what a mission of ours cannot hold is refused, not dropped."""
    text = "\n".join(_plan_text(tmp_path, plan)).replace('"NaN"', "NaN")
    doc = json.loads(text)
    edit(doc)
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc, indent=4).replace('"NaN"', "NaN"))
    with pytest.raises(MissionFileError, match=problem) as err:
        read_plan(bad)
    assert field in err.value.field


def test_an_ardupilot_home_is_kept_as_its_item(tmp_path, ardupilot_plan):
    """ArduPilot's home is item 0 (degrees * 1e7): the mission's home is that item's, so a
    plan read and written again keeps it."""
    doc = json.loads(write_plan(tmp_path / "m.plan", plan_to_mission(ardupilot_plan)).read_text())
    doc["mission"]["plannedHomePosition"][0] = 21.123456789
    bad = tmp_path / "fine.plan"
    bad.write_text(json.dumps(doc))
    mission = read_plan(bad)
    assert mission.home[:2] == (mission.items[0].lat, mission.items[0].lon)
    assert mission.home[0] == 21.1234568
