"""QGC WPL 110 export/import: exact round trips, readable by pymavlink, named errors."""

from __future__ import annotations

from dataclasses import astuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp

from dcs_gcs.mission import MissionFileError, plan_to_mission, read_wpl, write_wpl
from dcs_gcs.mission.wire import wire_problem
from dcs_gcs.mission.wpl import FIELDS
from tests.mission.strategies import WPL_TEXTS, missions, same_items


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_round_trip_keeps_every_item_and_coordinate(tmp_path, plan_factory, autopilot):
    mission = plan_to_mission(plan_factory(autopilot=autopilot, hold_time=2.5, spacing=4.0))
    path = write_wpl(tmp_path / "m.waypoints", mission)
    back = read_wpl(path, autopilot=autopilot)
    assert [str(v) for it in back.items for v in astuple(it)] == [
        str(v) for it in mission.items for v in astuple(it)
    ]
    assert back.home == pytest.approx(mission.home, abs=1e-7)


def test_format_has_header_tabs_home_line_and_8_decimals(tmp_path, plan):
    mission = plan_to_mission(plan)
    lines = write_wpl(tmp_path / "m.waypoints", mission).read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    assert len(lines) == len(mission) + 2  # header, home line 0, the items
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(mission) + 1))
    assert rows[0][2] == "0" and rows[1][2] == "3"  # home absolute, items relative altitude
    positional = [r for r in rows if r[2] in ("0", "3")]
    assert len(positional) == len(mission.path_items) + 1
    assert all(len(r[8].split(".")[1]) == 8 and len(r[9].split(".")[1]) == 8 for r in positional)


def test_pymavlink_reads_our_file(tmp_path, plan, pymavlink_mode):
    mission = plan_to_mission(plan)
    path = write_wpl(tmp_path / "m.waypoints", mission)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission) + 1
    for k, it in enumerate(mission.items):
        w = loader.wp(k + 1)
        assert (w.command, w.frame) == (it.command, 3 if it.has_position else it.frame)
        if it.has_position:
            assert abs(w.x - it.lat) < 1e-7 and abs(w.y - it.lon) < 1e-7


def _lines(tmp_path, plan):
    return write_wpl(tmp_path / "good.waypoints", plan_to_mission(plan)).read_text().splitlines()


@pytest.mark.parametrize(
    "line_no, edit, field",
    [
        (1, lambda f: ["QGC WPL 100"], "header"),
        (4, lambda f: f[:5], "line"),
        (4, lambda f: [*f[:4], "fast", *f[5:]], "param1"),
        (5, lambda f: [*f[:8], "x21.3", *f[9:]], "latitude"),
        (5, lambda f: [*f[:9], "-190.0", *f[10:]], "longitude"),
        (6, lambda f: ["9", *f[1:]], "index"),
        (6, lambda f: [*f[:3], "3.5", *f[4:]], "command"),
        (7, lambda f: [*f[:11], "2"], "autocontinue"),
    ],
)
def test_malformed_lines_name_file_line_and_field(tmp_path, plan, line_no, edit, field):
    lines = _lines(tmp_path, plan)
    lines[line_no - 1] = "\t".join(edit(lines[line_no - 1].split("\t")))
    bad = tmp_path / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(MissionFileError) as err:
        read_wpl(bad)
    e = err.value
    assert (e.path, e.line, e.field) == (str(bad), line_no, field)
    assert str(e).startswith(f"{bad}:{line_no}: {field}: ")


def test_empty_and_missing_files(tmp_path):
    empty = tmp_path / "e.waypoints"
    empty.write_text("QGC WPL 110\n")
    with pytest.raises(MissionFileError, match="no home line"):
        read_wpl(empty)
    with pytest.raises(MissionFileError, match="no such file"):
        read_wpl(tmp_path / "none.waypoints")


# --------------------------------------------------------------------------- properties
@settings(max_examples=30)
@given(mission=missions())
def test_any_mission_round_trips(tmp_path_factory, mission):
    """Every item a MISSION_ITEM_INT carries, in any frame, with NaN params, comes back the
    same from its .waypoints."""
    path = write_wpl(tmp_path_factory.mktemp("w") / "m.waypoints", mission)
    assert same_items(mission, read_wpl(path, mission.autopilot)) is None


@settings(max_examples=60)
@given(mission=missions(max_items=4), data=st.data())
def test_a_field_of_any_text_is_read_or_named(tmp_path_factory, mission, data):
    """One field of a line replaced by any text (numbers of every form, nan, inf, 1e309,
    5000 digits, words): refused naming the file, the line and the field, or read as a
    mission every item of which a MISSION_ITEM_INT carries, which reads back the same."""
    folder = tmp_path_factory.mktemp("w")
    lines = write_wpl(folder / "good.waypoints", mission).read_text().splitlines()
    row = data.draw(st.integers(1, len(lines) - 1))
    fields = lines[row].split("\t")
    fields[data.draw(st.integers(0, 11))] = data.draw(WPL_TEXTS)
    lines[row] = "\t".join(fields)
    bad = folder / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    try:
        read = read_wpl(bad, mission.autopilot)
    except MissionFileError as exc:
        assert exc.path == str(bad) and exc.line >= 1
        assert exc.field in (*FIELDS, "line", "index") and len(str(exc)) < 400
        return
    assert all(wire_problem(it) is None for it in read.items)
    again = write_wpl(folder / "again.waypoints", read)
    assert same_items(read, read_wpl(again, mission.autopilot)) is None


@pytest.mark.parametrize(
    "field, text, problem",
    [
        (8, "inf", "out of range"),
        (4, "1e39", "does not fit a MAVLink float"),
        (2, "99", "not a MAV_FRAME"),
        (3, "70000", "not a MAV_CMD"),
        (10, "nan", "altitude must be a number"),
        (0, "9" * 5000, "expected an integer"),
    ],
)
def test_values_a_mission_cannot_carry_are_named(tmp_path, plan, field, text, problem):
    lines = _lines(tmp_path, plan)
    row = next(i for i, line in enumerate(lines) if i > 1 and line.split("\t")[3] == "16")
    parts = lines[row].split("\t")
    parts[field] = text
    lines[row] = "\t".join(parts)
    bad = tmp_path / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(MissionFileError, match=problem) as err:
        read_wpl(bad)
    assert err.value.line == row + 1 and len(str(err.value)) < 300
