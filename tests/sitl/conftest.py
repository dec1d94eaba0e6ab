"""Fixtures for SITL tests (see :mod:`tests.sitl.helpers`)."""

from __future__ import annotations

import pytest

from sitl.vehicle import SitlConfig, Vehicle
from tests.sitl.helpers import Bench, Gcs


@pytest.fixture
def bench_factory():
    """``make(**SitlConfig fields) -> Bench``; every vehicle and socket is closed afterwards."""
    made: list[Bench] = []

    def make(signing_key: bytes | None = None, gcs_key: bytes | None = None, **fields) -> Bench:
        gcs = Gcs(signing_key=gcs_key)
        fields.setdefault("lockstep", True)
        fields.setdefault("seed", 0)
        config = SitlConfig(
            connect=f"udpout:127.0.0.1:{gcs.port}", signing_key=signing_key, **fields
        )
        vehicle = Vehicle(config)
        gcs.target = ("127.0.0.1", vehicle.local_address[1])
        bench = Bench(vehicle, gcs)
        made.append(bench)
        return bench

    yield make
    for b in made:
        b.vehicle.stop()
        b.gcs.close()


@pytest.fixture
def bench(bench_factory) -> Bench:
    """A lockstep PX4 boat with default settings."""
    return bench_factory()
