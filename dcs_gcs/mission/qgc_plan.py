"""QGroundControl ``.plan`` files (JSON): export and import of a mission.

Layout (QGC plan format version 1, mission version 2): ``mission.items`` are ``SimpleItem``
objects with ``command``, ``frame``, ``autoContinue``, ``doJumpId`` and ``params`` (7 values:
param1-4, latitude, longitude, altitude; NaN is written as ``null``);
``mission.plannedHomePosition`` is ``[lat, lon, alt AMSL]``; ``mission.firmwareType`` is the
MAV_AUTOPILOT (12 PX4, 3 ArduPilot). As in QGC, the ArduPilot home item (item 0) lives in
``plannedHomePosition`` and not in ``items``; reading an ArduPilot plan puts it back as
item 0. Frames are written as QGC writes them (``MAV_FRAME_GLOBAL_RELATIVE_ALT``) and read
back as the ``*_INT`` frames the wire uses. Latitudes and longitudes are written as exact
decimal values of the item's degrees * 1e7, so a round trip keeps every coordinate. The
mission's fence, if any, is the ``geoFence`` section (polygons with ``inclusion`` and
``polygon`` [[lat, lon], ...]), read back into :attr:`Mission.fence`.

Malformed files raise :class:`~dcs_gcs.mission.errors.MissionFileError` naming file, line
and field, e.g. ``m.plan:41: mission.items[3].params[4]: expected a number, got "x"``.
"""

from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner
import math
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import shown
from dcs_gcs.jsonfile import MAX_DEPTH, depth
from dcs_gcs.mission.errors import MissionFileError, read_text
from dcs_gcs.mission.fence import read_qgc_fence
from dcs_gcs.mission.items import (
    ABSOLUTE_FRAMES,
    MAX_MISSION_ITEMS,
    Mission,
    MissionItem,
    plain_xy,
)
from dcs_gcs.mission.wire import FLOAT32_MAX, wire_problem

FIRMWARE = {"px4": mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}
_AUTOPILOT = {v: k for k, v in FIRMWARE.items()}


def write_plan(path: str | Path, mission: Mission, vehicle_type: int = 0) -> Path:
    """Write ``mission`` as a QGC ``.plan`` file; returns the path.

    ``vehicle_type`` is the MAV_TYPE QGC should assume (0: generic).
    """
    items = mission.items[1:] if mission.has_home_item else mission.items
    home = list(mission.home)
    if mission.has_home_item:
        h = mission.items[0]
        home = [h.lat, h.lon, float(h.z)]
    speeds = [it.param2 for it in items if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED]
    speeds = [float(v) for v in speeds if 0 < v < math.inf]  # NaN or -1: "unchanged"
    speed = speeds[0] if speeds else 5.0
    doc = {
        "fileType": "Plan",
        "geoFence": (
            mission.fence.to_qgc()
            if mission.fence is not None
            else {"circles": [], "polygons": [], "version": 2}
        ),
        "groundStation": "dcs-gcs",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": FIRMWARE[mission.autopilot],
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed,
            "items": [_item_json(it, k + 1) for k, it in enumerate(items)],
            "plannedHomePosition": home,
            "vehicleType": int(vehicle_type),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    path = Path(path)
    path.write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _item_json(it: MissionItem, jump_id: int) -> dict[str, Any]:
    if it.is_global:
        x: float = it.lat
        y: float = it.lon
    else:
        x, y = float(it.x), float(it.y)
    params = [_nan_to_null(v) for v in (*it.params, x, y, float(it.z))]
    out: dict[str, Any] = {
        "autoContinue": bool(it.autocontinue),
        "command": int(it.command),
        "doJumpId": jump_id,
        "frame": it.file_frame(),
        "params": params,
        "type": "SimpleItem",
    }
    if it.has_position:
        out["AMSLAltAboveTerrain"] = None
        out["Altitude"] = float(it.z)
        out["AltitudeMode"] = 2 if it.frame in ABSOLUTE_FRAMES else 1
    return out


def _nan_to_null(v: float) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v


# --------------------------------------------------------------------------- reading
def read_plan(path: str | Path) -> Mission:
    """Read a QGC ``.plan`` file into a :class:`Mission` (items numbered from 0).

    Strict JSON (:mod:`dcs_gcs.jsonfile`'s rules: no key twice in an object, at most
    :data:`~dcs_gcs.jsonfile.MAX_DEPTH` levels, no NaN or Infinity: an unset parameter is
    ``null``), at most :data:`~dcs_gcs.mission.items.MAX_MISSION_ITEMS` items, each one a
    ``MISSION_ITEM_INT`` can carry (:func:`~dcs_gcs.mission.wire.wire_problem`); circular
    fences and rally points, which a mission of ours cannot hold, are refused rather than
    dropped.
    """
    path = Path(path)
    text = read_text(path)
    try:
        doc = _LineDecoder().decode(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, exc.lineno, "json", exc.msg) from None
    except _Duplicate as exc:
        raise MissionFileError(path, exc.line, "json", str(exc)) from None
    except RecursionError:
        raise MissionFileError(path, 0, "json", f"nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise MissionFileError(path, 0, "json", str(exc)[:120]) from None
    if depth(doc) > MAX_DEPTH:
        raise MissionFileError(path, 0, "json", f"nested deeper than {MAX_DEPTH} levels")
    reader = _Reader(path)
    root = reader.obj(doc, "(file)", 1)
    if root.get("fileType") != "Plan":
        reader.fail(root, "fileType", f'expected "Plan", got {shown(root.get("fileType"))}')
    mission = reader.obj(reader.need(root, "mission", "mission"), "mission", root.line)
    firmware = reader.integer(mission, "mission.firmwareType", mission.get("firmwareType", 12))
    autopilot = _AUTOPILOT.get(firmware, "px4")
    home = reader.need(mission, "plannedHomePosition", "mission.plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        reader.fail(
            mission, "mission.plannedHomePosition", f"expected [lat, lon, alt], got {_json(home)}"
        )
    lat, lon, alt = (
        reader.number(mission, f"mission.plannedHomePosition[{i}]", home[i]) for i in range(3)
    )
    reader.check_latlon(mission, "mission.plannedHomePosition", lat, lon)
    raw_items = reader.need(mission, "items", "mission.items")
    if not isinstance(raw_items, list):
        reader.fail(mission, "mission.items", f"expected a list, got {type(raw_items).__name__}")
    if len(raw_items) + (autopilot == "ardupilot") > MAX_MISSION_ITEMS:
        reader.fail(
            mission, "mission.items", f"{len(raw_items)} items, more than {MAX_MISSION_ITEMS}"
        )
    items: list[MissionItem] = []
    if autopilot == "ardupilot":  # home is item 0, in degrees * 1e7 as every position
        items.append(
            MissionItem(
                0,
                mavlink.MAV_FRAME_GLOBAL,
                mavlink.MAV_CMD_NAV_WAYPOINT,
                x=round(lat * 1e7),
                y=round(lon * 1e7),
                z=alt,
            )
        )
        lat, lon = items[0].lat, items[0].lon
    for k, raw in enumerate(raw_items):
        items.append(reader.item(raw, f"mission.items[{k}]", mission.line, len(items)))
    if items:
        items[0].current = 1
    fence = None
    if "geoFence" in root:
        fence_doc = reader.obj(root["geoFence"], "geoFence", root.line)
        circles = fence_doc.get("circles", [])
        if circles != []:
            reader.fail(fence_doc, "geoFence.circles", "circular fences are not supported")
        fence = read_qgc_fence(fence_doc, lambda f, problem: reader.fail(fence_doc, f, problem))
        fence = fence if len(fence) else None
    if "rallyPoints" in root:
        rally = reader.obj(root["rallyPoints"], "rallyPoints", root.line)
        if rally.get("points", []) != []:
            reader.fail(rally, "rallyPoints.points", "rally points are not supported")
    return Mission(items, (lat, lon, alt), autopilot, fence=fence)


class _Node(dict):
    """A JSON object that remembers the line it starts on."""

    line = 0


class _Duplicate(ValueError):
    """A key written twice in one object (Python's json keeps the last silently)."""

    def __init__(self, key: str, line: int):
        super().__init__(f"the key {shown(key)} appears twice in one object")
        self.line = line


def _node(pairs: list[tuple[str, Any]], line: int) -> _Node:
    node = _Node()
    for key, value in pairs:
        if key in node:
            raise _Duplicate(key, line)
        node[key] = value
    node.line = line
    return node


class _LineDecoder(json.JSONDecoder):
    """A JSON decoder whose objects are :class:`_Node` dicts carrying their line number."""

    def __init__(self) -> None:
        super().__init__()
        self._newlines: list[int] = []

        def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
            line = bisect.bisect_right(self._newlines, s_and_end[1] - 1) + 1
            return json.decoder.JSONObject(
                s_and_end, strict, scan_once, None, lambda pairs: _node(pairs, line), memo
            )

        self.parse_object = parse_object
        self.scan_once = json.scanner.py_make_scanner(self)

    def decode(self, s: str, _w=json.decoder.WHITESPACE.match) -> Any:
        self._newlines = [i for i, c in enumerate(s) if c == "\n"]
        return super().decode(s, _w)


class _Reader:
    """Field checks that raise MissionFileError with the file, line and field."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, node: Any, field: str, problem: str, line: int | None = None):
        line = line if line is not None else getattr(node, "line", 0)
        raise MissionFileError(self.path, line, field, problem)

    def obj(self, value: Any, field: str, line: int) -> _Node:
        if not isinstance(value, _Node):
            self.fail(None, field, f"expected an object, got {type(value).__name__}", line)
        return value

    def need(self, node: _Node, key: str, field: str) -> Any:
        if key not in node:
            self.fail(node, field, "missing")
        return node[key]

    def number(self, node: _Node, field: str, value: Any, allow_null: bool = False) -> float:
        if value is None and allow_null:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(node, field, f"expected a number, got {_json(value)}")
        if isinstance(value, float) and math.isnan(value):
            self.fail(node, field, "NaN is not JSON (an unset value is null)")
        if not abs(value) <= FLOAT32_MAX:  # Infinity, 1e999 (read as inf), a huge integer
            self.fail(node, field, f"{shown(value)} is not a number a mission can hold")
        return float(value)

    def integer(self, node: _Node, field: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(node, field, f"expected an integer, got {_json(value)}")
        return int(value)

    def field_int(self, node: _Node, prefix: str, key: str) -> int:
        return self.integer(node, f"{prefix}.{key}", self.need(node, key, f"{prefix}.{key}"))

    def check_latlon(self, node: _Node, field: str, lat: float, lon: float) -> None:
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            self.fail(node, field, f"({lat}, {lon}) is not a valid latitude/longitude")

    def item(self, raw: Any, field: str, line: int, seq: int) -> MissionItem:
        node = self.obj(raw, field, line)
        kind = node.get("type")
        if kind != "SimpleItem":
            self.fail(node, f"{field}.type", f"only SimpleItem is supported, got {shown(kind)}")
        command = self.field_int(node, field, "command")
        frame = self.field_int(node, field, "frame")
        auto = node.get("autoContinue", True)
        if not isinstance(auto, bool):
            self.fail(node, f"{field}.autoContinue", f"expected true or false, got {_json(auto)}")
        params = self.need(node, "params", f"{field}.params")
        if not isinstance(params, list) or len(params) != 7:
            self.fail(node, f"{field}.params", f"expected a list of 7 values, got {_json(params)}")
        p = [self.number(node, f"{field}.params[{i}]", params[i], True) for i in range(7)]
        it = MissionItem(
            seq,
            MissionItem.wire_frame(frame),
            command,
            autocontinue=int(auto),
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            z=p[6],
        )
        if math.isnan(p[4]) or math.isnan(p[5]):
            self.fail(node, f"{field}.params[4:6]", "latitude/longitude (x, y) must not be null")
        if it.is_global:
            self.check_latlon(node, f"{field}.params[4:6]", p[4], p[5])
            it.x, it.y = round(p[4] * 1e7), round(p[5] * 1e7)
        else:
            it.x, it.y = plain_xy(it.frame, p[4], p[5])
        problem = wire_problem(it)
        if problem is not None:
            self.fail(node, f"{field}.{_PLAN_FIELDS[problem[0]]}", problem[1])
        return it


#: Where each MISSION_ITEM_INT field is in a ``.plan`` item.
_PLAN_FIELDS = {
    "frame": "frame",
    "command": "command",
    "current": "current",
    "autocontinue": "autoContinue",
    **{f"param{k + 1}": f"params[{k}]" for k in range(4)},
    "x": "params[4]",
    "y": "params[5]",
    "z": "params[6]",
}


def _json(value: Any) -> str:
    """``value`` in an error message: as JSON when short, else cut short (:func:`shown`)."""
    if depth(value) <= 2 and not (isinstance(value, int) and value.bit_length() > 128):
        text = json.dumps(value)
        if len(text) <= 80:
            return text
    return shown(value)
