"""Reconstruction figures: written as PNG, showing the data they claim to in the units they
say, with every panel lettered and legends off the curves."""

from dataclasses import replace

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, Track, sample
from dcs_gcs.plan import track_offset
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import KalmanReconstructor, reconstruct_batch
from dcs_gcs.viz.axes import LAND_LABEL, Units
from dcs_gcs.viz.reconstruction import comparison_figure, error_figure, reconstruction_figure
from tests.viz.figures import legend_texts, maps, window_extent

PNG = b"\x89PNG\r\n\x1a\n"


def _estimate(flow, snaps, modes=8, period=None):
    model = HarmonicModel().fit(POD(modes).fit(snaps), snaps, period=period or flow.period)
    t = np.arange(0.0, 6.0, 0.05)
    x, y = 0.1 + 0.3 * t, 0.5 + 0.3 * np.sin(t)
    sigma = 0.01 * model.velocity_rms_
    rng = np.random.default_rng(0)
    u, v = flow.velocity(x, y, t)
    u, v = u + sigma * rng.standard_normal(t.size), v + sigma * rng.standard_normal(t.size)
    return model, (t, x, y), reconstruct_batch(model, t, x, y, u, v, sigma=sigma), sigma


@pytest.fixture(scope="module")
def setup():
    flow = DoubleGyre(nx=30, ny=15, dt=0.1)
    snaps = sample(flow)
    model, track, est, sigma = _estimate(flow, snaps)
    return flow, snaps, model, track, est, sigma


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > 10_000


def _colorbar_labels(fig):
    return [ax.get_ylabel() for ax in fig.axes if ax.get_label() == "<colorbar>"]


def test_reconstruction_figure(setup, plan):
    _, snaps, _, track, est, _ = setup
    report = est.report(snaps)
    fig = reconstruction_figure(snaps, est, time=2.52, track=track, plan=plan)  # PNG: below
    panels = maps(fig)
    assert [ax.get_title()[:3] for ax in panels] == ["(a)", "(b)", "(c)", "(d)", "(e)"]
    ref, rec, diff, worst = (ax.images[0].get_array() for ax in panels[:4])
    k = int(np.argmin(np.abs(snaps.t - 2.52)))
    # the plan's frame: 100 m per domain unit and 10 s per flow-time unit make 10 m/s per unit
    assert np.allclose(ref, 10.0 * snaps.u[k])  # the snapshot nearest the requested time
    assert np.allclose(rec, 10.0 * est.grids(snaps.t[k])[0][0])
    assert np.allclose(diff, ref - rec)
    kw = int(np.argmax(report.error_over_time))  # the worst time, shown beside
    assert np.allclose(worst, 10.0 * (snaps.u[kw] - est.grids(snaps.t[kw])[0][0]))
    assert f"{report.error_over_time[kw]:.3g}" in panels[3].get_title()
    assert _colorbar_labels(fig) == ["u (m/s)", "u difference (m/s)", "u difference (m/s)"]
    assert all(ax.get_xlabel() == "x (domain units, 1 = 100 m)" for ax in panels[:4])
    dot = next(ln for ln in panels[0].lines if ln.get_label() == "vehicle at the map's time")
    i = np.flatnonzero(track[0] <= snaps.t[k])[-1]
    np.testing.assert_allclose(dot.get_xydata()[0], [track[1][i], track[2][i]])
    errors = panels[4]  # the error over time, both times marked
    np.testing.assert_allclose(errors.lines[0].get_ydata(), report.error_over_time)
    marks = [
        ln.get_xdata()[0] for ln in errors.lines if ln.get_label().startswith(("time", "largest"))
    ]
    assert marks == pytest.approx([snaps.t[k], snaps.t[kw]])
    assert errors.get_xlabel() == "flow time (flow-time units)"
    legend = window_extent(errors.get_legend(), fig)
    assert legend.x0 >= errors.get_window_extent().x1  # beside the curves, not on them
    texts = legend_texts(fig)
    for label in (
        "sample track",
        "vehicle at the map's time",
        "planned waypoints",
        "start",
        "goal",
    ):
        assert label in texts
    assert f"{report.error:.3g}" in fig.subfigs[0].get_suptitle()
    with pytest.raises(ValueError, match="component"):
        reconstruction_figure(snaps, est, 1.0, component="w")


def test_reconstruction_figure_without_a_frame_says_domain_units(setup, tmp_path):
    _, snaps, _, track, est, _ = setup
    out = tmp_path / "reconstruction.png"
    fig = reconstruction_figure(snaps, est, 1.0, track=track, component="v", path=out)
    assert _is_png(out)
    k = int(np.argmin(np.abs(snaps.t - 1.0)))
    assert np.allclose(maps(fig)[0].images[0].get_array(), snaps.v[k])  # not converted
    assert _colorbar_labels(fig)[0] == "v (domain units)"
    assert maps(fig)[0].get_xlabel() == "x (domain units)"  # no length without a frame


def test_reconstruction_figure_greys_the_land(land_flow):
    snaps = sample(land_flow)
    _, track, est, _ = _estimate(land_flow, snaps, modes=3, period=10.0)
    fig = reconstruction_figure(snaps, est, 1.0, track=track)
    for ax in maps(fig)[:4]:
        assert [c for c in ax.collections if c.get_label() == LAND_LABEL]


def test_error_figure_one_floor_labelled_shadings_explained(setup, tmp_path):
    flow, snaps, model, (t, x, y), est, sigma = setup
    kalman = KalmanReconstructor(model, sigma).update(t, x, y, *flow.velocity(x, y, t))
    reports = {"batch": est.report(snaps), "kalman": kalman.estimate.report(snaps)}
    out = tmp_path / "error.png"
    fig = error_figure(reports, path=out, units=Units(100.0, 10.0))
    assert _is_png(out)
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert np.allclose(lines[0].get_ydata(), reports["batch"].error_over_time)
    floors = [ln for ln in lines if ln.get_linestyle() == "--"]
    assert len(floors) == 1  # the same model's floor, drawn once
    assert np.allclose(floors[0].get_ydata(), reports["batch"].floor_over_time)
    texts = legend_texts(fig)
    assert sum("sampled, t = 0 to 5.95" in text for text in texts) == 2  # both shadings
    assert ax.get_xlabel() == "flow time (flow-time units)"
    assert [a.get_xlabel() for a in ax.child_axes] == ["flow time (s)"]
    legend, area = window_extent(ax.get_legend(), fig), ax.get_window_extent()
    assert legend.x0 >= area.x1  # beside the axes: it covers no curve


def test_error_figure_draws_each_floor_when_they_differ(setup):
    _, snaps, _, _, est, _ = setup
    rep = est.report(snaps)
    other = replace(rep, floor=2 * rep.floor, floor_over_time=2 * rep.floor_over_time)
    fig = error_figure({"one": rep, "other": other})
    floors = [ln.get_label() for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "--"]
    assert floors == [
        f"one: model floor {rep.floor:.3g}",
        f"other: model floor {2 * rep.floor:.3g}",
    ]


def test_comparison_figure(setup, plan, tmp_path):
    flow, snaps, model, (t, x, y), est, sigma = setup
    # the flown track 0.02 domain units north of the plan's path: 2 m in the plan's frame
    times, pos, _ = plan.trajectory.sample(0.05)
    xf, yf = pos[:, 0], pos[:, 1] + 0.02
    uf, vf = flow.velocity(xf, yf, times)
    flown = reconstruct_batch(model, times, xf, yf, uf, vf, sigma=sigma)
    rep_p, rep_f = est.report(snaps), flown.report(snaps)
    offset = track_offset(plan, Track(times, xf, yf))
    out = tmp_path / "comparison.png"
    fig = comparison_figure(
        snaps,
        (est, rep_p, (t, x, y)),
        (flown, rep_f, (times, xf, yf)),
        1.0,
        offset=offset,
        path=out,
        plan=plan,
    )
    assert _is_png(out)
    panels = maps(fig)
    assert sorted(ax.get_title()[:3] for ax in panels) == [f"({c})" for c in "abcdef"]
    for ax in panels:  # every panel says what its axes are, with units
        assert "(" in ax.get_xlabel() and "(" in ax.get_ylabel(), ax.get_title()
    (d,) = [ax for ax in panels if ax.get_title().startswith("(d)")]
    np.testing.assert_allclose(d.get_lines()[0].get_ydata(), 2.0, rtol=1e-6)  # metres
    assert d.get_ylabel() == "offset from plan (m)"
    assert "mean 2.00 m, max 2.00 m" in d.get_title()  # as the console prints it
    titles = " ".join(ax.get_title() for ax in panels)
    assert f"{rep_f.error:.3g}" in titles and f"{rep_p.error:.3g}" in titles
    assert {"planned path", "flown track", "planned waypoints", "start", "goal"} <= set(
        legend_texts(fig)
    )
