"""Benchmark of the built-in SITL: wall time of a 20-flow-time-unit mission at ``--speedup 20``.

Runs ``dcs-sitl`` as a child process, uploads a mission over pymavlink whose execution takes
about 20 flow-time units (200 s of simulation at the default 10 s per unit), arms, starts it,
and waits for the last MISSION_ITEM_REACHED (with the position streams slowed to 1 Hz of
simulated time, as a client at 20x must, so that it keeps up). Prints the simulated and wall
durations, the achieved speed-up against the requested one (real-time expectation = simulated
duration), and the child's CPU use (from /proc) as a fraction of one core; as a baseline in the
same run, the CPU use of the vehicle idling with its default telemetry at ``--speedup 1`` and
at the requested speed-up.

    python bench/bench_sitl.py [--speedup 20]
"""

from __future__ import annotations

import argparse
import os
import time

from pymavlink import mavutil

from dcs_gcs.geo import GeoFrame
from sitl.launcher import SitlProcess, free_udp_port

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
#: Waypoints (domain units) and hold times (s): about 200 s of simulation in the double gyre.
ROUTE = [((0.3, 0.1), 40.0), ((0.3, 0.3), 40.0), ((0.1, 0.3), 40.0), ((0.1, 0.1), 40.0)]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, from /proc/PID/stat."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def connect(port: int):
    url = f"udpin:127.0.0.1:{port}"
    conn = mavutil.mavlink_connection(url, source_system=255, dialect="common")
    if conn.wait_heartbeat(timeout=10) is None:
        raise SystemExit("no heartbeat from dcs-sitl")
    return conn


def command(conn, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
    if ack is None or ack.command != cmd:
        raise SystemExit(f"no COMMAND_ACK for {cmd}")
    return ack.result


def upload(conn, frame: GeoFrame) -> None:
    m = conn.mav
    m.mission_count_send(1, 1, len(ROUTE), 0)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=5)
        if msg is None:
            raise SystemExit("mission upload timed out")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise SystemExit(f"mission upload refused: {msg.type}")
            return
        (x, y), hold = ROUTE[msg.seq]
        lat, lon = frame.domain_to_geodetic(x, y)
        m.mission_item_int_send(
            1, 1, msg.seq, 6, 16, int(msg.seq == 0), 1, hold, 2.0, 0, float("nan"),
            round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0, 0,
        )  # fmt: skip


def run_mission(speedup: float) -> dict[str, float]:
    port = free_udp_port()
    args = ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup)]
    with SitlProcess(args) as sitl:
        conn = connect(port)
        # A client must scale its rates with the speed-up: ask for 1 Hz (simulated) streams
        # so that this Python client keeps up with the wall clock (it measures time).
        for msg_id in (24, 30, 32, 33, 231):  # GPS_RAW_INT ATTITUDE LOCAL_POS GLOBAL_POS WIND
            command(conn, 511, msg_id, 1_000_000)
        command(conn, 511, 2, 100_000)  # SYSTEM_TIME at 10 Hz: the clock, to 0.1 s
        frame = GeoFrame()
        upload(conn, frame)
        command(conn, 400, 1)  # arm
        last_ms = 0
        cpu0, wall0 = cpu_seconds(sitl.pid), time.monotonic()
        if command(conn, 300) != 0:  # MISSION_START
            raise SystemExit("MISSION_START refused")
        start_ms = None
        while True:
            msg = conn.recv_match(blocking=True, timeout=30)
            if msg is None:
                raise SystemExit("mission stalled")
            if hasattr(msg, "time_boot_ms"):
                last_ms = msg.time_boot_ms
                start_ms = last_ms if start_ms is None else start_ms
            if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq == len(ROUTE) - 1:
                break
        wall = time.monotonic() - wall0
        cpu = cpu_seconds(sitl.pid) - cpu0
        conn.close()
    sim = (last_ms - start_ms) / 1000.0
    return {"sim": sim, "wall": wall, "cpu": cpu, "flow_units": sim / frame.time_scale}


def idle_cpu(speedup: float, wall: float) -> float:
    """CPU fraction of one core of a vehicle streaming telemetry for ``wall`` seconds."""
    port = free_udp_port()
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup)]) as sitl:
        conn = connect(port)
        cpu0, t0 = cpu_seconds(sitl.pid), time.monotonic()
        while time.monotonic() - t0 < wall:
            conn.recv_match(blocking=True, timeout=0.1)
        cpu = cpu_seconds(sitl.pid) - cpu0
        conn.close()
    return cpu / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, default=20.0)
    args = parser.parse_args()
    r = run_mission(args.speedup)
    achieved = r["sim"] / r["wall"]
    print(f"mission: {r['flow_units']:.2f} flow-time units = {r['sim']:.1f} s simulated")
    print(f"wall time at --speedup {args.speedup:g}: {r['wall']:.2f} s")
    print(
        f"real-time expectation {r['sim']:.1f} s -> achieved speed-up {achieved:.2f}x "
        f"(ratio to requested {achieved / args.speedup:.3f})"
    )
    print(
        f"sim loop CPU: {r['cpu']:.2f} s = {r['cpu'] / r['wall']:.1%} of one core "
        f"({r['cpu'] / r['sim'] * 1000:.2f} ms per simulated second)"
    )
    base = idle_cpu(1.0, 5.0)
    fast = idle_cpu(args.speedup, 5.0)
    print(
        f"idle vehicle CPU: {base:.1%} of a core at --speedup 1, {fast:.1%} at "
        f"--speedup {args.speedup:g} (ratio {fast / base:.1f}x for {args.speedup:g}x the work)"
    )


if __name__ == "__main__":
    main()
