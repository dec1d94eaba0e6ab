"""Units, land, keep-outs and legends of the figures: what the labels say matches the frame."""

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.geo import GeoFrame
from dcs_gcs.viz.axes import (
    LAND_LABEL,
    Units,
    draw_keep_out,
    draw_land,
    legend_below,
    letter_titles,
)
from dcs_gcs.viz.flow import new_figure
from tests.viz.conftest import ISLAND
from tests.viz.figures import window_extent


def _tick_labels(axis, fig):
    fig.canvas.draw()
    return [t.get_text() for t in axis.get_ticklabels() if t.get_text()]


def test_units_of_a_frame_of_a_flow_and_of_nothing(land_flow):
    scaled = Units.of(GeoFrame(length_scale=100.0, time_scale=10.0))
    assert (scaled.speed_factor, scaled.velocity, scaled.metric) == (10.0, "m/s", False)
    assert scaled.energy == ("domain units\N{SUPERSCRIPT TWO} / flow-time unit", 1000.0)
    metric = Units.of(GeoFrame(length_scale=1.0, time_scale=1.0))
    assert (metric.metric, metric.seconds, metric.energy[1]) == (True, True, 1.0)
    plain = Units.of(None, flow=land_flow)  # a flow without geography
    assert (plain.speed_factor, plain.velocity) == (1.0, "domain units")
    assert plain.when(2.5) == "t = 2.5" and scaled.when(2.5) == "t = 2.5 (25 s)"
    assert metric.when(7200.0) == "t = 7200 s" and metric.when(4 * 3600.0) == "t = 4 h"
    assert metric.when(7200.0, span=4 * 86400.0) == "t = 0.08333 d"  # the record's unit
    assert scaled.interval(0.0, 4.9) == "t = 0 to 4.9 (0 to 49 s)"
    assert metric.interval(0.0, 120361.0) == "t = 0 to 33.43 h"
    assert (scaled.duration(4.744), plain.duration(4.744)) == ("4.744 (47.44 s)", "4.744")


def test_a_scaled_domain_says_the_length_of_its_unit():
    ax = new_figure(4, 3).subplots()
    ax.set_xlim(0, 2)
    ax.set_ylim(0, 1)
    Units(100.0, 10.0).label_map(ax)
    assert ax.get_xlabel() == "x (domain units, 1 = 100 m)"
    assert ax.get_ylabel() == "y (domain units, 1 = 100 m)"
    Units(25e3, 3600.0).label_map(ax)
    assert ax.get_xlabel() == "x (domain units, 1 = 25 km)"
    bare = new_figure(4, 3).subplots()
    Units().label_map(bare)
    assert bare.get_xlabel() == "x (domain units)"  # no frame: no length claimed


def test_flow_time_in_seconds_on_a_second_axis():
    fig = new_figure(4, 3)
    ax = fig.subplots()
    ax.set_xlim(0, 20)
    Units(100.0, 10.0).label_time(ax, 20.0)
    assert ax.get_xlabel() == "flow time (flow-time units)"
    (top,) = ax.child_axes
    assert top.get_xlabel() == "flow time (s)"
    assert "200" in _tick_labels(top.xaxis, fig)  # 20 flow-time units = 200 s
    bare = new_figure(4, 3).subplots()
    Units().label_time(bare, 20.0)
    assert not bare.child_axes


def test_a_metric_domain_in_km_and_a_long_record_in_hours():
    fig = new_figure(5, 3)
    ax = fig.subplots()
    ax.set_xlim(0, 120e3)
    ax.set_ylim(0, 5e3)
    units = Units(1.0, 1.0)
    units.label_map(ax)
    assert ax.get_xlabel() == "x (km)" and ax.get_ylabel() == "y (km)"  # one unit for both
    assert "120" in _tick_labels(ax.xaxis, fig) and "5" in _tick_labels(ax.yaxis, fig)
    small = new_figure(5, 3).subplots()
    small.set_xlim(0, 500.0)
    units.label_map(small)
    assert small.get_xlabel() == "x (m)"
    fig2 = new_figure(5, 3)
    ax2 = fig2.subplots()
    ax2.set_xlim(0, 86400.0)
    units.label_time(ax2, 86400.0)
    assert ax2.get_xlabel() == "flow time (h)"
    assert ax2.xaxis.get_major_formatter()(7200.0, 0) == "2"  # seconds shown as hours
    seconds = ax2.xaxis.get_major_locator()()
    assert len(seconds) >= 3 and np.allclose(seconds % 3600.0, 0.0)  # at round hours


def test_land_is_drawn_over_the_masked_cells(land_flow):
    ax = new_figure(4, 3).subplots()
    artist = draw_land(ax, land_flow)
    assert isinstance(artist, PolyCollection) and artist.get_label() == LAND_LABEL
    x0, x1, y0, y1 = ISLAND
    corners = np.concatenate([p.vertices for p in artist.get_paths()])
    # the boxes cover the island's cells, about their centres, and nothing far from it
    assert corners[:, 0].min() == pytest.approx(x0) and corners[:, 0].max() == pytest.approx(x1)
    assert corners[:, 1].min() >= y0 - 0.1 and corners[:, 1].max() <= y1 + 0.1
    assert draw_land(ax, DoubleGyre()) is None  # no mask, nothing drawn


def test_keep_outs_are_hatched_boxes():
    ax = new_figure(4, 3).subplots()
    artist = draw_keep_out(ax, [[0.2, 0.4, 0.6, 0.9], [1.0, 1.2, 0.0, 0.1]])
    assert len(artist.get_paths()) == 2 and artist.get_hatch() == "//"
    np.testing.assert_allclose(
        artist.get_paths()[0].vertices[:4], [[0.2, 0.6], [0.4, 0.6], [0.4, 0.9], [0.2, 0.9]]
    )
    assert draw_keep_out(ax, []) is None


def test_letters_and_a_legend_below_the_axes():
    fig = new_figure(6, 3)
    axes = fig.subplots(1, 2)
    letter_titles(axes, ["left", "right"])
    assert [ax.get_title() for ax in axes] == ["(a) left", "(b) right"]
    for ax in axes:
        ax.plot([0, 1], [0, 1], label="line")
    legend = legend_below(fig)
    assert [t.get_text() for t in legend.get_texts()] == ["line"]  # once
    box = window_extent(legend, fig)
    for ax in axes:
        assert box.y1 <= ax.get_window_extent().y0  # below the axes, not over them
