"""QGC WPL 110 waypoint files (``.waypoints``): export and import of a mission.

The first line is ``QGC WPL 110``; every further line is one item of 12 tab-separated
fields::

    INDEX CURRENT FRAME COMMAND PARAM1 PARAM2 PARAM3 PARAM4 LATITUDE LONGITUDE ALTITUDE AUTOCONTINUE

Line 0 is the home position (QGC's and MAVProxy's convention): for ArduPilot it is the
mission's item 0, for PX4 it is :attr:`Mission.home` and the mission items follow from line 1.
Latitude and longitude are written with 8 decimals (exact for degrees * 1e7; pymavlink's
``mavwp`` writes only 6), other numbers in their shortest exact form. Frames are written as
the float frames (``MAV_FRAME_GLOBAL_RELATIVE_ALT``) and read back as the ``*_INT`` frames.
Malformed lines raise :class:`~dcs_gcs.mission.errors.MissionFileError` naming file, line and
field.

:func:`write_fence_wpl` writes a fence's items in the same format without a home line, as
MAVProxy's ``fence load FILE`` reads them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import shown
from dcs_gcs.mission.errors import MissionFileError, read_text
from dcs_gcs.mission.items import MAX_MISSION_ITEMS, Mission, MissionItem, plain_xy
from dcs_gcs.mission.wire import wire_problem
from dcs_gcs.spec import AUTOPILOTS

HEADER = "QGC WPL 110"
FIELDS = (
    "index",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "latitude",
    "longitude",
    "altitude",
    "autocontinue",
)


def write_wpl(path: str | Path, mission: Mission) -> Path:
    """Write ``mission`` as a "QGC WPL 110" file; returns the path."""
    if mission.has_home_item:
        lines = [_line(k, it) for k, it in enumerate(mission.items)]
    else:
        lat, lon, alt = mission.home
        home = MissionItem(
            0,
            mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_CMD_NAV_WAYPOINT,
            current=1,
            x=round(lat * 1e7),
            y=round(lon * 1e7),
            z=alt,
        )
        lines = [_line(0, home)] + [_line(k + 1, it) for k, it in enumerate(mission.items)]
    path = Path(path)
    path.write_text("\n".join([HEADER, *lines]) + "\n", encoding="utf-8")
    return path


def write_fence_wpl(path: str | Path, fence: Any) -> Path:
    """Write the items of a :class:`dcs_gcs.mission.fence.Fence` (index from 0, no home)."""
    lines = [_line(k, it) for k, it in enumerate(fence.items())]
    path = Path(path)
    path.write_text("\n".join([HEADER, *lines]) + "\n", encoding="utf-8")
    return path


def _line(index: int, it: MissionItem) -> str:
    if it.is_global:
        x, y = f"{it.lat:.8f}", f"{it.lon:.8f}"
    else:
        x, y = _num(it.x), _num(it.y)
    values = [
        str(index),
        str(int(it.current)),
        str(it.file_frame()),
        str(int(it.command)),
        *(_num(p) for p in it.params),
        x,
        y,
        _num(it.z),
        str(int(it.autocontinue)),
    ]
    return "\t".join(values)


def _num(v: float) -> str:
    v = float(v)
    return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def read_wpl(path: str | Path, autopilot: str = "px4") -> Mission:
    """Read a "QGC WPL 110" file; ``autopilot`` decides whether line 0 is an item.

    For PX4 line 0 becomes :attr:`Mission.home` and the items are renumbered from 0; for
    ArduPilot line 0 is item 0 (home) as well.
    """
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {AUTOPILOTS}, got {autopilot!r}")
    path = Path(path)
    text = read_text(path)
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        got = lines[0].strip() if lines else ""
        raise MissionFileError(path, 1, "header", f"expected {HEADER!r}, got {shown(got)}")
    rows: list[tuple[int, MissionItem]] = []
    for number, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        if len(rows) > MAX_MISSION_ITEMS:  # line 0 (home) and the most items a mission has
            raise MissionFileError(path, number, "line", f"more than {MAX_MISSION_ITEMS} items")
        rows.append((number, _parse(path, number, raw, len(rows))))
    if not rows:
        raise MissionFileError(path, 2, "index", "no home line (line 0) in the file")
    home_item = rows[0][1]
    if not home_item.is_global:
        raise MissionFileError(path, rows[0][0], "frame", "home line 0 needs a global frame")
    home = (home_item.lat, home_item.lon, float(home_item.z))
    items = [it for _, it in rows] if autopilot == "ardupilot" else [it for _, it in rows[1:]]
    items = [it.with_seq(k) for k, it in enumerate(items)]
    return Mission(items, home, autopilot)


def _parse(path: Path, line: int, raw: str, expected_index: int) -> MissionItem:
    parts = raw.split("\t") if "\t" in raw else raw.split()
    parts = [p.strip() for p in parts]
    if len(parts) != len(FIELDS):
        raise MissionFileError(
            path, line, "line", f"expected {len(FIELDS)} tab-separated fields, got {len(parts)}"
        )
    value = dict(zip(FIELDS, parts, strict=True))

    def integer(name: str) -> int:
        try:
            return int(value[name])
        except ValueError:
            raise MissionFileError(
                path, line, name, f"expected an integer, got {shown(value[name])}"
            ) from None

    def number(name: str) -> float:
        try:
            return float(value[name])
        except ValueError:
            raise MissionFileError(
                path, line, name, f"expected a number, got {shown(value[name])}"
            ) from None

    index = integer("index")
    if index != expected_index:
        raise MissionFileError(path, line, "index", f"expected {expected_index}, got {index}")
    for name in ("current", "autocontinue"):
        if integer(name) not in (0, 1):
            raise MissionFileError(path, line, name, f"expected 0 or 1, got {shown(value[name])}")
    it = MissionItem(
        index,
        MissionItem.wire_frame(integer("frame")),
        integer("command"),
        current=integer("current"),
        autocontinue=integer("autocontinue"),
        param1=number("param1"),
        param2=number("param2"),
        param3=number("param3"),
        param4=number("param4"),
        z=number("altitude"),
    )
    lat, lon = number("latitude"), number("longitude")
    limits = (90.0, 180.0) if it.is_global else (math.inf, math.inf)
    for name, v, limit in (("latitude", lat, limits[0]), ("longitude", lon, limits[1])):
        if not abs(v) <= limit or math.isinf(v):  # NaN, infinities, beyond +-90 / +-180
            raise MissionFileError(path, line, name, f"{shown(value[name])} is out of range")
    if it.is_global:
        it.x, it.y = round(lat * 1e7), round(lon * 1e7)
    else:
        it.x, it.y = plain_xy(it.frame, lat, lon)
    problem = wire_problem(it)
    if problem is not None:
        raise MissionFileError(path, line, _WPL_FIELDS.get(problem[0], problem[0]), problem[1])
    return it


#: The WPL column of each MISSION_ITEM_INT field named differently.
_WPL_FIELDS = {"x": "latitude", "y": "longitude", "z": "altitude"}
