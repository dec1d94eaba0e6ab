"""PARAM protocol on the wire: list, read by name and index, set, refusals."""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.params import PARAMS, Parameters

M = mavlink


def _name(msg) -> str:
    raw = msg.param_id
    return (raw.decode() if isinstance(raw, bytes) else raw).rstrip("\x00")


def test_request_list_sends_every_parameter(bench):
    bench.gcs.send(M.MAVLink_param_request_list_message(1, 1))
    bench.steps(2)
    values = bench.gcs.take("PARAM_VALUE")
    assert [_name(v) for v in values] == [p.name for p in PARAMS]
    assert all(v.param_count == len(PARAMS) for v in values)
    assert [v.param_index for v in values] == list(range(len(PARAMS)))
    assert all(v.param_type == M.MAV_PARAM_TYPE_REAL32 for v in values)


def test_read_by_name_and_index(bench):
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"SIM_ACC_RAD", -1))
    value = bench.expect("PARAM_VALUE")
    assert (_name(value), value.param_value) == ("SIM_ACC_RAD", 2.0)
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert _name(bench.expect("PARAM_VALUE")) == PARAMS[0].name
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"NOPE", -1))
    bench.none("PARAM_VALUE", 3)
    assert any("unknown param NOPE" in t.text for t in bench.gcs.take("STATUSTEXT"))


def test_set_changes_the_vehicle_and_refusals_answer_the_old_value(bench):
    v = bench.vehicle
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"SIM_CRUISE_SPD", 1.25, 9))
    value = bench.expect("PARAM_VALUE")
    assert (_name(value), value.param_value) == ("SIM_CRUISE_SPD", 1.25)
    assert v.limits.cruise_speed == 1.25
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"SIM_MAX_ACC", -3.0, 9))
    value = bench.expect("PARAM_VALUE")
    assert value.param_value == 2.0 and v.limits.max_accel == 2.0
    assert any("outside" in t.text for t in bench.gcs.take("STATUSTEXT"))
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"SIM_FLOW_NOISE", 0.05, 9))
    bench.expect("PARAM_VALUE")
    bench.gcs.clear()
    wind = bench.expect("WIND_COV")
    assert wind.var_horiz == pytest.approx(0.05) and wind.horiz_accuracy == pytest.approx(0.05)


def test_overrides_are_validated():
    assert Parameters({"sim_max_spd": 4.0})["SIM_MAX_SPD"] == 4.0
    with pytest.raises(ValueError, match="unknown parameter"):
        Parameters({"SIM_WARP": 9.0})
    with pytest.raises(ValueError, match="outside"):
        Parameters({"SIM_ACC_RAD": 0.0})
