"""The round-trip estimate and the retransmission timeouts drawn from it."""

from __future__ import annotations

import math

import pytest

from dcs_gcs.link.roundtrip import MIN_TIMEOUT, RoundTrip


def test_the_spec_default_until_measured():
    rt = RoundTrip()
    assert math.isnan(rt.rto) and rt.timeout(1.5) == 1.5 and rt.timeout(0.25, 3) == 0.25
    rt.add(float("nan"))
    rt.add(-1.0)
    assert rt.samples == 0


def test_a_steady_slow_link_waits_more_than_its_round_trip():
    rt = RoundTrip()
    for _ in range(50):
        rt.add(0.4)  # 200 ms each way, no jitter at all
    assert rt.srtt == pytest.approx(0.4)
    assert rt.rto == pytest.approx(0.5)  # the variation term is at least srtt / 4
    assert rt.timeout(0.25) == pytest.approx(0.5)  # longer than the spec's item wait
    assert rt.timeout(0.25, resends=3) == pytest.approx(0.5)  # capped at max(spec, rto)


def test_a_fast_link_resends_soon_and_backs_off_to_the_spec():
    rt = RoundTrip()
    for _ in range(50):
        rt.add(0.001)
    assert rt.timeout(1.5) == pytest.approx(MIN_TIMEOUT, rel=0.1)
    waits = [rt.timeout(1.5, k) for k in range(9)]
    assert waits[1] == waits[0] and waits[2] == pytest.approx(2 * waits[0])  # then doubling
    assert waits == sorted(waits) and waits[-1] == 1.5  # never beyond the spec's wait


def test_jitter_widens_the_timeout():
    steady, jittery = RoundTrip(), RoundTrip()
    for k in range(100):
        steady.add(0.1)
        jittery.add(0.1 + (0.08 if k % 2 else -0.08))
    assert jittery.srtt == pytest.approx(steady.srtt, abs=0.02)
    assert jittery.rto > steady.rto + 0.1
