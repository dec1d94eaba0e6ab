"""The flow clock's mapping between flow time and UTC, and a flow's epoch."""

from __future__ import annotations

import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.flow.clock import FlowClock, flow_epoch, format_utc, parse_utc


def test_utc_text_round_trips_to_the_millisecond():
    assert parse_utc("1970-01-01T00:01:00Z") == 60.0
    assert parse_utc("1970-01-01T00:01:00") == 60.0  # no zone: UTC
    assert parse_utc("1970-01-01T01:01:00+01:00") == 60.0
    for seconds in (1454306400.0, 1454306400.25, 1454306399.9996):
        assert parse_utc(format_utc(seconds)) == pytest.approx(seconds, abs=5e-4)
    assert format_utc(1454306400.25) == "2016-02-01T06:00:00.25Z"
    with pytest.raises(ValueError, match="'noon' is not an ISO 8601 UTC time"):
        parse_utc("noon")


def test_flow_time_and_utc_through_the_epoch_and_time_scale():
    clock = FlowClock("2016-02-01T00:00:00Z", time_scale=10.0, source="flow")
    start = parse_utc("2016-02-01T00:00:00Z")
    assert clock.utc(36.0) == start + 360.0
    assert clock.utc_text(36.0) == "2016-02-01T00:06:00Z"
    assert clock.flow_time(start + 360.0) == pytest.approx(36.0)
    assert FlowClock.from_dict(clock.to_dict()) == clock
    relative = FlowClock(None, 10.0)
    assert relative.utc(1.0) is None and relative.flow_time(start) is None
    # a relative plan gets its epoch when it starts: t0 = 2 flown at `start`
    started = relative.started_at(2.0, start)
    assert started.source == "operator" and started.utc(2.0) == pytest.approx(start)
    assert clock.started_at(2.0, start + 99) is clock  # an epoch stays
    with pytest.raises(ValueError, match="time_scale must be > 0"):
        FlowClock(None, 0.0)
    with pytest.raises(ValueError, match="not an ISO 8601"):
        FlowClock("yesterday", 1.0)


class _Forecast:
    def __init__(self, epoch):
        self.epoch = epoch


def test_a_flows_epoch_is_utc_only_in_the_standard_calendar():
    assert flow_epoch(_Forecast("2016-02-01T06:00:00Z")) == "2016-02-01T06:00:00Z"
    assert flow_epoch(_Forecast("2016-02-01T06:00:00Z (noleap calendar)")) is None
    assert flow_epoch(DoubleGyre()) is None  # analytic: no absolute times
    of = FlowClock.of_flow(_Forecast("2016-02-01T06:00:00Z"), 1.0)
    assert of.has_epoch and of.source == "flow"
    assert not FlowClock.of_flow(DoubleGyre(), 10.0).has_epoch
