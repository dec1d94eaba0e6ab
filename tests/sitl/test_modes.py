"""Mode tables: PX4 custom-mode packing, ArduPilot numbers per vehicle, DO_SET_MODE decoding."""

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sitl.modes import Behaviour, ModeTable, px4_custom_mode


def test_px4_custom_modes_match_pymavlink_and_mavsdk_layout():
    table = ModeTable("px4", "boat")
    for name, px4_name in [
        ("HOLD", "LOITER"),
        ("MISSION", "MISSION"),
        ("OFFBOARD", "OFFBOARD"),
        ("RTL", "RTL"),
        ("LAND", "LAND"),
        ("MANUAL", "MANUAL"),
    ]:
        _, main, sub = mavutil.px4_map[px4_name]
        assert table.by_name(name).custom_mode == (main << 16) | (sub << 24)
    assert table.by_name("HOLD").custom_mode == 0x03040000
    assert table.by_name("OFFBOARD").custom_mode == 6 << 16
    assert table.mav_autopilot == mavlink.MAV_AUTOPILOT_PX4


@pytest.mark.parametrize(
    ("vehicle", "mapping", "expected"),
    [
        ("rover", mavutil.mode_mapping_rover, {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "GUIDED": 15}),
        ("boat", mavutil.mode_mapping_rover, {"RTL": 11, "LOITER": 5}),
        ("copter", mavutil.mode_mapping_acm, {"GUIDED": 4, "AUTO": 3, "LOITER": 5, "LAND": 9}),
        ("sub", mavutil.mode_mapping_sub, {"GUIDED": 4, "AUTO": 3, "POSHOLD": 16, "MANUAL": 19}),
    ],
)
def test_ardupilot_numbers_agree_with_pymavlink(vehicle, mapping, expected):
    table = ModeTable("ardupilot", vehicle)
    for mode in table.modes:
        assert mapping[mode.custom_mode] == mode.name
    for name, number in expected.items():
        assert table.by_name(name).custom_mode == number
    assert table.mav_autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def test_behaviours_and_missing_modes():
    sub = ModeTable("ardupilot", "sub")
    assert sub.for_behaviour(Behaviour.RTL) is None  # ArduSub has no RTL
    assert sub.for_behaviour(Behaviour.HOLD).name == "POSHOLD"
    rover = ModeTable("ardupilot", "rover")
    assert rover.for_behaviour(Behaviour.OFFBOARD).name == "GUIDED"
    assert rover.by_name("LOITER").behaviour is Behaviour.HOLD
    assert ModeTable("px4", "rover").boot_mode.name == "HOLD"
    assert rover.boot_mode.name == "MANUAL"


def test_do_set_mode_decoding():
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    px4 = ModeTable("px4", "copter")
    assert px4.from_command(custom, 4, 4).name == "MISSION"
    assert px4.from_command(custom, 6, 0).name == "OFFBOARD"
    assert px4.from_command(custom, 2, 0) is None  # ALTCTL is not offered
    assert px4.from_command(0, 4, 4) is None  # without the custom-mode flag
    apm = ModeTable("ardupilot", "copter")
    assert apm.from_command(custom, 4, 0).name == "GUIDED"
    assert apm.from_command(custom, 99, 0) is None
    assert px4_custom_mode(4, 3) == 50593792


def test_base_mode_flags():
    table = ModeTable("px4", "boat")
    hold = table.by_name("HOLD")
    armed = table.base_mode(hold, armed=True)
    assert armed & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert armed & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert not table.base_mode(hold, armed=False) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_unknown_choices_raise():
    with pytest.raises(ValueError, match="autopilot"):
        ModeTable("inav", "boat")
    with pytest.raises(ValueError, match="vehicle"):
        ModeTable("px4", "plane")
