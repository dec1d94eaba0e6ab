"""Test-session settings shared by every test directory."""

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property-based tests: no per-example deadline (timing on a shared 2-core machine is noise),
# 100 examples each unless a test says otherwise.
settings.register_profile("dcs", deadline=None, max_examples=100)
settings.load_profile("dcs")

# Multi-threaded BLAS on a 2-core CI machine shared with SITL child processes slows small
# LAPACK calls 10-100x; one thread per process is faster here. Set before numpy is imported
# (and inherited by every child process the tests start).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture
def pid_alive():
    """``pid_alive(pid)``: whether a process of that id still exists (to check that what the
    code under test started, it also stopped)."""
    return _pid_alive


def _processes(*, group: int | None = None, parent: int | None = None) -> list[int]:
    """Live (not zombie) processes of process group ``group`` or children of ``parent``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            state, ppid, pgid = (entry / "stat").read_text().rsplit(")", 1)[1].split()[:3]
        except (OSError, ValueError):
            continue
        if state != "Z" and (int(pgid) == group or int(ppid) == parent):
            found.append(int(entry.name))
    return found


@pytest.fixture
def processes():
    """``processes(group=PGID)`` or ``processes(parent=PID)``: the live processes of a
    process group or the children of a process (Linux /proc)."""
    return _processes


@pytest.fixture(scope="session")
def gyre_reference():
    """The planner's reference of a coarse double gyre (dt = 0.1, 20 POD modes, the harmonic
    model of its period, 1 % noise), built once for the planning tests."""
    from dcs_gcs.analysis import Reference
    from dcs_gcs.flow import DoubleGyre, sample
    from dcs_gcs.pod import POD
    from dcs_gcs.reconstruct import HarmonicModel

    flow = DoubleGyre(dt=0.1)
    snaps = sample(flow)
    pod = POD(20).fit(snaps)
    model = HarmonicModel().fit(pod, snaps, period=flow.period)
    return Reference(flow, snaps, pod, model, 0.01 * model.velocity_rms_)
