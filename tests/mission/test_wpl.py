"""QGC WPL 110 export/import: exact round trips, readable by pymavlink, named errors."""

from __future__ import annotations

from dataclasses import astuple

import pytest
from pymavlink import mavwp

from dcs_gcs.mission import MissionFileError, plan_to_mission, read_wpl, write_wpl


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


def test_pymavlink_reads_our_file(tmp_path, plan):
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
