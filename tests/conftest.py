"""Test-session settings shared by every test directory."""

import os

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
