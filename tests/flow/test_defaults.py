"""Defaults fitted to the flow: the file's geography, start and goal in water at opposite
ends, a vehicle in m/s; nothing changes for the analytic flows."""

import re

import numpy as np
import pytest

from dcs_gcs.errors import SpecError
from dcs_gcs.flow import DoubleGyre, GriddedFlow, load_flow
from dcs_gcs.flow.defaults import ANALYTIC, METRIC_VEHICLE, fit_to_flow, fitted
from dcs_gcs.geo import GeoFrame
from dcs_gcs.spec import MissionSpec
from tests.flow import ocean_files as of


@pytest.fixture(scope="module")
def eddy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("defaults") / "eddy.nc"
    of.write_cmems(path)
    return path


def test_analytic_flows_keep_their_defaults():
    spec = MissionSpec()
    notes = fit_to_flow(spec, DoubleGyre())
    t = spec.trajectory
    assert (t.start, t.goal, t.v_max, t.a_max) == (
        ANALYTIC["start"],
        ANALYTIC["goal"],
        ANALYTIC["v_max"],
        ANALYTIC["a_max"],
    )
    assert spec.geo == GeoFrame() and len(notes) == 4
    assert fit_to_flow(spec, DoubleGyre()) == []  # a filled spec stays as it is


def test_a_flow_file_gives_geography_vehicle_and_ends(eddy_file):
    flow = load_flow(eddy_file)
    spec = MissionSpec.from_dict({"flow": {"source": str(eddy_file)}, "geo": {"alt": 5.0}})
    notes = fit_to_flow(spec, flow)
    g = spec.geo
    assert (g.lat, g.lon, g.crs) == (flow.frame.lat, flow.frame.lon, flow.frame.crs)
    assert (g.length_scale, g.time_scale, g.alt) == (1.0, 1.0, 5.0)
    t = spec.trajectory
    assert (t.v_max, t.a_max) == (METRIC_VEHICLE["v_max"], METRIC_VEHICLE["a_max"])
    assert flow.valid_at(*t.start) and flow.valid_at(*t.goal)
    b = flow.bounds
    assert t.start[0] < b.xmin + 0.2 * b.width and t.goal[0] > b.xmax - 0.2 * b.width
    assert any(re.search(r"west end", n) and re.search(r"lat (39\.9|40\.0)", n) for n in notes)
    assert any("east end" in n for n in notes)
    # the exported positions: the start's lat/lon is the file's
    lat, lon = g.domain_to_geodetic(*t.start)
    assert abs(lat - of.CENTRE[0]) < 0.1 and of.CENTRE[1] - 1 < lon < of.CENTRE[1]
    assert fit_to_flow(spec, flow) == []


def test_given_values_are_kept(eddy_file):
    flow = load_flow(eddy_file)
    spec = MissionSpec()
    spec.flow.source = str(eddy_file)
    spec.trajectory.start, spec.trajectory.v_max = [30e3, 40e3], 0.7
    fit_to_flow(spec, flow)
    assert spec.trajectory.start == [30e3, 40e3] and spec.trajectory.v_max == 0.7
    assert spec.trajectory.goal is not None and spec.trajectory.a_max == 0.5


def test_ends_avoid_land(tmp_path):
    path = tmp_path / "land.nc"
    # land across the middle of the west end
    of.write_cmems(path, land=(slice(15, 27), slice(0, 8)))
    flow = load_flow(path)
    spec = fitted(MissionSpec(), flow)
    x, y = spec.trajectory.start
    ix = int(np.argmin(np.abs(flow.x - x)))
    iy = int(np.argmin(np.abs(flow.y - y)))
    assert flow.valid[iy - 1 : iy + 2, ix - 1 : ix + 2].all()  # water all round


def test_geo_that_contradicts_the_file_is_refused(eddy_file):
    flow = load_flow(eddy_file)
    spec = MissionSpec.from_dict({"geo": {"lat": 10.0}})
    with pytest.raises(SpecError, match=r"geo.lat is set, but the flow file .* its own geography"):
        fit_to_flow(spec, flow)


def test_metres_without_geography_set_the_scales_to_one():
    x, y, t = np.linspace(0, 1000, 5), np.linspace(0, 500, 4), np.arange(4.0)
    u = np.ones((4, 4, 5))
    flow = GriddedFlow(x, y, t, u, 0 * u, units="m")
    spec = fitted(MissionSpec(), flow)
    assert (spec.geo.length_scale, spec.geo.time_scale) == (1.0, 1.0)
    assert spec.geo.lat == GeoFrame().lat  # the spec's placement, as there is none in the file
    bad = MissionSpec.from_dict({"geo": {"length_scale": 50.0}})
    with pytest.raises(SpecError, match="must be 1 for a flow in metres"):
        fit_to_flow(bad, flow)
