"""``dcs-gcs fly``, ``dcs-gcs reconstruct`` and ``upload --via mavsdk`` against the SITL, and
their one-line errors."""

from __future__ import annotations

import importlib.util
import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dcs_gcs.cli import main
from dcs_gcs.link.fly import sidecar_path
from sitl.launcher import SitlProcess

TESTS = Path(__file__).parents[1]
SHORT = np.array([[0.1, 0.1], [0.35, 0.3], [0.6, 0.2]])


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_plan = _load(TESTS / "mission" / "conftest.py", "mission_fixtures_cli").make_plan


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def vehicle():
    """A SITL (x10, a vehicle able to fly the plan) for the whole module; its GCS URL."""
    argv = ["--connect", "udpin:127.0.0.1:0", "--speedup", "10", "--param", "SIM_MAX_SPD=10"]
    proc = SitlProcess(argv).start()
    try:
        yield proc.gcs_url
    finally:
        proc.stop()


@pytest.fixture(scope="module")
def flown(vehicle, tmp_path_factory):
    """``dcs-gcs fly DIR/plan.json --mode offboard --json`` once: (dir, report)."""
    folder = tmp_path_factory.mktemp("flight")
    make_plan(points=SHORT, spacing=10.0).save(folder / "plan.json")
    code = main(
        ["fly", str(folder / "plan.json"), "--connect", vehicle, "--mode", "offboard", "--yes"]
    )
    assert code == 0
    return folder


def test_fly_records_and_reports(flown, vehicle, capsys):
    log = flown / "flight.tlog"  # the default log next to the plan
    assert log.stat().st_size > 10_000 and sidecar_path(log).is_file()
    code, out, err = run(
        capsys, "fly", flown, "--connect", vehicle, "--log", flown / "m.tlog", "--json", "-y",
        "--off-schedule", "go",  # the vehicle's flow clock runs since the first flight
    )  # fmt: skip
    assert code == 0, err
    assert "off schedule" in err
    report = json.loads(out)
    assert report["mode"] == "mission" and report["upload"]["verified"]
    assert report["fence"]["verified"] and report["fence"]["items"] == 4  # the domain
    assert "; replace the vehicle's geofence (fence: 1 inclusion" in err  # what --yes skipped
    assert report["reached"] == report["items"] and report["samples"] > 100
    assert report["log"] == str(flown / "m.tlog")


def test_reconstruct_from_the_log(flown, capsys):
    code, out, _ = run(
        capsys,
        "reconstruct",
        flown / "flight.tlog",
        "--plan",
        flown,
        "-o",
        flown / "figs",
        "--json",
    )
    assert code == 0
    r = json.loads(out)
    assert {"samples", "error", "floor", "seconds"} <= set(r)
    # a short path in one corner sees little of the field: as well as the planned path does
    assert r["samples"] > 100 and 0 < r["floor"] <= r["error"] < 1.5 * r["planned"]["error"]
    assert r["offset"]["max"] < 10.0 and r["time_origin"] == 0.0
    # the flown error next to what the estimate predicts of itself (for the 1 % noise it
    # assumes: this SITL's sensor adds none, so no more than that), and the sampled window
    assert r["floor"] <= r["predicted"] and r["error"] <= 1.5 * r["predicted"]
    assert r["window"]["span"][0] < r["window"]["span"][1] and isinstance(r["warnings"], list)
    for name in ("reconstruction.png", "error.png", "comparison.png"):
        assert (flown / "figs" / name).read_bytes()[:4] == b"\x89PNG"


def test_reconstruct_replaces_no_figure_of_the_plan(flown, capsys):
    """Without ``-o`` the figures go to LOG-reconstruction beside the log (the plan's
    folder holds the plan's own reconstruction.png), and the output says where."""
    (flown / "reconstruction.png").write_bytes(b"the plan's figure")
    code, text, _ = run(capsys, "reconstruct", flown / "flight.tlog", "--plan", flown)
    assert code == 0 and "flown: error" in text and "sampled window" in text
    assert (flown / "reconstruction.png").read_bytes() == b"the plan's figure"
    folder = flown / "flight-reconstruction"
    for name in ("reconstruction.png", "error.png", "comparison.png"):
        assert (folder / name).read_bytes()[:4] == b"\x89PNG"
        assert f"wrote {folder / name}" in text


def test_upload_via_mavsdk(flown, vehicle, capsys):
    code, out, _ = run(capsys, "upload", flown, "--connect", vehicle, "--via", "mavsdk", "--json")
    assert code == 0
    report = json.loads(out)
    assert report["via"] == "mavsdk" and report["verified"] and report["items"] > 5


@pytest.fixture
def silent_url():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:  # nobody answers here
        sock.bind(("127.0.0.1", 0))
        yield f"udpout:127.0.0.1:{sock.getsockname()[1]}"


@pytest.mark.parametrize(
    ("extra", "code", "message"),
    [
        (("--timeout", "0.3"), 3, "no heartbeat from system 1 component 1 within 0.3 s"),
        (("--via", "mavsdk", "--signing-key", "ab" * 32), 3, "MAVSDK 4 has no MAVLink 2 signing"),
        (("--signing-key", "xyz"), 2, "argument --signing-key: signing key must be 64 hex"),
        (("--log", "/nonexistent/dir/f.tlog"), 2, "does not exist"),
        (("--connect", "udp-in:1"), 2, "argument --connect: 'udp-in:1' is not a connection URL"),
    ],
)
def test_fly_errors_are_one_line(capsys, tmp_path, silent_url, extra, code, message):
    make_plan(points=SHORT, spacing=10.0).save(tmp_path / "plan.json")
    got, _, err = run(capsys, "fly", tmp_path, "--connect", silent_url, "--yes", *extra)
    assert got == code
    assert err.startswith("dcs-gcs fly: error: ") and message in err and err.count("\n") == 1


def test_fly_without_a_terminal_and_without_yes_refuses_at_once(capsys, tmp_path, silent_url):
    make_plan(points=SHORT, spacing=10.0).save(tmp_path / "plan.json")
    got, out, err = run(capsys, "fly", tmp_path, "--connect", silent_url)  # stdin: not a tty
    assert got == 2 and out == "" and err.count("\n") == 1
    assert "fly arms and moves the vehicle: run it on a terminal to confirm, or pass --yes" in err
    assert not (tmp_path / "flight.tlog").exists()  # refused before the link was opened


def test_mission_confirm_false_in_the_spec_is_a_yes(capsys, tmp_path, silent_url):
    plan = make_plan(points=SHORT, spacing=10.0)
    plan.spec.mission.confirm = False
    plan.save(tmp_path / "plan.json")
    got, _, err = run(capsys, "fly", tmp_path, "--connect", silent_url, "--timeout", "0.3")
    assert got == 3 and "no heartbeat" in err  # got as far as the link


CONFIRM_ON_A_TERMINAL = r"""
import os, pty, select, signal, sys, time
from dcs_gcs.cli import main
argv = sys.argv[1:]
pid, fd = pty.fork()
if pid == 0:
    sys.exit(main(argv))
out, answered, deadline = b"", False, time.monotonic() + 90
while time.monotonic() < deadline:  # read until the child ends, answering "n" once
    if not select.select([fd], [], [], 1.0)[0]:
        continue
    try:
        chunk = os.read(fd, 4096)
    except OSError:
        break
    if not chunk:
        break
    out += chunk
    if not answered and b"[y/N]" in out:
        os.write(fd, b"n\n")
        answered = True
else:
    os.kill(pid, signal.SIGKILL)  # it waits for something else: show what it printed
_, status = os.waitpid(pid, 0)
sys.stdout.write(out.decode(errors="replace"))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def test_fly_on_a_terminal_asks_and_a_no_sends_nothing(vehicle, tmp_path):
    make_plan(points=SHORT, spacing=10.0).save(tmp_path / "plan.json")
    argv = ["fly", str(tmp_path), "--connect", vehicle, "--log", str(tmp_path / "no.tlog")]
    argv += ["--off-schedule", "go"]  # the module's vehicle may have run its flow clock already
    proc = subprocess.run(
        [sys.executable, "-c", CONFIRM_ON_A_TERMINAL, *argv],
        capture_output=True,
        text=True,
        timeout=120,  # the script's own bound (90 s) shows what the child printed
    )
    assert proc.returncode == 130, proc.stdout + proc.stderr
    screen = proc.stdout
    assert "PX4 boat 1:1 at " in screen and "upload 12 mission items and run" in screen
    assert "replace the vehicle's geofence" in screen and "Go ahead? [y/N]" in screen
    assert "not confirmed: nothing was uploaded or commanded" in screen
    from dcs_gcs.link.connection import mavlink
    from dcs_gcs.link.tlog import read_tlog

    sent = [m for _, m in read_tlog(tmp_path / "no.tlog") if m.get_srcSystem() != 1]
    assert "MISSION_COUNT" not in {m.get_type() for m in sent}
    commands = {m.command for m in sent if m.get_type() == "COMMAND_LONG"}
    assert commands <= {mavlink.MAV_CMD_REQUEST_MESSAGE}  # reading the flow clock only


def test_reconstruct_errors_are_one_line(capsys, tmp_path, flown):
    code, _, err = run(capsys, "reconstruct", tmp_path / "none.tlog", "--plan", flown)
    assert code == 2 and "no such log file" in err and err.count("\n") == 1
    code, _, err = run(
        capsys, "reconstruct", flown / "flight.tlog", "--plan", flown, "--time-origin", "noon"
    )
    assert code == 2 and "--time-origin 'noon'" in err
    (tmp_path / "empty.tlog").write_bytes(b"")
    code, _, err = run(capsys, "reconstruct", tmp_path / "empty.tlog", "--plan", flown)
    assert code == 2 and "no flow samples" in err
    assert not (tmp_path / "empty-reconstruction").exists()  # no empty folder left


# ------------------------------------------------------------------ interrupt handling
HANGING_CLEANUP = """
import sys, threading, time
from pathlib import Path
from dcs_gcs.cli.flight_cmds import interrupt_handling

marker, grace = Path(sys.argv[1]), float(sys.argv[2])
stuck = threading.Lock()
stuck.acquire()
with interrupt_handling(force=lambda: marker.write_text("forced"), grace=grace):
    try:  # ready only inside the try: a signal right after the line is caught too
        print("ready", flush=True)
        time.sleep(60)
    except KeyboardInterrupt:
        print("cleaning up", flush=True)
        stuck.acquire()  # a clean-up that never ends
"""


@pytest.mark.parametrize("signals", [1, 2])
def test_a_hanging_cleanup_is_cut_short(tmp_path, signals):
    marker = tmp_path / "forced"
    grace = 1.0 if signals == 1 else 60.0  # two signals: no waiting for the grace period
    proc = subprocess.Popen(
        [sys.executable, "-c", HANGING_CLEANUP, str(marker), str(grace)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        line = proc.stdout.readline().strip()
        assert line == "cleaning up", proc.stderr.read()
        if signals == 2:
            proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 130 and marker.read_text() == "forced"
    assert "the clean-up did not finish: ending now" in proc.stderr.read()
