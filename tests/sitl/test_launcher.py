"""``dcs-sitl`` as a process: ready line, clean stop, one-line errors; the in-process API."""

import contextlib
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow import DoubleGyre, save_npz
from sitl.__main__ import build_parser, main
from sitl.launcher import SitlProcess, free_udp_port, start_vehicle
from sitl.vehicle import SitlConfig, SitlError
from tests.sitl.helpers import Gcs

M = mavlink


def test_free_udp_port_is_bindable():
    port = free_udp_port()
    gcs = Gcs()
    try:
        assert 1024 <= port <= 65535 and gcs.port != port
    finally:
        gcs.close()


def test_process_prints_ready_streams_and_stops_by_pid():
    gcs = Gcs()
    try:
        args = ["--connect", f"udpout:127.0.0.1:{gcs.port}", "--speedup", "5", "--sysid", "7"]
        with SitlProcess(args) as sitl:
            assert sitl.info["sysid"] == "7" and sitl.info["autopilot"] == "px4"
            assert sitl.local_port > 0 and sitl.returncode is None
            gcs.target = ("127.0.0.1", sitl.local_port)
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and not gcs.take("HEARTBEAT"):
                time.sleep(0.02)
            gcs.send(M.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            while time.monotonic() < deadline and not (acks := gcs.take("COMMAND_ACK")):
                time.sleep(0.02)
            assert acks[0].result == M.MAV_RESULT_ACCEPTED
            pid = sitl.pid
        assert sitl.returncode == 0  # SIGTERM ends it cleanly
        assert any("dcs-sitl: stopped at sim" in line for line in sitl.stderr_tail)
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    finally:
        gcs.close()


def test_duration_ends_the_process_by_itself():
    sitl = SitlProcess(["--connect", "udpin:127.0.0.1:0", "--speedup", "20", "--duration", "10"])
    with sitl:
        assert sitl.wait(timeout=10) == 0
    summary = [line for line in sitl.stderr_tail if "stopped at sim" in line]
    assert summary and "sim 10.0" in summary[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--flow", "/nonexistent/flow.nc"], "no such file"),
        (["--connect", "tcp:1.2.3.4:5"], "expected udpout"),
        (["--signing-key", "12"], "--signing-key"),
        (["--start", "9", "9"], "outside the flow domain"),
        (["--param", "SIM_WARP=1"], "unknown parameter"),
        (["--time-scale", "-1"], "must be positive"),
        (["--epoch", "tomorrow"], "'tomorrow' is not an ISO 8601 UTC time"),
    ],
)
def test_bad_input_is_one_line_and_exit_code_2(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dcs-sitl: error: ") and message in lines[0]


def test_a_failing_child_process_is_reported_without_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "--flow", "missing.npz"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dcs-sitl: error: missing.npz: no such file")
    with pytest.raises(SitlError, match=r"exited with code 2.*no such file"):
        SitlProcess(["--flow", "missing.npz"]).start()


def test_cli_options_and_gridded_flow_file(tmp_path):
    path = tmp_path / "gyre.npz"
    save_npz(path, DoubleGyre(nx=21, ny=11, t_end=2.0, dt=0.5))
    gcs = Gcs()
    try:
        args = [
            "--connect", f"udpout:127.0.0.1:{gcs.port}", "--flow", str(path),
            "--autopilot", "ardupilot", "--vehicle", "sub", "--lat", "10", "--lon", "20",
            "--length-scale", "50", "--start", "0.5", "0.5", "--lockstep",
        ]  # fmt: skip
        with SitlProcess(args) as sitl:
            assert sitl.info["vehicle"] == "sub"
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and not (gps := gcs.take("GLOBAL_POSITION_INT")):
                time.sleep(0.02)
            hb = gcs.take("HEARTBEAT")[0]
            assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_SUBMARINE)
            # domain (0.5, 0.5) at 50 m per unit from (10, 20): 25 m north and east
            assert gps[0].lat * 1e-7 == pytest.approx(10 + 25 / 110574.0, abs=2e-5)
    finally:
        gcs.close()


def test_parser_defaults_match_the_design():
    args = build_parser().parse_args([])
    assert args.connect == "udpout:127.0.0.1:14540"
    assert (args.sysid, args.compid, args.autopilot, args.vehicle) == (1, 1, "px4", "boat")
    assert tuple(args.start) == (0.1, 0.1) and args.t0 == 0.0 and args.speedup == 1.0
    assert args.flow_clock == "held" and args.epoch is None
    assert build_parser().parse_args(["--t0", "2.5"]).t0 == 2.5  # the former name


def test_in_process_vehicle_thread_runs_and_stops():
    gcs = Gcs()
    vehicle = start_vehicle(SitlConfig(connect=f"udpout:127.0.0.1:{gcs.port}", speedup=20))
    try:
        time.sleep(0.3)
        assert vehicle.sim_time > 2.0
        assert gcs.take("HEARTBEAT")
    finally:
        vehicle.stop()
        gcs.close()
    assert not vehicle._thread.is_alive()
    assert np.isfinite(vehicle.stats()["cpu_seconds"])


PARENT = """
import sys, time
from sitl.launcher import SitlProcess
sitl = SitlProcess(["--connect", "udpin:127.0.0.1:0"]).start()
print(sitl.pid, flush=True)
time.sleep(120)
"""


@pytest.mark.skipif(not hasattr(os, "pidfd_open"), reason="needs Linux pidfds")
def test_a_sigkilled_parent_leaves_no_sitl_within_2_s():
    import select
    import signal

    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True, cwd=os.getcwd()
    )
    child = None
    try:
        child = int(parent.stdout.readline())
        with open(f"/proc/{child}/comm") as f:
            assert f.read().strip() == "dcs-sitl"  # plain ps, top and pgrep show this
        with open(f"/proc/{child}/cmdline", "rb") as f:
            assert f.read().split(b"\0")[0].startswith(b"dcs-sitl")  # ps aux, pgrep -f
        fd = os.pidfd_open(child)
        try:
            parent.send_signal(signal.SIGKILL)
            parent.wait(5)
            poller = select.poll()
            poller.register(fd, select.POLLIN)
            assert poller.poll(2000), "the SITL child outlived its parent by 2 s"
        finally:
            os.close(fd)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(5)
        parent.stdout.close()
        if child is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGKILL)


def test_parent_pid_already_gone_stops_at_once():
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(10)
    started = time.monotonic()
    code = main(["--connect", "udpin:127.0.0.1:0", "--parent-pid", str(dead.pid)])
    assert code == 0 and time.monotonic() - started < 10
