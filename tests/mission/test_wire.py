"""The wire format of mission items: MISSION_ITEM_INT (and MAVSDK's raw item), legacy
MISSION_ITEM, both ways, packed and parsed by pymavlink as a vehicle would see them."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.mission import plan_to_mission
from dcs_gcs.mission.items import COMPARED_FIELDS, MissionItem, first_difference
from dcs_gcs.mission.wire import WIRE_FIELDS, from_message, from_wire, to_legacy, to_wire

M = mavlink
LOCAL = MissionItem(3, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, x=1.25, y=-3.5, z=-2.0)
SPEED = MissionItem(4, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=2.5)


def _fields(item: MissionItem, **kwargs) -> dict:
    return dict(zip(WIRE_FIELDS, to_wire(item, **kwargs), strict=True))


def _through_pymavlink(msg):
    """``msg`` packed and parsed again (float32 params, int32 x/y, as on the wire)."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return mav.decode(bytearray(msg.pack(mav)))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_item_int_round_trip(plan_factory, autopilot):
    items = [*plan_to_mission(plan_factory(autopilot=autopilot, spacing=20.0)).items, LOCAL, SPEED]
    for item in items:
        msg = _through_pymavlink(M.MAVLink_mission_item_int_message(1, 1, *to_wire(item)))
        back = from_message(msg)
        assert first_difference(item, back, COMPARED_FIELDS) is None, item
        assert back.seq == item.seq and back.current == item.current


def test_local_frames_are_scaled_and_global_frames_are_not(plan_factory):
    wire = _fields(LOCAL)
    assert (wire["x"], wire["y"]) == (12500, -35000)  # metres * 1e4 (MISSION_ITEM_INT spec)
    nav = plan_to_mission(plan_factory()).items[0]
    wire = _fields(nav)
    assert (wire["x"], wire["y"]) == (nav.x, nav.y)  # degrees * 1e7 already


def test_mission_type_override():
    fields = _fields(SPEED, mission_type=M.MAV_MISSION_TYPE_FENCE)
    assert fields["mission_type"] == M.MAV_MISSION_TYPE_FENCE and SPEED.mission_type == 0


def test_legacy_mission_item_round_trip(plan_factory):
    nav = plan_to_mission(plan_factory()).path_items[1]
    msg = _through_pymavlink(M.MAVLink_mission_item_message(1, 1, *to_legacy(nav)))
    assert msg.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT  # the float frame files use
    assert msg.x == pytest.approx(nav.lat, abs=1e-5)
    back = from_message(msg)
    assert back.frame == nav.frame
    assert abs(back.x - nav.x) <= 100 and abs(back.y - nav.y) <= 100  # float32 degrees
    local = from_message(
        _through_pymavlink(M.MAVLink_mission_item_message(1, 1, *to_legacy(LOCAL)))
    )
    assert (local.x, local.y) == (LOCAL.x, LOCAL.y)


def test_any_object_with_the_fields_converts():
    class Raw:  # MAVSDK's raw item carries the same names
        pass

    raw = Raw()
    for name, value in _fields(LOCAL).items():
        setattr(raw, name, value)
    back = from_wire(raw)
    assert (back.x, back.y) == (1.25, -3.5) and math.isclose(back.z, -2.0)
