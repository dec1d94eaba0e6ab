"""The one place that converts between domain units, the local frame's metres and WGS84.

Domain: x east, y north, in domain units; time in flow-time units. A domain point (x, y) is
local (north = y * L, east = x * L) metres about the geographic origin (the domain point
(0, 0)) with ``L = length_scale``; a flow velocity (u, v) is local (v, u) * L / T m/s with
``T = time_scale`` seconds per flow-time unit.

What the local frame is depends on ``crs``:

- ``crs = ""`` (the analytic flows): a tangent plane, NED metres about the origin, WGS84
  through pymap3d. Right for areas of a few km.
- ``crs`` a map projection (PROJ string or WKT; flow files with coordinates): the local
  frame is the projection's plane, (northing, easting) metres about the origin's
  projected point, WGS84 through pyproj. Right at basin scale when the projection is
  (:meth:`GeoFrame.local` picks an azimuthal equidistant one centred on the data). The
  plane's axes are not exactly east and north away from its centre (meridian
  convergence) and its metres are not exactly ground metres (scale factor):
  :meth:`GeoFrame.jacobian` gives both at any point, :meth:`GeoFrame.flow_to_east_north`
  and :meth:`GeoFrame.east_north_to_flow` convert velocities with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pymap3d

#: Ground distance (m) of the central differences that measure a projection's Jacobian.
_JACOBIAN_STEP = 100.0


@dataclass(frozen=True)
class GeoFrame:
    """Geographic origin of the domain point (0, 0), the domain's scales and its projection.

    ``lat``, ``lon`` in degrees and ``alt`` in metres (WGS84 ellipsoid height) of the origin;
    ``length_scale`` metres per domain unit; ``time_scale`` seconds per flow-time unit;
    ``crs`` the map projection of the local frame ("" for a tangent plane at the origin).
    """

    lat: float = 21.2850
    lon: float = -157.8400
    alt: float = 0.0
    length_scale: float = 100.0
    time_scale: float = 10.0
    crs: str = ""

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat <= 90.0 and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"geo origin ({self.lat}, {self.lon}) is not a valid lat/lon")
        if not (self.length_scale > 0 and self.time_scale > 0):
            raise ValueError("length_scale and time_scale must be positive")
        if self.crs:
            _projection(self.crs)  # raises ValueError for a CRS pyproj cannot use

    @classmethod
    def local(cls, lat: float, lon: float, centre: tuple[float, float]) -> GeoFrame:
        """A metric frame (scales 1) in the azimuthal equidistant projection centred at
        ``centre`` = (lat, lon), with its origin at (``lat``, ``lon``).

        Distances from the centre are exact and the scale error elsewhere is about
        ``(d / R)**2 / 6`` at distance ``d`` (0.4 % at 1000 km); PX4's local frame is this
        projection too (about its own reference point).
        """
        clat, clon = centre
        crs = f"+proj=aeqd +lat_0={clat:.10g} +lon_0={clon:.10g} +datum=WGS84 +units=m +no_defs"
        return cls(lat=float(lat), lon=float(lon), length_scale=1.0, time_scale=1.0, crs=crs)

    @classmethod
    def projected(cls, crs: str, x0: float, y0: float) -> GeoFrame:
        """A metric frame (scales 1) in ``crs`` whose origin is the projected point (x0, y0)."""
        _, inverse = _projection(crs)
        lon, lat = inverse.transform(x0, y0)
        return cls(lat=float(lat), lon=float(lon), length_scale=1.0, time_scale=1.0, crs=crs)

    @property
    def speed_scale(self) -> float:
        """m/s per domain unit per flow-time unit."""
        return self.length_scale / self.time_scale

    # positions -----------------------------------------------------------------------
    def domain_to_ned(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Domain ``(x, y)`` -> local ``(north, east)`` metres."""
        return np.asarray(y) * self.length_scale, np.asarray(x) * self.length_scale

    def ned_to_domain(self, north, east) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(north, east)`` metres -> domain ``(x, y)``."""
        return np.asarray(east) / self.length_scale, np.asarray(north) / self.length_scale

    def ned_to_geodetic(self, north, east, down=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local metres -> ``(lat, lon, alt)`` (degrees, degrees, metres)."""
        if not self.crs:
            return pymap3d.ned2geodetic(north, east, down, self.lat, self.lon, self.alt)
        x0, y0 = self._plane_origin
        _, inverse = _projection(self.crs)
        lon, lat = inverse.transform(x0 + np.asarray(east, float), y0 + np.asarray(north, float))
        return np.asarray(lat), np.asarray(lon), self.alt - np.asarray(down, dtype=float)

    def geodetic_to_ned(self, lat, lon, alt=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lat, lon, alt)`` -> local metres (alt defaults to the origin's)."""
        alt = self.alt if alt is None else alt
        if not self.crs:
            return pymap3d.geodetic2ned(lat, lon, alt, self.lat, self.lon, self.alt)
        x0, y0 = self._plane_origin
        forward, _ = _projection(self.crs)
        x, y = forward.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(y) - y0, np.asarray(x) - x0, self.alt - np.asarray(alt, dtype=float)

    def domain_to_geodetic(self, x, y, height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Domain ``(x, y)`` -> ``(lat, lon)`` degrees, at ``height`` metres above the origin."""
        north, east = self.domain_to_ned(x, y)
        lat, lon, _ = self.ned_to_geodetic(north, east, -height)
        return lat, lon

    def geodetic_to_domain(self, lat, lon, height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(lat, lon)`` degrees at ``height`` metres above the origin -> domain ``(x, y)``."""
        north, east, _ = self.geodetic_to_ned(lat, lon, self.alt + height)
        return self.ned_to_domain(north, east)

    # velocities and time ---------------------------------------------------------------
    def flow_to_ned(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Domain velocity ``(u, v)`` -> local ``(v_north, v_east)`` m/s (the local frame's
        axes; see :meth:`flow_to_east_north` for true east and north)."""
        return np.asarray(v) * self.speed_scale, np.asarray(u) * self.speed_scale

    def ned_to_flow(self, v_north, v_east) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(v_north, v_east)`` m/s -> domain velocity ``(u, v)``."""
        return np.asarray(v_east) / self.speed_scale, np.asarray(v_north) / self.speed_scale

    def jacobian(self, x, y) -> np.ndarray:
        """``(..., 2, 2)``: ground metres (east, north) -> local-frame metres (east, north)
        at domain points ``(x, y)``.

        The identity for a tangent plane; for a projection, central differences of
        ``_JACOBIAN_STEP`` metres along the ellipsoid's east and north (pyproj's geodesics).
        Its rotation is the meridian convergence, its singular values the scale factors.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not self.crs:
            return np.broadcast_to(np.eye(2), (*x.shape, 2, 2)).copy()
        from pyproj import Geod

        lat, lon = self.domain_to_geodetic(x, y)
        geod = Geod(ellps="WGS84")
        d = np.full(x.shape, _JACOBIAN_STEP)
        columns = []
        for azimuth in (90.0, 0.0):  # east, then north
            lon_p, lat_p, _ = geod.fwd(lon, lat, np.full(x.shape, azimuth), d)
            lon_m, lat_m, _ = geod.fwd(lon, lat, np.full(x.shape, azimuth + 180.0), d)
            n_p, e_p, _ = self.geodetic_to_ned(lat_p, lon_p)
            n_m, e_m, _ = self.geodetic_to_ned(lat_m, lon_m)
            columns.append(np.stack([e_p - e_m, n_p - n_m], axis=-1) / (2 * _JACOBIAN_STEP))
        return np.stack(columns, axis=-1)

    def scale_error(self, x, y) -> float:
        """Largest ``|k - 1|`` over the points, ``k`` the projection's scale factors there."""
        k = np.linalg.svd(self.jacobian(x, y), compute_uv=False)
        return float(np.max(np.abs(k - 1.0))) if k.size else 0.0

    def east_north_to_flow(self, v_east, v_north, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Ground velocity (east, north) m/s at domain points ``(x, y)`` -> domain ``(u, v)``."""
        J = self.jacobian(x, y)
        ve, vn = np.broadcast_arrays(np.asarray(v_east, float), np.asarray(v_north, float))
        u = (J[..., 0, 0] * ve + J[..., 0, 1] * vn) / self.speed_scale
        v = (J[..., 1, 0] * ve + J[..., 1, 1] * vn) / self.speed_scale
        return u, v

    def flow_to_east_north(self, u, v, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Domain velocity ``(u, v)`` at domain points ``(x, y)`` -> ground (east, north) m/s."""
        J = self.jacobian(x, y)
        a, b, c, d = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
        pu, pv = (np.asarray(w, dtype=float) * self.speed_scale for w in (u, v))
        det = a * d - b * c
        return (d * pu - b * pv) / det, (a * pv - c * pu) / det

    def to_seconds(self, t_flow) -> np.ndarray:
        """Flow-time duration -> seconds."""
        return np.asarray(t_flow) * self.time_scale

    def to_flow_time(self, seconds) -> np.ndarray:
        """Seconds -> flow-time duration."""
        return np.asarray(seconds) / self.time_scale

    @property
    def _plane_origin(self) -> tuple[float, float]:
        return _plane_point(self.crs, self.lat, self.lon)


@lru_cache(maxsize=32)
def _projection(crs: str):
    """``(forward, inverse)`` pyproj transformers between WGS84 lon/lat and ``crs``."""
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        target = CRS.from_user_input(crs)
    except CRSError as exc:
        raise ValueError(f"geo.crs is not a projection pyproj knows ({exc})") from None
    if not target.is_projected:
        raise ValueError(f"geo.crs must be a projected CRS, got {target.name!r}")
    wgs84 = CRS.from_epsg(4326)
    return (
        Transformer.from_crs(wgs84, target, always_xy=True),
        Transformer.from_crs(target, wgs84, always_xy=True),
    )


@lru_cache(maxsize=64)
def _plane_point(crs: str, lat: float, lon: float) -> tuple[float, float]:
    forward, _ = _projection(crs)
    x, y = forward.transform(lon, lat)
    return float(x), float(y)
