"""The vehicle's geofence: regions from the stored FENCE items, breaches, crossing paths.

Items (MAV_MISSION_TYPE_FENCE, the MAVLink fence protocol): a polygon is ``N`` consecutive
NAV_FENCE_POLYGON_VERTEX_INCLUSION (or _EXCLUSION) items, each with ``param1 = N``
(N >= 3); an inclusion polygon's ``param2`` is its group. NAV_FENCE_CIRCLE_INCLUSION /
_EXCLUSION is a circle of radius ``param1`` metres about its location (inclusion group
``param2``); NAV_FENCE_RETURN_POINT is kept but not used. :func:`check_fence_items` says
why a list of items is not a fence (a MAV_MISSION_RESULT), so that an upload of a malformed
fence is refused.

Rules (the MAVLink spec's): the vehicle must be outside every exclusion region, and inside
every inclusion region of at least one group (if there are inclusions). Regions live in
local NED metres, as shapely geometries over ``(north, east)``; circles are polygons of
:data:`CIRCLE_SEGMENTS` sides inscribed in the circle (within 0.13 % of the radius). A point
on a boundary is inside neither (no breach); a path crosses an exclusion only if it passes
through its interior.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from pymavlink.dialects.v20 import common as mavlink

M = mavlink
POLYGON_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: "inclusion",
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: "exclusion",
}
CIRCLE_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: "inclusion",
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: "exclusion",
}
#: Sides of the polygon a fence circle is checked as.
CIRCLE_SEGMENTS = 64


@dataclass(frozen=True)
class Region:
    """One fence region: ``kind`` "inclusion" or "exclusion", ``shape`` in (north, east)
    metres, the items ``first``..``last`` it came from, and its inclusion ``group``."""

    kind: str
    shape: object
    first: int
    last: int
    group: int = 0
    circle: bool = False

    @property
    def label(self) -> str:
        """Short (STATUSTEXT holds 50 characters): "exclusion items 4-7"."""
        if self.circle:
            return f"{self.kind} circle item {self.first}"
        return f"{self.kind} items {self.first}-{self.last}"


class FenceError(ValueError):
    """Fence items that do not make a fence; ``result`` is the MAV_MISSION_RESULT."""

    def __init__(self, message: str, result: int):
        super().__init__(message)
        self.result = result


def _regions(items, to_ned: Callable[[float, float], tuple[float, float]]) -> list[Region]:
    """The regions of ``items`` (objects with command, param1, param2, x, y and seq)."""
    regions: list[Region] = []
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in POLYGON_COMMANDS:
            n = it.param1
            if not (math.isfinite(n) and n == int(n) and n >= 3):
                raise FenceError(
                    f"fence item {it.seq}: a polygon needs param1 = its vertex count (>= 3), "
                    f"got {n:g}",
                    M.MAV_MISSION_INVALID_PARAM1,
                )
            group = items[k : k + int(n)]
            if len(group) < n or any(g.command != it.command or g.param1 != n for g in group):
                raise FenceError(
                    f"fence items {it.seq}-: polygon of {int(n)} vertices is not {int(n)} "
                    "consecutive vertex items of the same kind",
                    M.MAV_MISSION_INVALID_PARAM1,
                )
            points = [to_ned(g.x * 1e-7, g.y * 1e-7) for g in group]
            shape = shapely.Polygon(points)
            if not shape.is_valid or shape.area <= 0:
                raise FenceError(
                    f"fence items {it.seq}-{group[-1].seq}: the polygon is degenerate or "
                    "crosses itself",
                    M.MAV_MISSION_INVALID,
                )
            gid = int(it.param2) if math.isfinite(it.param2) else 0
            regions.append(Region(POLYGON_COMMANDS[it.command], shape, it.seq, group[-1].seq, gid))
            k += int(n)
        elif it.command in CIRCLE_COMMANDS:
            radius = it.param1
            if not (math.isfinite(radius) and radius > 0):
                raise FenceError(
                    f"fence item {it.seq}: a circle needs param1 = its radius > 0, got {radius:g}",
                    M.MAV_MISSION_INVALID_PARAM1,
                )
            centre = shapely.Point(to_ned(it.x * 1e-7, it.y * 1e-7))
            shape = centre.buffer(radius, quad_segs=CIRCLE_SEGMENTS // 4)
            gid = int(it.param2) if math.isfinite(it.param2) else 0
            kind = CIRCLE_COMMANDS[it.command]
            regions.append(Region(kind, shape, it.seq, it.seq, gid, circle=True))
            k += 1
        else:
            k += 1  # the return point
    for r in regions:
        shapely.prepare(r.shape)
    return regions


def _equirectangular(lat: float, lon: float) -> tuple[float, float]:
    return lat * 111_320.0, lon * 111_320.0 * math.cos(math.radians(lat))


def check_fence_items(items) -> int:
    """MAV_MISSION_RESULT of a complete fence upload (ACCEPTED if it makes a fence;
    polygons are checked on an equirectangular projection, before the vehicle's frame)."""
    try:
        _regions(items, _equirectangular)
    except FenceError as exc:
        return exc.result
    return M.MAV_MISSION_ACCEPTED


class Fence:
    """The regions of a stored fence (empty: no fence).

    ``to_ned(lat, lon) -> (north, east)`` converts item coordinates.
    """

    def __init__(self, regions: list[Region] | None = None):
        self.regions = list(regions or [])
        self.inclusions = [r for r in self.regions if r.kind == "inclusion"]
        self.exclusions = [r for r in self.regions if r.kind == "exclusion"]
        self.groups: dict[int, list[Region]] = {}
        for r in self.inclusions:
            self.groups.setdefault(r.group, []).append(r)
        # one vectorised shapely call per step, not one per region
        self._exclusion_shapes = np.array([r.shape for r in self.exclusions], dtype=object)
        self._inclusion_shapes = np.array([r.shape for r in self.inclusions], dtype=object)
        self._inclusion_groups = np.array([r.group for r in self.inclusions])

    @classmethod
    def from_items(cls, items, to_ned: Callable[[float, float], tuple[float, float]]) -> Fence:
        return cls(_regions(items, to_ned))

    def __bool__(self) -> bool:
        return bool(self.regions)

    def breach(self, point: np.ndarray) -> Region | None:
        """The region ``point`` (north, east, ...) violates, or None."""
        n, e = float(point[0]), float(point[1])
        if len(self._exclusion_shapes):
            inside = shapely.contains_xy(self._exclusion_shapes, n, e)
            if inside.any():
                return self.exclusions[int(np.argmax(inside))]
        return self._left_inclusion(n, e)

    def _left_inclusion(self, n: float, e: float) -> Region | None:
        """None if (n, e) is inside every inclusion of some group (or there are none), else
        the first inclusion it is outside of."""
        if not self.groups:
            return None
        inside = shapely.contains_xy(self._inclusion_shapes, n, e)
        for gid in self.groups:
            if inside[self._inclusion_groups == gid].all():
                return None
        return self.inclusions[int(np.argmin(inside))]

    def crossings(self, a: np.ndarray, b: np.ndarray) -> list[Region]:
        """Regions the straight path from ``a`` to ``b`` violates: exclusions it passes
        through (except one ``a`` is already in), and, when ``a`` is inside the inclusions,
        the inclusion it leaves."""
        line = shapely.LineString([(float(a[0]), float(a[1])), (float(b[0]), float(b[1]))])
        out = []
        for r in self.exclusions:
            if shapely.contains_xy(r.shape, float(a[0]), float(a[1])):
                continue
            if shapely.relate_pattern(line, r.shape, "T********"):
                out.append(r)
        if self.groups and self._left_inclusion(float(a[0]), float(a[1])) is None:
            for group in self.groups.values():
                if all(shapely.covers(r.shape, line) for r in group):
                    break
            else:
                out.append(next(iter(self.groups.values()))[0])
        return out
