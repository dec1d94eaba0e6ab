"""Reconstruction figures: they are written as PNG and show the data they claim to."""

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import KalmanReconstructor, reconstruct_batch
from dcs_gcs.viz.reconstruction import comparison_figure, error_figure, reconstruction_figure

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def setup():
    flow = DoubleGyre(nx=30, ny=15, dt=0.1)
    snaps = sample(flow)
    model = HarmonicModel().fit(POD(8).fit(snaps), snaps, period=flow.period)
    t = np.arange(0.0, 6.0, 0.05)
    x, y = 0.1 + 0.3 * t, 0.5 + 0.3 * np.sin(t)
    sigma = 0.01 * model.velocity_rms_
    rng = np.random.default_rng(0)
    u, v = flow.velocity(x, y, t)
    u, v = u + sigma * rng.standard_normal(t.size), v + sigma * rng.standard_normal(t.size)
    est = reconstruct_batch(model, t, x, y, u, v, sigma=sigma)
    return flow, snaps, model, (t, x, y), est, sigma


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > 10_000


def test_reconstruction_figure(setup, tmp_path):
    _, snaps, _, track, est, _ = setup
    out = tmp_path / "reconstruction.png"
    fig = reconstruction_figure(snaps, est, time=2.52, track=track, path=out)
    assert _is_png(out)
    images = [ax.images[0].get_array() for ax in fig.axes if ax.images]
    ref, rec, diff = images
    k = int(np.argmin(np.abs(snaps.t - 2.52)))
    assert np.allclose(ref, snaps.u[k])  # the snapshot nearest the requested time
    assert np.allclose(rec, est.grids(snaps.t[k])[0][0])
    assert np.allclose(diff, ref - rec)
    with pytest.raises(ValueError, match="component"):
        reconstruction_figure(snaps, est, 1.0, component="w")


def test_error_figure_shows_error_and_floor(setup, tmp_path):
    flow, snaps, model, (t, x, y), est, sigma = setup
    kalman = KalmanReconstructor(model, sigma).update(t, x, y, *flow.velocity(x, y, t))
    reports = {"batch": est.report(snaps), "kalman": kalman.estimate.report(snaps)}
    out = tmp_path / "error.png"
    fig = error_figure(reports, path=out)
    assert _is_png(out)
    lines = fig.axes[0].get_lines()
    assert np.allclose(lines[0].get_ydata(), reports["batch"].error_over_time)
    assert np.allclose(lines[1].get_ydata(), reports["batch"].floor_over_time)
    assert any("floor" in (ln.get_label() or "") for ln in lines)


def test_comparison_figure(setup, tmp_path):
    flow, snaps, model, (t, x, y), est, sigma = setup
    xf, yf = x + 0.02 * np.sin(3 * t), y + 0.02
    uf, vf = flow.velocity(xf, yf, t)
    flown = reconstruct_batch(model, t, xf, yf, uf, vf, sigma=sigma)
    rep_p, rep_f = est.report(snaps), flown.report(snaps)
    offset = (t, 100 * np.hypot(0.02 * np.sin(3 * t), 0.02))  # metres, as the caller has it
    out = tmp_path / "comparison.png"
    fig = comparison_figure(
        snaps, (est, rep_p, (t, x, y)), (flown, rep_f, (t, xf, yf)), 1.0, offset=offset, path=out
    )
    assert _is_png(out)
    offset_line = fig.axes[3].get_lines()[0]  # second row, first panel
    assert np.allclose(offset_line.get_ydata(), offset[1])
    assert fig.axes[3].get_ylabel() == "offset from plan (m)"
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert f"{rep_f.error:.3g}" in titles and f"{rep_p.error:.3g}" in titles
