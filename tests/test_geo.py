import numpy as np
import pymap3d
import pytest

from dcs_gcs.geo import GeoFrame


@pytest.fixture
def geo():
    return GeoFrame(lat=47.3977, lon=8.5456, alt=488.0, length_scale=250.0, time_scale=4.0)


def test_domain_axes_map_to_ned(geo):
    north, east = geo.domain_to_ned(1.0, 0.0)
    assert (north, east) == (0.0, 250.0)  # x is east
    north, east = geo.domain_to_ned(0.0, 2.0)
    assert (north, east) == (500.0, 0.0)  # y is north


def test_moving_east_increases_longitude_only(geo):
    lat0, lon0 = geo.domain_to_geodetic(0.0, 0.0)
    lat1, lon1 = geo.domain_to_geodetic(1.0, 0.0)
    lat2, lon2 = geo.domain_to_geodetic(0.0, 1.0)
    assert lat0 == pytest.approx(geo.lat) and lon0 == pytest.approx(geo.lon)
    assert lon1 > lon0 and abs(lat1 - lat0) < 1e-5
    assert lat2 > lat0 and abs(lon2 - lon0) < 1e-9


def test_geodetic_round_trip_to_1e7_deg_and_mm(geo):
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50)
    lat, lon = geo.domain_to_geodetic(x, y, height=12.0)
    back_x, back_y = geo.geodetic_to_domain(lat, lon, height=12.0)
    assert np.max(np.abs(back_x - x)) * geo.length_scale < 1e-3
    assert np.max(np.abs(back_y - y)) * geo.length_scale < 1e-3
    # Independent check against pymap3d's ENU for the same offsets.
    lat_e, lon_e, _ = pymap3d.enu2geodetic(x * 250.0, y * 250.0, 12.0, geo.lat, geo.lon, geo.alt)
    np.testing.assert_allclose(lat, lat_e, atol=1e-9)
    np.testing.assert_allclose(lon, lon_e, atol=1e-9)


def test_flow_velocity_maps_to_ned_and_back(geo):
    vn, ve = geo.flow_to_ned(0.2, -0.1)  # u east, v north
    assert vn == pytest.approx(-0.1 * 250.0 / 4.0)
    assert ve == pytest.approx(0.2 * 250.0 / 4.0)
    u, v = geo.ned_to_flow(vn, ve)
    assert (u, v) == (pytest.approx(0.2), pytest.approx(-0.1))


def test_time_scale(geo):
    assert geo.to_seconds(2.5) == pytest.approx(10.0)
    assert geo.to_flow_time(10.0) == pytest.approx(2.5)


@pytest.mark.parametrize(
    "kwargs", [{"lat": 91.0}, {"lon": -181.0}, {"length_scale": 0.0}, {"time_scale": -1.0}]
)
def test_invalid_frame_rejected(kwargs):
    with pytest.raises(ValueError):
        GeoFrame(**kwargs)
