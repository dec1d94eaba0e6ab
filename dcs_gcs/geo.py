"""The one place that converts between domain units, local NED metres and WGS84.

Domain: x east, y north, in domain units; time in flow-time units. Local frame: NED metres
about the geographic origin (the domain point (0, 0)), z down. A domain point (x, y) is
NED (north = y * L, east = x * L) with ``L = length_scale``; a flow velocity (u, v) is NED
(v, u) * L / T m/s with ``T = time_scale`` seconds per flow-time unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class GeoFrame:
    """Geographic origin of the domain point (0, 0) and the domain's scales.

    ``lat``, ``lon`` in degrees and ``alt`` in metres (WGS84 ellipsoid height) of the origin;
    ``length_scale`` metres per domain unit; ``time_scale`` seconds per flow-time unit.
    """

    lat: float = 21.2850
    lon: float = -157.8400
    alt: float = 0.0
    length_scale: float = 100.0
    time_scale: float = 10.0

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat <= 90.0 and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"geo origin ({self.lat}, {self.lon}) is not a valid lat/lon")
        if not (self.length_scale > 0 and self.time_scale > 0):
            raise ValueError("length_scale and time_scale must be positive")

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
        """Local NED metres -> ``(lat, lon, alt)`` (degrees, degrees, metres)."""
        return pymap3d.ned2geodetic(north, east, down, self.lat, self.lon, self.alt)

    def geodetic_to_ned(self, lat, lon, alt=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lat, lon, alt)`` -> local NED metres (alt defaults to the origin's)."""
        alt = self.alt if alt is None else alt
        return pymap3d.geodetic2ned(lat, lon, alt, self.lat, self.lon, self.alt)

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
        """Domain velocity ``(u, v)`` -> NED ``(v_north, v_east)`` m/s."""
        return np.asarray(v) * self.speed_scale, np.asarray(u) * self.speed_scale

    def ned_to_flow(self, v_north, v_east) -> tuple[np.ndarray, np.ndarray]:
        """NED ``(v_north, v_east)`` m/s -> domain velocity ``(u, v)``."""
        return np.asarray(v_east) / self.speed_scale, np.asarray(v_north) / self.speed_scale

    def to_seconds(self, t_flow) -> np.ndarray:
        """Flow-time duration -> seconds."""
        return np.asarray(t_flow) * self.time_scale

    def to_flow_time(self, seconds) -> np.ndarray:
        """Seconds -> flow-time duration."""
        return np.asarray(seconds) / self.time_scale
