"""Shared flows for the sensing tests: the paper's double gyre (once per session) and a
small quasi-periodic multi-gyre."""

import pytest

from dcs_gcs.flow import DoubleGyre, MultiGyre, sample
from dcs_gcs.pod import POD


@pytest.fixture(scope="session")
def gyre():
    """The default double gyre (50 x 25, 2001 snapshots) and its POD."""
    snaps = sample(DoubleGyre())
    return snaps, POD(40).fit(snaps.matrix())


@pytest.fixture(scope="session")
def small_gyre():
    """A coarse double gyre (20 x 10 cells, 201 snapshots) for quick properties."""
    snaps = sample(DoubleGyre(nx=20, ny=10, dt=0.1))
    return snaps, POD(40).fit(snaps.matrix())


@pytest.fixture(scope="session")
def multi():
    """The multi-gyre on a 30 x 15 grid, 201 snapshots over t in [0, 40]."""
    snaps = sample(MultiGyre(nx=30, ny=15, dt=0.2))
    return snaps, POD(60).fit(snaps.matrix())
