"""Test-session settings shared by every test directory."""

import os

# Multi-threaded BLAS on a 2-core CI machine shared with SITL child processes slows small
# LAPACK calls 10-100x; one thread per process is faster here. Set before numpy is imported
# (and inherited by every child process the tests start).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
