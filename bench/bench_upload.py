"""Benchmark: a 100-item mission upload plus its download check, on lossy and slow links.

Run ``python bench/bench_upload.py [--runs N] [--items N] [--link LOSS:LATENCY_MS ...]
[--vehicle NAME ...] [--backend NAME ...]``. Every vehicle of :data:`VEHICLES` (the built-in
SITL and MAVSDK's MissionRawServer acting as a vehicle) is reached through a
:class:`sitl.relay.LossyRelay` that drops each datagram with probability LOSS and delays it
by LATENCY_MS (one way, wall time); the default links are a clean one, 5 % and 20 % loss,
and 200 ms latency. For every vehicle, link and upload backend of :data:`BACKENDS` it runs
``--runs`` uploads + download-compares back to back on one connection and prints how many
succeeded (verified by download), the median / min / max wall time of the successful ones,
the items the ground station sent more than once (pymavlink backend; MAVSDK does not tell),
and the ratio of the median to the target (:data:`TARGETS`) and to the first backend on the
same vehicle and link (the baseline, measured in the same process).

Backends: ``pymavlink`` (the mission client), ``mavsdk`` (MAVSDK's MissionRaw on its own
link, in its child process) and ``mavsdk-raw`` (MAVSDK through a shared pymavlink link, as
``fly`` uses it). To add a backend, add a class with ``open(url)``, ``__call__(items) ->
(seconds, resent)`` and ``close()`` to ``BACKENDS``; to add a vehicle, a context manager
``() -> (host, port) the vehicle listens on`` to ``VEHICLES``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
#: Median seconds aimed at, per loss (issue 15): 2 s at 5 %, 10 s at 20 %.
TARGETS = {0.0: 1.0, 0.05: 2.0, 0.2: 10.0}
DEFAULT_LINKS = ("0:0", "0.05:0", "0.2:0", "0:200")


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
#: MAVSDK's timeout in the MissionRawServer vehicle (None: its default, 0.5 s).
SERVER_TIMEOUT: list[float | None] = [None]


@contextlib.contextmanager
def mavsdk_server() -> Iterator[tuple[str, int]]:
    """MAVSDK 4 as a vehicle (MissionRawServer, tests/link/mavsdk_vehicle.py), a child process
    listening on a free port; its reports are read (and dropped) so its pipe never fills."""
    from sitl.launcher import free_udp_port

    port = free_udp_port()
    timeout = [] if SERVER_TIMEOUT[0] is None else [str(SERVER_TIMEOUT[0])]
    proc = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "tests" / "link" / "mavsdk_vehicle.py"),
            f"udpin://127.0.0.1:{port}",
            *timeout,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("MAVSDK vehicle did not start")
        threading.Thread(target=proc.stdout.read, daemon=True).start()
        yield ("127.0.0.1", port)
    finally:
        proc.kill()
        proc.wait(timeout=5)


@contextlib.contextmanager
def sitl_vehicle() -> Iterator[tuple[str, int]]:
    """The built-in SITL (``python -m sitl``) in a child process, listening on a free port."""
    from sitl.launcher import SitlProcess

    with SitlProcess(["--connect", "udpin:127.0.0.1:0"]) as proc:
        yield ("127.0.0.1", proc.local_port)


VEHICLES: dict[str, Callable[[], contextlib.AbstractContextManager[tuple[str, int]]]] = {
    "sitl": sitl_vehicle,
    "mavsdk-server": mavsdk_server,
}


# --------------------------------------------------------------------------- backends
class PymavlinkBackend:
    """The pymavlink mission client on one connection (as ``dcs-gcs upload``: 3 attempts)."""

    def open(self, url: str) -> None:
        from dcs_gcs.link.connection import connect
        from dcs_gcs.link.mission_client import MissionClient

        self.conn = connect(url, timeout=15.0)
        self.client = MissionClient(self.conn, attempts=3)

    def __call__(self, items) -> tuple[float, int | None]:
        t0 = time.perf_counter()
        result = self.client.upload(items)
        seconds = time.perf_counter() - t0
        assert result.verified and result.items == len(items), result.verify_error
        return seconds, result.resent

    def close(self) -> None:
        self.conn.close()


class MavsdkBackend:
    """MAVSDK's MissionRaw (``dcs_gcs.link.mavsdk_backend``), upload + download-compare.

    ``shared=False``: MAVSDK opens the link itself (``dcs-gcs upload --via mavsdk``);
    ``shared=True``: through a pymavlink connection on MAVSDK's raw transport, as ``fly``
    and ``upload --via mavsdk --tlog`` use it (everything recorded).
    """

    def __init__(self, shared: bool = False) -> None:
        self.shared = shared
        self.conn = None

    def open(self, url: str) -> None:
        from dcs_gcs.link.connection import MavConnection
        from dcs_gcs.link.mavsdk_backend import MavsdkLink

        if self.shared:
            self.conn = MavConnection(url, heartbeat_interval=0.0).open()
            self.link = MavsdkLink(conn=self.conn, timeout=15.0)
        else:
            self.link = MavsdkLink(url, timeout=15.0)

    def __call__(self, items) -> tuple[float, int | None]:
        t0 = time.perf_counter()
        result = self.link.upload(items, attempts=3)
        seconds = time.perf_counter() - t0
        assert result.verified and result.items == len(items), result.verify_error
        return seconds, None

    def close(self) -> None:
        self.link.close()
        if self.conn is not None:
            self.conn.close()
            self.conn = None


BACKENDS: dict[str, Callable[[], object]] = {
    "pymavlink": PymavlinkBackend,
    "mavsdk": MavsdkBackend,
    "mavsdk-raw": lambda: MavsdkBackend(shared=True),
}


def parse_link(text: str) -> tuple[float, float]:
    """``LOSS:LATENCY_MS`` -> (loss, latency seconds)."""
    loss, _, latency = text.partition(":")
    return float(loss), float(latency or 0.0) / 1000.0


def measure(vname: str, bname: str, link: tuple[float, float], items, runs: int) -> dict:
    """``runs`` uploads with one backend to one vehicle over one relayed link."""
    from sitl.relay import LossyRelay

    loss, latency = link
    times, resent, failures = [], [], []
    with VEHICLES[vname]() as address, LossyRelay(address, loss=loss, latency=latency) as relay:
        backend = BACKENDS[bname]()
        backend.open(f"udpout:127.0.0.1:{relay.port}")
        try:
            for _ in range(runs):
                try:
                    seconds, extra = backend(items)
                except Exception as exc:  # a failed run is counted and named, not fatal
                    failures.append(f"{type(exc).__name__}: {exc}")
                    continue
                times.append(seconds)
                if extra is not None:
                    resent.append(extra)
        finally:
            backend.close()
    return {"times": times, "resent": resent, "failures": failures}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--link", action="append", metavar="LOSS:LATENCY_MS")
    parser.add_argument("--vehicle", choices=sorted(VEHICLES), action="append")
    parser.add_argument("--backend", choices=list(BACKENDS), action="append")
    parser.add_argument(
        "--server-timeout",
        type=float,
        metavar="S",
        help="MAVSDK's timeout in the MissionRawServer vehicle (its re-request wait; 0.5)",
    )
    args = parser.parse_args()
    SERVER_TIMEOUT[0] = args.server_timeout
    items = mission_items(args.items)
    server = "default" if args.server_timeout is None else f"{args.server_timeout:g} s"
    print(
        f"{args.items}-item upload + download check through a lossy relay, {args.runs} runs"
        f" (MissionRawServer timeout: {server})"
    )
    print(
        f"{'vehicle':<14} {'backend':<11} {'loss':>5} {'lat ms':>6} {'ok':>6} {'median s':>9}"
        f" {'min s':>7} {'max s':>7} {'resent':>7} {'/target':>8} {'/baseline':>9}",
        flush=True,
    )
    for vname in args.vehicle or list(VEHICLES):
        for link in map(parse_link, args.link or DEFAULT_LINKS):
            baseline = None
            for bname in args.backend or list(BACKENDS):
                try:
                    got = measure(vname, bname, link, items, args.runs)
                except Exception as exc:  # a vehicle or backend that cannot start
                    print(f"{vname:<14} {bname:<11} unavailable: {exc}", flush=True)
                    continue
                times, resent = got["times"], got["resent"]
                med = statistics.median(times) if times else math.nan
                baseline = baseline or (med if times else None)
                target = TARGETS.get(link[0]) if link[1] == 0 else None
                extra = f"{statistics.median(resent):7.0f}" if resent else f"{'-':>7}"
                low, high = min(times, default=math.nan), max(times, default=math.nan)
                print(
                    f"{vname:<14} {bname:<11} {link[0]:5.2f} {link[1] * 1e3:6.0f}"
                    f" {len(times):>3}/{args.runs:<2} {med:9.3f} {low:7.3f} {high:7.3f}"
                    f" {extra} {med / target if target else math.nan:8.2f}"
                    f" {med / baseline if baseline else math.nan:9.2f}",
                    flush=True,
                )
                for failure in sorted(set(got["failures"])):
                    count = got["failures"].count(failure)
                    print(f"    {count} x {failure}", flush=True)


if __name__ == "__main__":
    main()
