"""The ``dcs`` module's worker calls without MAVProxy: a reconstruction that fails writes
nothing, not even its output folder."""

from __future__ import annotations

import numpy as np
import pytest

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import DoubleGyre, FlowSamples, Track, save_npz
from dcs_gcs.mavproxy import work
from dcs_gcs.spec import MissionSpec


def test_a_failed_reconstruction_leaves_no_folder(tmp_path):
    flow = tmp_path / "small.npz"  # a finite record (no period): t in [0, 10]
    save_npz(flow, DoubleGyre(nx=20, ny=10, t_end=10.0, dt=0.1))
    arrays = dict(np.load(flow))
    arrays.pop("period", None)
    np.savez(flow, **arrays)
    spec = MissionSpec()
    spec.flow.source = str(flow)
    t = np.linspace(30.0, 31.0, 20)  # all after the record's end: all left out
    xy = np.full(t.size, 0.5)
    samples = FlowSamples(t, xy, xy, np.zeros(t.size), np.zeros(t.size))
    out = tmp_path / "new" / "recon"
    with pytest.raises(DcsError, match="no samples left to reconstruct from"):
        work.reconstruct(spec, samples, Track(t, xy, xy), out, {}, window=(0.0, 10.0))
    assert not (tmp_path / "new").exists()
