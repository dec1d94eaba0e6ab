"""Algorithm 1 in a spawned child: the same plan, progress in the caller, cancel, errors."""

import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from dcs_gcs.errors import Cancelled, DcsError
from dcs_gcs.planner import plan_mission
from dcs_gcs.planner_process import plan_in_process
from dcs_gcs.spec import MissionSpec


def small_spec() -> MissionSpec:
    spec = MissionSpec()
    spec.planner.m = 2
    spec.planner.c2 = 2
    spec.planner.candidates = 1
    spec.trajectory.nodes = 4
    return spec


def test_the_same_plan_as_in_process_with_progress_in_the_caller():
    calls = []
    caller = threading.get_ident()
    plan = plan_in_process(
        small_spec(), progress=lambda *a: calls.append((threading.get_ident(), *a))
    )
    here = plan_mission(small_spec())
    assert plan.order == here.order
    np.testing.assert_allclose(plan.waypoints, here.waypoints)
    assert plan.costs["J"] == pytest.approx(here.costs["J"], rel=1e-6)
    assert {c[0] for c in calls} == {caller}
    assert calls[-1][1] == calls[-1][2] and calls[0][1] == 0  # from 0 to the total
    assert not multiprocessing.active_children()


def test_cancel_ends_the_child_at_once():
    cancel = threading.Event()
    seen = []

    def progress(done, total, label):
        seen.append(label)
        cancel.set()  # at the first step

    started = time.monotonic()
    with pytest.raises(Cancelled, match="cancelled by the operator"):
        plan_in_process(small_spec(), progress=progress, cancel=cancel)
    assert seen and time.monotonic() - started < 30
    assert not multiprocessing.active_children()


def test_the_planners_errors_come_back_as_they_are():
    spec = small_spec()
    spec.trajectory.start = [-0.5, 0.2]
    with pytest.raises(DcsError) as here:
        plan_mission(spec)
    assert "trajectory.start (-0.5, 0.2) is outside" in str(here.value)
    with pytest.raises(type(here.value)) as there:
        plan_in_process(spec)
    assert type(there.value) is type(here.value) and str(there.value) == str(here.value)
    assert not multiprocessing.active_children()


PARENT = """
import multiprocessing, sys
from dcs_gcs.planner_process import plan_in_process
from dcs_gcs.spec import MissionSpec

shown = []

def progress(done, total, label):
    if label.startswith("search") and not shown:
        shown.append(1)
        print("child", multiprocessing.active_children()[0].pid, flush=True)

spec = MissionSpec()
spec.planner.c2 = 60  # minutes of planning: it must end because its caller is gone
plan_in_process(spec, progress=progress)
print("finished", flush=True)
"""


def test_a_planner_whose_caller_is_killed_stops(pid_alive):
    """The TUI killed (SIGKILL: no clean-up runs) must not leave its planner running."""
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    child = None
    try:
        line = parent.stdout.readline()  # the child is solving an ordering now
        assert line.startswith("child "), line
        child = int(line.split()[1])
        parent.kill()
        parent.wait(timeout=30)
        deadline = time.monotonic() + 30
        while pid_alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not pid_alive(child)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if child is not None and pid_alive(child):
            os.kill(child, signal.SIGKILL)
