"""Test-session settings shared by every test directory."""

import os

import pytest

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
