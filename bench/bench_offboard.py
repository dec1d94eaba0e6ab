"""Benchmark: the offboard streamer's setpoint rate and jitter, measured at the vehicle.

Run ``python bench/bench_offboard.py [--seconds 60] [--speedup 1 [10 ...]] [--via ...]``.
For each backend and speed-up it starts ``dcs-sitl`` as a child process and, between it and
the ground station, a sniffer relay in a second child process (this script with
``--relay``): it forwards every datagram both ways and notes when each
SET_POSITION_TARGET_LOCAL_NED arrives and the vehicle's own clock (GLOBAL_POSITION_INT
``time_boot_ms``) passing the other way. The streamer flies a straight plan lasting
``--seconds`` of vehicle time; the setpoints that reached the vehicle while it followed
the plan give the rate and the intervals (on the vehicle's clock: arrival times mapped
through its stamps). Printed: rate, its ratio to the target, interval mean / std
(jitter) / 99th percentile / max, the share of intervals within 10 % of the period, the
slots the sender skipped as late, and the ratio of each backend's jitter to the first's.
"""

from __future__ import annotations

import argparse
import json
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SETPOINT_ID = 84  # SET_POSITION_TARGET_LOCAL_NED
STAMP_ID = 33  # GLOBAL_POSITION_INT (time_boot_ms first)


# --------------------------------------------------------------------------- the relay
def _frames(data: bytes):
    """(msgid, payload) of each MAVLink 2 frame in a datagram."""
    i = 0
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        length, incompat = data[i + 1], data[i + 2]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        yield msgid, data[i + 10 : i + 10 + length]
        i += 12 + length + (13 if incompat & 1 else 0)


def relay(vehicle_port: int, out: Path) -> None:
    """Forward GCS <-> vehicle on loopback, recording setpoint arrivals and vehicle stamps."""
    gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_side.bind(("127.0.0.1", 0))
    vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle_side.bind(("127.0.0.1", 0))
    vehicle = ("127.0.0.1", vehicle_port)
    setpoints: list[float] = []
    stamps: list[tuple[float, float]] = []
    running = [True]
    signal.signal(signal.SIGTERM, lambda *a: running.__setitem__(0, False))
    print(gcs_side.getsockname()[1], flush=True)
    gcs = None
    while running[0]:
        ready, _, _ = select.select([gcs_side, vehicle_side], [], [], 0.1)
        for sock in ready:
            data, addr = sock.recvfrom(65535)
            now = time.monotonic()
            if sock is gcs_side:
                gcs = addr
                vehicle_side.sendto(data, vehicle)
                setpoints += [now for mid, _ in _frames(data) if mid == SETPOINT_ID]
            else:
                if gcs is not None:
                    gcs_side.sendto(data, gcs)
                for mid, payload in _frames(data):
                    if mid == STAMP_ID:
                        (ms,) = struct.unpack_from("<I", payload.ljust(4, b"\0"))
                        stamps.append((now, ms * 1e-3))
    out.write_text(json.dumps({"setpoints": setpoints, "stamps": stamps}))


# --------------------------------------------------------------------------- the bench
def straight_plan(seconds: float):
    """A straight plan across the domain lasting ``seconds`` of vehicle time."""
    from dcs_gcs.plan import Plan, Trajectory
    from dcs_gcs.spec import MissionSpec

    spec = MissionSpec()
    duration = seconds / spec.geo.time_scale
    t = np.linspace(0.0, duration, 13)
    start, goal = np.array([0.1, 0.1]), np.array([1.9, 0.9])
    xy = start + np.outer(t / duration, goal - start)
    vel = np.tile((goal - start) / duration, (t.size, 1))
    return Plan(spec, xy[[6]], [0], [0], Trajectory(t, xy, vel, [0, 6, 12]), {"D": duration})


def run_once(via: str, speedup: float, seconds: float, rate: float) -> dict:
    from dcs_gcs.link.fly import fly
    from sitl.launcher import SitlProcess

    plan = straight_plan(seconds)
    params = {"SIM_MAX_SPD": 10}
    argv = ["--connect", "udpin:127.0.0.1:0", "--speedup", f"{speedup:g}"]
    for name, value in params.items():
        argv += ["--param", f"{name}={value:g}"]
    sitl = SitlProcess(argv).start()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "relay.json"
        relay_proc = subprocess.Popen(
            [sys.executable, __file__, "--relay", str(sitl.local_port), str(out)],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            port = int(relay_proc.stdout.readline())
            result = fly(
                plan, f"udpout:127.0.0.1:{port}", mode="offboard", via=via, rate=rate, timeout=10
            )
        finally:
            relay_proc.terminate()
            relay_proc.wait(timeout=10)
            sitl.stop()
        seen = json.loads(out.read_text())
    walls = np.array(seen["setpoints"])
    stamps = np.array(seen["stamps"])
    vehicle = np.interp(walls, stamps[:, 0], stamps[:, 1])  # arrival on the vehicle's clock
    following = (vehicle >= result.start_time) & (vehicle <= result.end_time)
    v = vehicle[following]
    dt = np.diff(v)
    period = 1.0 / rate
    return {
        "rate": (v.size - 1) / (v[-1] - v[0]),
        "mean": float(dt.mean()),
        "std": float(dt.std()),
        "p99": float(np.percentile(dt, 99)),
        "max": float(dt.max()),
        "within": float(np.mean(np.abs(dt - period) <= 0.1 * period)),
        "late": result.offboard["late"],
        "count": int(v.size),
        "span": float(v[-1] - v[0]),
    }


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--relay":
        relay(int(sys.argv[2]), Path(sys.argv[3]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="vehicle seconds (60)")
    parser.add_argument("--speedup", type=float, nargs="+", default=[1.0])
    parser.add_argument("--rate", type=float, default=20.0, help="target Hz (20)")
    parser.add_argument("--via", nargs="+", default=["pymavlink", "mavsdk"])
    args = parser.parse_args()
    print(
        f"offboard setpoints at {args.rate:g} Hz of vehicle time, {args.seconds:g} s of "
        "following, measured at the vehicle (sniffer relay, vehicle clock)"
    )
    print(
        f"{'via':<10} {'speedup':>7} {'rate Hz':>8} {'/target':>8} {'mean ms':>8} "
        f"{'std ms':>7} {'p99 ms':>7} {'max ms':>7} {'in 10%':>7} {'late':>5} {'std/base':>8}"
    )
    for speedup in args.speedup:
        base = None
        for via in args.via:
            r = run_once(via, speedup, args.seconds, args.rate)
            base = base or r["std"]
            print(
                f"{via:<10} {speedup:7g} {r['rate']:8.3f} {r['rate'] / args.rate:8.3f} "
                f"{r['mean'] * 1e3:8.2f} {r['std'] * 1e3:7.2f} {r['p99'] * 1e3:7.2f} "
                f"{r['max'] * 1e3:7.2f} {r['within']:7.1%} {r['late']:5d} {r['std'] / base:8.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
