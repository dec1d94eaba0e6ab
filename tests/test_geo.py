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


# ---------------------------------------------------------------- projected frames
def test_local_frame_is_azimuthal_equidistant_about_its_centre():
    from pyproj import Geod

    frame = GeoFrame.local(39.0, -71.0, (40.0, -70.0))
    assert (frame.length_scale, frame.time_scale) == (1.0, 1.0)
    x0, y0 = frame.geodetic_to_domain(39.0, -71.0)
    assert abs(x0) < 1e-6 and abs(y0) < 1e-6  # the origin is the domain point (0, 0)
    # distances from the centre are geodesic distances (the projection's defining property)
    cx, cy = frame.geodetic_to_domain(40.0, -70.0)
    lat = np.array([41.5, 38.2, 40.0, 40.9])
    lon = np.array([-70.0, -68.1, -72.5, -71.3])
    x, y = frame.geodetic_to_domain(lat, lon)
    _, _, d = Geod(ellps="WGS84").inv(np.full(4, -70.0), np.full(4, 40.0), lon, lat)
    np.testing.assert_allclose(np.hypot(x - cx, y - cy), d, rtol=1e-9)
    back_lat, back_lon = frame.domain_to_geodetic(x, y)
    np.testing.assert_allclose(back_lat, lat, atol=1e-10)
    np.testing.assert_allclose(back_lon, lon, atol=1e-10)


def test_jacobian_rotation_is_the_meridian_convergence():
    frame = GeoFrame.local(40.0, -70.0, (40.0, -70.0))
    J0 = frame.jacobian(0.0, 0.0)
    np.testing.assert_allclose(J0, np.eye(2), atol=1e-7)  # true at the centre
    # 1 degree of longitude east of the centre, north leans towards the centre's meridian
    # (counter-clockwise in the plane) by about dlon * sin(lat)
    x, y = frame.geodetic_to_domain(40.0, -69.0)
    J = frame.jacobian(x, y)
    north_in_plane = J[:, 1]
    turn = np.degrees(np.arctan2(-north_in_plane[0], north_in_plane[1]))
    assert turn == pytest.approx(np.sin(np.radians(40.0)), rel=0.02)
    assert frame.scale_error(x, y) < 1e-4


def test_velocities_east_north_round_trip():
    frame = GeoFrame.local(40.0, -70.0, (40.0, -70.0))
    x, y = frame.geodetic_to_domain(np.array([41.0, 39.0]), np.array([-68.0, -72.0]))
    u, v = frame.east_north_to_flow(0.3, -0.2, x, y)
    assert not np.allclose(u, 0.3)  # the plane's axes are turned there
    e, n = frame.flow_to_east_north(u, v, x, y)
    np.testing.assert_allclose(e, 0.3, atol=1e-12)
    np.testing.assert_allclose(n, -0.2, atol=1e-12)
    np.testing.assert_allclose(np.hypot(u, v), np.hypot(0.3, 0.2), rtol=1e-3)  # true to scale


def test_tangent_plane_frame_is_unchanged_by_projections(geo):
    np.testing.assert_array_equal(geo.jacobian([0.0, 1.0], [2.0, 3.0]), np.stack([np.eye(2)] * 2))
    assert geo.flow_to_east_north(0.2, -0.1, 0.0, 0.0) == (
        pytest.approx(0.2 * 250 / 4),
        pytest.approx(-0.1 * 250 / 4),
    )


def test_projected_frame_pickles_and_rejects_bad_crs():
    import pickle

    frame = GeoFrame.local(40.0, -70.0, (40.0, -70.0))
    again = pickle.loads(pickle.dumps(frame))
    assert again == frame and again.domain_to_geodetic(1000.0, 0.0) == frame.domain_to_geodetic(
        1000.0, 0.0
    )
    with pytest.raises(ValueError, match="not a projection pyproj knows"):
        GeoFrame(crs="+proj=nonsense")
    with pytest.raises(ValueError, match="must be a projected CRS"):
        GeoFrame(crs="EPSG:4326")
