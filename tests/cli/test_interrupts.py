"""Ctrl-C and SIGTERM end ``plan``, ``sweep`` and ``demo``'s planning in the middle of an
IPOPT solve (CasADi swallows KeyboardInterrupt there): exit 130, nothing written, every
child process stopped. Each test waits for a progress line that says an ordering is being
solved, then signals; each command runs in its own session so that its whole process group
can be signalled like a terminal's Ctrl-C and checked for leftovers."""

from __future__ import annotations

import os
import re
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dcs_gcs.flow import DoubleGyre, save_npz

RUN = "import sys; from dcs_gcs.cli import main; sys.exit(main())"


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    """A quick mission: m = 3, two shuffles, the double gyre every 0.1 as a file."""
    where = tmp_path_factory.mktemp("small")
    spec = where / "small.toml"
    flow = where / "gyre.npz"  # absolute: demo reads the source as it is
    save_npz(flow, DoubleGyre(dt=0.1))
    spec.write_text(
        f'[flow]\nsource = "{flow}"\n[planner]\nm = 3\nc2 = 2\n[trajectory]\nnodes = 8\n'
    )
    return spec


def start(*argv) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", RUN, *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for_line(proc: subprocess.Popen, pattern: str, timeout: float = 120) -> list[str]:
    """stderr lines up to the first matching ``pattern`` (fails at EOF or the timeout)."""
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stderr, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if not sel.select(timeout=deadline - time.monotonic()):
                break
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            if re.search(pattern, line):
                return seen
    pytest.fail(f"no line matching {pattern!r} on stderr; got {''.join(seen)!r}")


def finish(proc: subprocess.Popen, sig: signal.Signals, whole_group: bool, processes):
    """Signal the command (Ctrl-C reaches a terminal's whole group), wait for its exit and
    for its group to empty; the exit code and the rest of stderr."""

    def group(pgid: int) -> list[int]:
        return processes(group=pgid)

    try:
        if whole_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        code = proc.wait(timeout=60)
        deadline = time.monotonic() + 30
        while group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = group(proc.pid)
    finally:
        if proc.poll() is None or group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert not left, f"processes left running: {left}"
    return code, proc.stderr.read()


@pytest.mark.parametrize(("sig", "whole_group"), [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_plan_ends_in_the_middle_of_a_solve(tmp_path, small, sig, whole_group, processes):
    proc = start("plan", small, "-o", tmp_path / "out", "--no-figures")
    wait_for_line(proc, r"\] search 2/")  # the NLP is built; IPOPT is solving ordering 2
    code, err = finish(proc, sig, whole_group, processes)
    assert code == 130, err
    assert err.strip().endswith("dcs-gcs plan: interrupted")
    assert "done" not in err and "Traceback" not in err and "KeyboardInterrupt" not in err
    assert not (tmp_path / "out" / "plan.json").exists()


@pytest.mark.parametrize(("sig", "whole_group"), [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_sweep_ends_and_stops_its_workers(tmp_path, small, sig, whole_group, processes):
    proc = start(
        "sweep", small, "--m-min", 1, "--m-max", 1, "--sets", 4, "--shuffles", 2,
        "--jobs", 2, "-o", tmp_path / "sweep",
    )  # fmt: skip
    wait_for_line(proc, r"^\[1/4\]")  # one task done, the workers are solving the next
    assert len(processes(group=proc.pid)) >= 3  # the command and its two workers
    code, err = finish(proc, sig, whole_group, processes)
    assert code == 130, err
    assert err.strip().endswith("dcs-gcs sweep: interrupted")
    assert "Traceback" not in err and not (tmp_path / "sweep" / "sweep.csv").exists()


def test_demo_ends_while_planning(tmp_path, small, processes):
    proc = start("demo", "--spec", small, "-o", tmp_path / "demo")
    seen = wait_for_line(proc, r"\] search 2/")
    code, err = finish(proc, signal.SIGINT, True, processes)
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert "dcs-sitl started" not in "".join(seen) + err  # it never got to the vehicle
