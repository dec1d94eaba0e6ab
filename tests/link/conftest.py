"""Fixtures for the link tests: synthetic plans, free ports, MAVSDK as a vehicle, and a
scripted pymavlink peer for protocol corner cases no real vehicle produces on demand."""

from __future__ import annotations

import importlib.util
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from dcs_gcs.link.connection import ConnectionUrl, mavlink, mavlink2_connection
from sitl.launcher import SitlProcess
from tests.ports import free_udp_port

HERE = Path(__file__).parent


def _mission_fixtures():
    spec = importlib.util.spec_from_file_location(
        "mission_fixtures", HERE.parent / "mission" / "conftest.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_plan = _mission_fixtures().make_plan


@pytest.fixture
def plan_factory():
    return make_plan


#: Arguments of a SITL vehicle able to fly the test plans.
FLIGHT_VEHICLE = ("--param", "SIM_MAX_SPD=10")


@pytest.fixture
def flight_sitl():
    """Start ``dcs-sitl`` children able to fly the test plans, listening on a port they pick
    (``proc.gcs_url`` reaches them); stopped at the end."""
    started: list[SitlProcess] = []

    def start(*args: str, speedup: float = 10.0) -> SitlProcess:
        argv = ["--connect", "udpin:127.0.0.1:0", "--speedup", str(speedup)]
        started.append(SitlProcess([*argv, *FLIGHT_VEHICLE, *args]).start())
        return started[-1]

    try:
        yield start
    finally:
        for proc in started:
            proc.stop()


class MavsdkVehicle:
    """A MAVSDK MissionRawServer in a child process, listening on UDP (or TCP with
    ``tcp=True``); ``url`` is the ground station's URL, ``next_line()`` its reports."""

    def __init__(self, tcp: bool = False) -> None:
        self.port = free_udp_port()
        self.url = f"{'tcp' if tcp else 'udpout'}:127.0.0.1:{self.port}"
        listen = f"{'tcpin' if tcp else 'udpin'}://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "mavsdk_vehicle.py"), listen],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        if self.next_line(10.0) != "ready":
            raise RuntimeError("MAVSDK vehicle did not start")

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.strip())

    def next_line(self, timeout: float = 5.0) -> str | None:
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return None

    def stop(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=5)


@pytest.fixture(scope="module")
def mavsdk_vehicle():
    vehicle = MavsdkVehicle()
    try:
        yield vehicle
    finally:
        vehicle.stop()


@pytest.fixture
def start_mavsdk_vehicle():
    """Start MAVSDK vehicles with MavsdkVehicle's options; all stopped at the end."""
    started: list[MavsdkVehicle] = []

    def start(**kwargs) -> MavsdkVehicle:
        started.append(MavsdkVehicle(**kwargs))
        return started[-1]

    try:
        yield start
    finally:
        for vehicle in started:
            vehicle.stop()


class ScriptedPeer:
    """A pymavlink endpoint (system 1 component 1 by default) on a thread, answering each
    message it receives with ``script(peer, msg)``. It sends a HEARTBEAT every 0.2 s."""

    def __init__(
        self,
        script: Callable[[ScriptedPeer, object], None] | None = None,
        system: int = 1,
        component: int = 1,
        signing_key: bytes | None = None,
    ):
        self.conn = mavlink2_connection(
            ConnectionUrl("udpin", "127.0.0.1", 0),  # the system picks a free port: no race
            source_system=system,
            source_component=component,
        )
        self.port = self.conn.port.getsockname()[1]
        self.url = f"udpout:127.0.0.1:{self.port}"
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.script = script
        self.received: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def mav(self):
        return self.conn.mav

    def _run(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_beat and self.conn.clients:
                self.mav.heartbeat_send(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0
                )
                next_beat = time.monotonic() + 0.2
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            if self.script is not None and msg.get_type() != "HEARTBEAT":
                self.script(self, msg)

    def of_type(self, kind: str) -> list:
        return [m for m in self.received if m.get_type() == kind]

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


@pytest.fixture
def scripted_peer():
    peers: list[ScriptedPeer] = []

    def start(script=None, **kwargs) -> ScriptedPeer:
        peers.append(ScriptedPeer(script, **kwargs))
        return peers[-1]

    try:
        yield start
    finally:
        for peer in peers:
            peer.stop()
