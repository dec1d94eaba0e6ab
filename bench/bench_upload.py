"""Benchmark: a 100-item mission upload plus its download check, on loopback.

Run ``python bench/bench_upload.py [--runs N] [--items N]``. For every vehicle in
:data:`VEHICLES` (the built-in SITL and MAVSDK's MissionRawServer acting as a vehicle) and
every upload backend in :data:`BACKENDS`, it prints the median / min / max wall time of
upload + download-compare over ``--runs`` runs, and the ratio of the median to the target
(0.2 s) and to the first backend (the baseline, measured in the same process).

Backends: ``pymavlink`` (the mission client), ``mavsdk`` (MAVSDK's MissionRaw on its own
link) and ``mavsdk-raw`` (MAVSDK through a shared pymavlink link, as ``fly`` uses it).
To add a backend, add one function ``(url, items, home_item) -> seconds`` to ``BACKENDS``;
to add a vehicle, one context manager ``() -> URL for the ground station`` to ``VEHICLES``.
"""

from __future__ import annotations

import argparse
import contextlib
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET_SECONDS = 0.2


def mission_items(n: int):
    """``n`` mission items from a synthetic plan (a spline through 5 points in the gyre domain)."""
    from scipy.interpolate import CubicSpline

    from dcs_gcs.mission import plan_to_mission
    from dcs_gcs.plan import Plan, Trajectory
    from dcs_gcs.spec import MissionSpec

    points = np.array([[0.1, 0.1], [0.5, 0.8], [1.0, 0.3], [1.5, 0.7], [1.9, 0.9]])
    t_points = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    curve = CubicSpline(t_points / 0.3, points, bc_type="natural")
    t = np.linspace(0.0, t_points[-1] / 0.3, 41)
    nodes = np.searchsorted(t, t_points / 0.3 - 1e-9)
    xy = curve(t)
    xy[nodes] = points
    spec = MissionSpec()
    spec.mission.spacing = max(0.5, 300.0 / n)
    plan = Plan(
        spec, points[1:-1], np.arange(3), [0, 1, 2], Trajectory(t, xy, curve(t, 1), nodes), {}
    )
    items = plan_to_mission(plan).items
    if len(items) < n:
        raise SystemExit(f"could only make {len(items)} items")
    return items[:n]


# --------------------------------------------------------------------------- vehicles
@contextlib.contextmanager
def mavsdk_server() -> Iterator[str]:
    """MAVSDK 4 as a vehicle (MissionRawServer, tests/link/mavsdk_vehicle.py), a child process."""
    from dcs_gcs.link.connection import ConnectionUrl

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    url = ConnectionUrl("udpin", "127.0.0.1", port)
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "link" / "mavsdk_vehicle.py"), url.mavsdk()],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("MAVSDK vehicle did not start")
        yield f"udpout:127.0.0.1:{port}"
    finally:
        proc.kill()
        proc.wait(timeout=5)


@contextlib.contextmanager
def sitl_vehicle() -> Iterator[str]:
    """The built-in SITL (``python -m sitl``) in a child process, the GCS listening."""
    from sitl.launcher import SitlProcess, free_udp_port

    port = free_udp_port()
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}"]):
        yield f"udpin:127.0.0.1:{port}"


VEHICLES: dict[str, Callable[[], contextlib.AbstractContextManager[str]]] = {
    "sitl": sitl_vehicle,
    "mavsdk-server": mavsdk_server,
}


# --------------------------------------------------------------------------- backends
class _PymavlinkBackend:
    """The pymavlink mission client; the connection is opened once per vehicle."""

    def __init__(self) -> None:
        self.conn = None
        self.url = None

    def __call__(self, url: str, items, home_item: bool) -> float:
        from dcs_gcs.link.connection import connect
        from dcs_gcs.link.mission_client import MissionClient

        if self.url != url:
            if self.conn is not None:
                self.conn.close()
            self.conn, self.url = connect(url, timeout=15.0), url
        t0 = time.perf_counter()
        result = MissionClient(self.conn).upload(items, home_item=home_item)
        seconds = time.perf_counter() - t0
        assert result.verified and result.items == len(items)
        return seconds

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = self.url = None


class _MavsdkBackend:
    """MAVSDK's MissionRaw (``dcs_gcs.link.mavsdk_backend``), upload + download-compare.

    ``shared=False``: MAVSDK opens the link itself (``dcs-gcs upload --via mavsdk``);
    ``shared=True``: through a pymavlink connection on MAVSDK's raw transport, as ``fly``
    and ``upload --via mavsdk --tlog`` use it (everything recorded).
    """

    def __init__(self, shared: bool = False) -> None:
        self.shared = shared
        self.conn = self.link = self.url = None

    def __call__(self, url: str, items, home_item: bool) -> float:
        from dcs_gcs.link.connection import MavConnection
        from dcs_gcs.link.mavsdk_backend import MavsdkLink

        if self.url != url:
            self.close()
            if self.shared:
                self.conn = MavConnection(url, heartbeat_interval=0.0).open()
                self.link = MavsdkLink(conn=self.conn, timeout=15.0)
            else:
                self.link = MavsdkLink(url, timeout=15.0)
            self.url = url
        t0 = time.perf_counter()
        result = self.link.upload(items, home_item=home_item)
        seconds = time.perf_counter() - t0
        assert result.verified and result.items == len(items)
        return seconds

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
        if self.conn is not None:
            self.conn.close()
        self.conn = self.link = self.url = None


BACKENDS: dict[str, Callable[[str, list, bool], float]] = {
    "pymavlink": _PymavlinkBackend(),
    "mavsdk": _MavsdkBackend(),
    "mavsdk-raw": _MavsdkBackend(shared=True),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--vehicle", choices=sorted(VEHICLES), action="append")
    args = parser.parse_args()
    items = mission_items(args.items)
    print(f"{args.items}-item upload + download check on loopback, {args.runs} runs each")
    print(
        f"{'vehicle':<14} {'backend':<11} {'median s':>9} {'min s':>8} {'max s':>8}"
        f" {'/target':>8} {'/baseline':>9}"
    )
    for vname in args.vehicle or list(VEHICLES):
        try:
            context = VEHICLES[vname]()
            url = context.__enter__()
        except Exception as exc:  # a vehicle that cannot start is reported, not fatal
            print(f"{vname:<14} unavailable: {exc}")
            continue
        try:
            baseline = None
            for bname, backend in BACKENDS.items():
                backend(url, items, False)  # warm-up (connection, first heartbeat)
                times = [backend(url, items, False) for _ in range(args.runs)]
                med = statistics.median(times)
                baseline = baseline or med
                print(
                    f"{vname:<14} {bname:<11} {med:9.4f} {min(times):8.4f} {max(times):8.4f}"
                    f" {med / TARGET_SECONDS:8.2f} {med / baseline:9.2f}"
                )
                if hasattr(backend, "close"):
                    backend.close()
        finally:
            context.__exit__(None, None, None)


if __name__ == "__main__":
    main()
