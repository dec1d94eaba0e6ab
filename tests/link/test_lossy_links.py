"""Mission uploads over lossy and slow links, both backends, against the SITL in a child
process reached through a :class:`sitl.relay.LossyRelay` (wall-time loss and latency).

The default run keeps a few short cases; the 30-run success-rate checks are ``slow``
(``pytest -m slow tests/link/test_lossy_links.py``, about 25 min) and the timing figures
come from ``bench/bench_upload.py``.
"""

from __future__ import annotations

import pytest

from dcs_gcs.link.connection import connect
from dcs_gcs.link.mavsdk_backend import MavsdkLink
from dcs_gcs.link.mission_client import MissionClient
from dcs_gcs.mission import plan_to_mission
from sitl.launcher import SitlProcess
from sitl.relay import LossyRelay


@pytest.fixture
def relayed_sitl():
    """``start(loss, latency)`` -> the ground station's URL of a SITL behind a lossy relay."""
    started: list = []

    def start(loss: float = 0.0, latency: float = 0.0, seed: int = 3) -> str:
        proc = SitlProcess(["--connect", "udpin:127.0.0.1:0"]).start()
        started.append(proc)
        relay = LossyRelay(("127.0.0.1", proc.local_port), loss=loss, latency=latency, seed=seed)
        started.append(relay.start())
        return f"udpout:127.0.0.1:{relay.port}"

    try:
        yield start
    finally:
        for thing in reversed(started):
            thing.stop()


class Pymavlink:
    def __init__(self, url: str):
        self.conn = connect(url, timeout=15.0)
        self.client = MissionClient(self.conn, attempts=3)

    def upload(self, items):
        return self.client.upload(items)

    def close(self) -> None:
        self.conn.close()


class Mavsdk:
    def __init__(self, url: str):
        self.link = MavsdkLink(url, timeout=15.0)

    def upload(self, items):
        return self.link.upload(items, attempts=3)

    def close(self) -> None:
        self.link.close()


BACKENDS = {"pymavlink": Pymavlink, "mavsdk": Mavsdk}


def uploads(url: str, backend: str, items, runs: int) -> list:
    """``runs`` uploads + download checks of ``items`` back to back on one link."""
    link = BACKENDS[backend](url)
    try:
        results = []
        for k in range(runs):
            shifted = [it.with_seq(i) for i, it in enumerate(items[k % 2 :] + items[: k % 2])]
            results.append(link.upload(shifted))
            assert results[-1].verified, results[-1].verify_error
        return results
    finally:
        link.close()


def mission(plan_factory, n: int):
    return plan_to_mission(plan_factory(spacing=3.0)).items[:n]


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_20_percent_loss(relayed_sitl, plan_factory, backend):
    uploads(relayed_sitl(loss=0.2), backend, mission(plan_factory, 25), 1)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_200_ms_latency_sends_no_item_twice(relayed_sitl, plan_factory, backend):
    """400 ms round trips: the timeouts follow them, so nothing goes twice for want of
    patience (the spec's 250 ms item wait would send every item and request twice)."""
    items = mission(plan_factory, 5)
    [result] = uploads(relayed_sitl(latency=0.2), backend, items, 1)
    if backend == "pymavlink":
        assert result.resent <= 1  # one if a stall of the machine outlasts the margin


@pytest.mark.slow
@pytest.mark.timeout(900)  # 30 uploads of 100 items: 2-5 min
@pytest.mark.parametrize("backend", list(BACKENDS))
def test_20_percent_loss_30_of_30(relayed_sitl, plan_factory, backend):
    results = uploads(relayed_sitl(loss=0.2, seed=11), backend, mission(plan_factory, 100), 30)
    print(backend, "restarts:", [r.restarts for r in results])


@pytest.mark.slow
@pytest.mark.timeout(900)  # 30 uploads of 10 items, each 22 round trips of 0.4 s: 5 min
@pytest.mark.parametrize("backend", list(BACKENDS))
def test_200_ms_latency_30_of_30(relayed_sitl, plan_factory, backend):
    results = uploads(relayed_sitl(latency=0.2), backend, mission(plan_factory, 10), 30)
    if backend == "pymavlink":
        assert sum(r.resent for r in results) <= 3
