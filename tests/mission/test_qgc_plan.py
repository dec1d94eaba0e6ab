"""QGC .plan export/import: exact round trips and errors naming file, line and field."""

from __future__ import annotations

import json
from dataclasses import astuple

import pytest

from dcs_gcs.errors import SpecError
from dcs_gcs.mission import MissionFileError, plan_to_mission, read_plan, write_plan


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
