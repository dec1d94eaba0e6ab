"""Mission items on the wire: the one conversion every mission backend uses.

A :class:`~dcs_gcs.mission.items.MissionItem` keeps x/y as files and displays want them:
latitude/longitude in degrees * 1e7 (ints) for global frames, the raw numbers for
``MAV_FRAME_MISSION``, metres for local frames. On the wire:

- ``MISSION_ITEM_INT`` (and MAVSDK's raw ``MissionItem``, which carries the same thirteen
  fields in the same order, :data:`WIRE_FIELDS`) has int x/y: global as degrees * 1e7,
  ``MAV_FRAME_MISSION`` as they are, local frames as metres * 1e4 (per the message spec);
- the legacy ``MISSION_ITEM`` has float x/y (degrees, or the plain numbers) and the float
  frames files use (``MAV_FRAME_GLOBAL_RELATIVE_ALT`` for ``..._INT``).

:func:`to_wire` / :func:`from_wire` convert to and from ``MISSION_ITEM_INT`` fields (any
object with those attributes: a pymavlink message or a MAVSDK raw item); :func:`to_legacy` /
:func:`from_message` handle the legacy message as well.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import shown
from dcs_gcs.mission.items import GLOBAL_FRAMES, MissionItem

#: Frames whose MISSION_ITEM_INT x/y are not scaled (global: deg * 1e7; mission: raw params).
UNSCALED_FRAMES = GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}
#: MISSION_ITEM_INT's fields after the target, in message order (MAVSDK's raw item's too).
WIRE_FIELDS = (
    *("seq", "frame", "command", "current", "autocontinue"),
    *("param1", "param2", "param3", "param4", "x", "y", "z", "mission_type"),
)
#: Local frames carry metres * 1e4 in MISSION_ITEM_INT's int x/y.
LOCAL_SCALE = 1e4


#: Largest magnitude of a float32 field (params, z) on the wire.
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: MAV_FRAME values an item may have.
FRAMES = frozenset(k for k, e in mavlink.enums["MAV_FRAME"].items() if not e.name.endswith("END"))
_INT32 = 2**31 - 1


def wire_problem(item: MissionItem) -> tuple[str, str] | None:
    """``(field, problem)`` for the first field of ``item`` that a ``MISSION_ITEM_INT``
    cannot carry, else None (the mission files' readers refuse such an item, naming the
    field): a known MAV_FRAME, a uint16 command, ``current`` and ``autocontinue`` 0 or 1,
    float32 params and z (NaN allowed, "unset", except for a position's altitude), lat/lon
    within range for global frames, x/y that fit the message's int32 otherwise."""
    if item.frame not in FRAMES:
        return "frame", f"{shown(item.frame)} is not a MAV_FRAME (0 to {max(FRAMES)})"
    if not 0 <= item.command <= 65535:
        return "command", f"{shown(item.command)} is not a MAV_CMD (0 to 65535)"
    for name in ("current", "autocontinue"):
        if getattr(item, name) not in (0, 1):
            return name, f"expected 0 or 1, got {shown(getattr(item, name))}"
    for name in ("param1", "param2", "param3", "param4", "z"):
        value = float(getattr(item, name))
        if math.isnan(value):
            if name == "z" and item.has_position:
                return name, "a position's altitude must be a number, not NaN"
        elif not abs(value) <= FLOAT32_MAX:
            return name, f"{value:g} does not fit a MAVLink float (at most {FLOAT32_MAX:.4g})"
    if item.is_global:
        for name, limit in (("x", 90e7), ("y", 180e7)):
            if not abs(getattr(item, name)) <= limit:
                return name, f"{getattr(item, name) / 1e7:g} degrees is out of range"
        return None
    scale = 1.0 if item.frame in UNSCALED_FRAMES else LOCAL_SCALE
    for name in ("x", "y"):
        value = float(getattr(item, name))
        if not abs(value * scale) <= _INT32:
            return name, f"{value:g} does not fit MISSION_ITEM_INT's int32 {name}"
    return None


def wire_xy(item: MissionItem) -> tuple[int, int]:
    """MISSION_ITEM_INT x/y: global as deg * 1e7, local metres * 1e4 (per the message spec)."""
    if item.frame in UNSCALED_FRAMES:
        return round(float(item.x)), round(float(item.y))
    return round(float(item.x) * LOCAL_SCALE), round(float(item.y) * LOCAL_SCALE)


def to_wire(item: MissionItem, mission_type: int | None = None) -> tuple:
    """The values of :data:`WIRE_FIELDS` for ``item`` (``mission_type`` overrides the item's)."""
    x, y = wire_xy(item)
    return (
        int(item.seq),
        int(item.frame),
        int(item.command),
        int(item.current),
        int(item.autocontinue),
        *(float(p) for p in item.params),
        x,
        y,
        float(item.z),
        int(item.mission_type if mission_type is None else mission_type),
    )


def to_legacy(item: MissionItem, mission_type: int | None = None) -> tuple:
    """The fields of a legacy MISSION_ITEM (float frame and x/y) in message order."""
    x, y = (item.lat, item.lon) if item.is_global else (float(item.x), float(item.y))
    return (
        int(item.seq),
        item.file_frame(),
        int(item.command),
        int(item.current),
        int(item.autocontinue),
        *(float(p) for p in item.params),
        x,
        y,
        float(item.z),
        int(item.mission_type if mission_type is None else mission_type),
    )


def from_wire(fields: Any) -> MissionItem:
    """The :class:`MissionItem` of anything with MISSION_ITEM_INT's attributes."""
    item = _common(fields, fields.frame)
    if fields.frame in UNSCALED_FRAMES:
        item.x, item.y = fields.x, fields.y
    else:
        item.x, item.y = fields.x / LOCAL_SCALE, fields.y / LOCAL_SCALE
    return item


def from_message(msg: Any) -> MissionItem:
    """The :class:`MissionItem` of a pymavlink MISSION_ITEM_INT or legacy MISSION_ITEM."""
    if msg.get_type() != "MISSION_ITEM":
        return from_wire(msg)
    item = _common(msg, MissionItem.wire_frame(msg.frame))
    if item.is_global:
        item.x, item.y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        item.x, item.y = msg.x, msg.y
    return item


def _common(fields: Any, frame: int) -> MissionItem:
    return MissionItem(
        fields.seq,
        frame,
        fields.command,
        current=fields.current,
        autocontinue=fields.autocontinue,
        param1=fields.param1,
        param2=fields.param2,
        param3=fields.param3,
        param4=fields.param4,
        z=fields.z,
        mission_type=getattr(fields, "mission_type", 0),
    )
