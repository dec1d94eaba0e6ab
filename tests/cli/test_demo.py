"""``dcs-gcs demo``, the README's main command, as an operator runs it: the whole loop ends
with a reconstruction error within 2x of what the estimate predicts of itself, and the SITL
child process is stopped on every way out (the end, SIGTERM, Ctrl-C)."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.spec import MissionSpec

PID = re.compile(r"dcs-sitl started \(pid (\d+),")
KEY = "3c" * 32


def console_script() -> str:
    found = shutil.which("dcs-gcs", path=str(Path(sys.executable).parent))
    assert found, "the dcs-gcs console script is not installed next to this Python"
    return found


@pytest.mark.timeout(420)  # the default plan (m = 5, 10 orderings): about 45 s of CPU
def test_demo(tmp_path, pid_alive):
    out = tmp_path / "demo-out"
    proc = subprocess.run(
        [console_script(), "demo", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=400,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    m = re.search(
        r"reconstruction error ([\d.e+-]+) \(the estimate predicted ([\d.e+-]+)\), "
        r"model floor ([\d.e+-]+) \(([\d.]+)x\)",
        text,
    )
    assert m, text
    error, predicted, floor = (float(m.group(k)) for k in (1, 2, 3))
    assert 0 < floor <= error < 2 * predicted  # the estimate's account of itself holds
    assert re.search(r"^plan: 5 waypoints in visiting order", text, re.M)
    assert re.search(r"costs D [\d.]+\s+E [\d.e+-]+\s+F [\d.]+", text)
    assert re.search(r"upload via pymavlink: \d+ items in \d+ ms, \d+ retries, verified", text)
    m = re.search(r"flight \(mission, SITL x([\d.]+) of x20 asked\): [\d.]+ s of vehicle", text)
    assert m, text  # the speed-up the flight measured, beside the one asked for
    achieved = float(m.group(1))
    assert 0 < achieved <= 20 * 1.2
    slow = "warning: the SITL ran at x" in text  # said when it fell short
    assert slow or achieved > 0.79 * 20
    assert not slow or achieved < 0.81 * 20
    assert "warning: warning:" not in text
    for name in ("plan.json", "flight.tlog", "reconstruction.png", "error.png", "comparison.png"):
        assert (out / name).stat().st_size > 0
    assert re.search(r"\[1/4\] planning .*\[2/4\] dcs-sitl started .*\[4/4\]", proc.stderr, re.S)
    pid = int(PID.search(proc.stderr).group(1))
    assert not pid_alive(pid)  # stopped by the demo (an orphan would still be running)


def test_the_speed_up_achieved_beside_the_one_asked():
    from dcs_gcs.cli.flight_cmds import speedup_lines

    assert speedup_lines(19.87, 20.0) == ("x19.9 of x20 asked", [])
    text, slow = speedup_lines(6.2, 20.0)
    assert text == "x6.2 of x20 asked" and len(slow) == 1
    assert slow[0].startswith("warning: the SITL ran at x6.2, below the x20 asked")
    assert speedup_lines(None, 20.0) == ("x20 asked, achieved not measured", [])


def quick_plan(path: Path) -> Path:
    """A saved plan: one straight leg across the gyres (no planning needed)."""
    t = np.linspace(0.0, 6.0, 13)
    xy = np.column_stack([0.1 + 0.3 * t, 0.1 + 0.12 * t])
    vel = np.tile([0.3, 0.12], (t.size, 1))
    plan = Plan(MissionSpec(), xy[[6]], [0], [0], Trajectory(t, xy, vel, [0, 6, 12]), {"D": 6.0})
    plan.save(path / "plan.json")
    return path / "plan.json"


def test_demo_json_offboard_signed(tmp_path, pid_alive):
    argv = ["demo", "--plan", quick_plan(tmp_path), "-o", tmp_path / "o", "--mode", "offboard"]
    proc = subprocess.run(
        [console_script(), *map(str, argv), "--signing-key", KEY, "--json"],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    flight, rec = summary["flight"], summary["reconstruction"]
    assert (flight["mode"], flight["offboard"]["states"][-1]) == ("offboard", "Done")
    assert rec["error"] < 3 * rec["floor"] and rec["samples"] > 100
    assert summary["sitl"]["signed"] and not pid_alive(summary["sitl"]["pid"])
    sitl = summary["sitl"]
    assert sitl["speedup"] == 20 and sitl["speedup_achieved"] == flight["speedup"] > 0
    records = [m for _, m in read_tlog(tmp_path / "o" / "flight.tlog")]
    assert len(records) > 1000 and all(m.get_msgbuf()[2] & 1 for m in records)  # both ways


def test_a_failed_demo_leaves_no_empty_folder(tmp_path):
    out = tmp_path / "new" / "demo-out"
    argv = ["demo", "--plan", tmp_path / "missing.json", "-o", out]
    proc = subprocess.run(
        [console_script(), *map(str, argv)], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 2 and "missing.json" in proc.stderr
    assert not (tmp_path / "new").exists()


def test_demo_refuses_signing_via_mavsdk(tmp_path):
    argv = ["demo", "--plan", quick_plan(tmp_path), "--via", "mavsdk", "--signing-key", KEY]
    proc = subprocess.run(
        [console_script(), *map(str, argv)], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 3 and "MAVSDK 4 has no MAVLink 2 signing" in proc.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_demo_stops_the_sitl_when_interrupted(tmp_path, sig, pid_alive):
    argv = ["demo", "--plan", quick_plan(tmp_path), "-o", tmp_path / "o", "--speedup", "1"]
    proc = subprocess.Popen(
        [console_script(), *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    pid = None
    try:
        deadline = time.monotonic() + 30
        while pid is None and time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            m = PID.search(line)
            pid = int(m.group(1)) if m else None
        assert pid is not None and pid_alive(pid)
        time.sleep(0.5)  # flying now
        proc.send_signal(sig)
        code = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if pid is not None and pid_alive(pid):
            os.kill(pid, signal.SIGKILL)
            pytest.fail(f"the demo left dcs-sitl (pid {pid}) running")
    err = proc.stderr.read()
    assert code == 130, err
    assert "interrupted" in err or "the clean-up did not finish" in err, err
    if "the clean-up did not finish" in err:  # the contract held, by the last resort
        warnings.warn(f"the demo's clean-up after signal {sig} hung: {err}", stacklevel=1)
