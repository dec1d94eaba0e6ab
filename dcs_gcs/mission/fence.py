"""The plan's geofence: where the vehicle may go, as MAVLink fence items and QGC ``geoFence``.

:func:`build_fence` makes, from a spec and its flow:

- one **inclusion** polygon: the flow's domain rectangle, grown by ``mission.fence_margin``
  metres (the vehicle's tracking error near the edge of the data is no danger);
- one **exclusion** polygon per keep-out box (``planner.keep_out``, exact);
- **exclusion** polygons for the **land** (the invalid cells of a gridded flow, the same
  cell rectangles the planner avoids): their union, cut where it encloses water (MAVLink
  polygons have no holes), then simplified until all land polygons together have at most
  ``mission.fence_vertices`` vertices. Simplification is an inner approximation
  (Douglas-Peucker with a tolerance, then eroded by it), so that a path the planner
  accepted never crosses the land fence; :class:`LandSummary` says how far inside the mask
  the fence's boundary may be and what share of the land it covers.

A :class:`Fence` becomes items of MAV_MISSION_TYPE_FENCE (:meth:`Fence.items`:
NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION, param1 the vertex count, MAV_FRAME_GLOBAL,
lat/lon * 1e7) and QGC's ``geoFence`` section (:meth:`Fence.to_qgc`), and is read back from
either. :func:`check_mission` refuses a mission whose straight legs (what the vehicle flies
between items) cross an exclusion or leave the inclusion (:class:`FenceViolation`, exit
code 4) and warns where a leg passes closer to an exclusion than the acceptance radius.
Geometry is shapely's, in local metres (:class:`dcs_gcs.geo.GeoFrame`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import InfeasibleError, shown
from dcs_gcs.geo import GeoFrame

INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
FENCE_TYPE = mavlink.MAV_MISSION_TYPE_FENCE
#: Below this share of the land covered by its fence, :class:`LandSummary` warns.
LAND_COVERAGE_WARNING = 0.9


class FenceViolation(InfeasibleError):
    """A mission whose legs cross an exclusion or leave the inclusion (nothing uploaded)."""


@dataclass(frozen=True)
class FencePolygon:
    """One polygon: ``inclusion`` or exclusion, ``vertices`` (K, 2) lat, lon degrees (not
    closed), ``name`` for messages ("domain", "keep-out 1", "land 2", "exclusion 3")."""

    inclusion: bool
    vertices: np.ndarray
    name: str

    def ned(self, geo: GeoFrame) -> Any:
        """The polygon in local (north, east) metres, as a shapely Polygon."""
        north, east, _ = geo.geodetic_to_ned(self.vertices[:, 0], self.vertices[:, 1], geo.alt)
        return shapely.Polygon(np.column_stack([north, east]))


@dataclass(frozen=True)
class LandSummary:
    """How the land fence approximates the land: ``polygons``, ``vertices`` in all,
    ``inset`` metres the fence's boundary may lie inside the mask's, ``coverage`` the share
    of the masked area inside the fence."""

    polygons: int
    vertices: int
    inset: float
    coverage: float

    def describe(self) -> str:
        return (
            f"land fence: {self.polygons} polygons, {self.vertices} vertices, "
            f"{self.coverage:.0%} of the masked area, boundary up to {self.inset:.1f} m inside"
        )

    @property
    def warning(self) -> str | None:
        if self.coverage >= LAND_COVERAGE_WARNING:
            return None
        return (
            f"the land fence covers only {self.coverage:.0%} of the masked cells "
            "(raise mission.fence_vertices)"
        )


@dataclass
class Fence:
    """The polygons of a geofence (inclusions first), and how the land was approximated."""

    polygons: list[FencePolygon] = field(default_factory=list)
    land: LandSummary | None = None

    def __len__(self) -> int:
        return len(self.polygons)

    @property
    def vertex_count(self) -> int:
        return sum(len(p.vertices) for p in self.polygons)

    def describe(self) -> str:
        inc = sum(p.inclusion for p in self.polygons)
        text = (
            f"fence: {inc} inclusion and {len(self) - inc} exclusion polygons, "
            f"{self.vertex_count} items"
        )
        return text + (f"; {self.land.describe()}" if self.land else "")

    # ------------------------------------------------------------------ MAVLink items
    def items(self) -> list[Any]:
        """MISSION_ITEM_INT-shaped :class:`~dcs_gcs.mission.items.MissionItem`s."""
        from dcs_gcs.mission.items import MissionItem

        out = []
        for poly in self.polygons:
            n = len(poly.vertices)
            for lat, lon in poly.vertices:
                out.append(
                    MissionItem(
                        len(out),
                        mavlink.MAV_FRAME_GLOBAL,
                        INCLUSION if poly.inclusion else EXCLUSION,
                        param1=float(n),
                        x=round(float(lat) * 1e7),
                        y=round(float(lon) * 1e7),
                        mission_type=FENCE_TYPE,
                    )
                )
        return out

    @classmethod
    def from_items(cls, items: list[Any]) -> Fence:
        """The polygons of downloaded fence items (circles and return points are skipped;
        ValueError for vertex counts that do not add up)."""
        polygons, k = [], 0
        while k < len(items):
            it = items[k]
            if it.command not in (INCLUSION, EXCLUSION):
                k += 1
                continue
            n = int(it.param1)
            group = items[k : k + n]
            if n < 3 or len(group) < n or any(g.command != it.command for g in group):
                raise ValueError(f"fence item {it.seq}: {n} vertices announced, not found")
            inclusion = it.command == INCLUSION
            kind = "inclusion" if inclusion else "exclusion"
            vertices = np.array([(g.x / 1e7, g.y / 1e7) for g in group], dtype=float)
            polygons.append(FencePolygon(inclusion, vertices, f"{kind} {len(polygons) + 1}"))
            k += n
        return cls(polygons)

    # ------------------------------------------------------------------ QGC .plan
    def to_qgc(self) -> dict[str, Any]:
        """QGC's ``geoFence`` section (version 2)."""
        return {
            "circles": [],
            "polygons": [
                {
                    "inclusion": p.inclusion,
                    "polygon": [[float(lat), float(lon)] for lat, lon in p.vertices],
                    "version": 1,
                }
                for p in self.polygons
            ],
            "version": 2,
        }

    # ------------------------------------------------------------------ geometry
    def crossings(self, a: tuple[float, float], b: tuple[float, float], geo: GeoFrame):
        """``(polygon, metres)`` for each polygon the straight path from lat/lon ``a`` to
        ``b`` violates: how deep it goes into an exclusion, or its length outside the
        inclusion."""
        (na, nb), (ea, eb), _ = geo.geodetic_to_ned(
            np.array([a[0], b[0]]), np.array([a[1], b[1]]), geo.alt
        )
        line = shapely.LineString([(na, ea), (nb, eb)])
        out = []
        for poly in self.polygons:
            shape = poly.ned(geo)
            if poly.inclusion:
                outside = shapely.difference(line, shape).length
                if outside > 1e-6:
                    out.append((poly, float(outside)))
            elif shapely.relate_pattern(line, shape, "T********"):
                out.append((poly, _depth(shapely.intersection(line, shape), shape)))
        return out

    def clearance(self, a: tuple[float, float], b: tuple[float, float], geo: GeoFrame):
        """``(polygon, metres)`` of the exclusion nearest to the path from ``a`` to ``b``."""
        (na, nb), (ea, eb), _ = geo.geodetic_to_ned(
            np.array([a[0], b[0]]), np.array([a[1], b[1]]), geo.alt
        )
        line = shapely.LineString([(na, ea), (nb, eb)])
        best = None
        for poly in self.polygons:
            if not poly.inclusion:
                d = float(shapely.distance(line, poly.ned(geo)))
                if best is None or d < best[1]:
                    best = (poly, d)
        return best


def _depth(inside: Any, shape: Any) -> float:
    """How far the part ``inside`` of a path reaches into ``shape`` (metres, sampled every
    10 cm along it)."""
    points = shapely.get_coordinates(shapely.segmentize(inside, 0.1))
    return float(shapely.distance(shapely.points(points), shape.exterior).max(initial=0.0))


def read_qgc_fence(doc: Any, fail) -> Fence:
    """The polygons of a QGC ``geoFence`` section; ``fail(field, problem)`` raises."""
    if not isinstance(doc, dict):
        fail("geoFence", f"expected an object, got {type(doc).__name__}")
    polygons = []
    raw = doc.get("polygons", [])
    if not isinstance(raw, list):
        fail("geoFence.polygons", "expected a list")
    for k, entry in enumerate(raw):
        where = f"geoFence.polygons[{k}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("inclusion"), bool):
            fail(where, 'expected {"inclusion": true|false, "polygon": [[lat, lon], ...]}')
        points = entry.get("polygon")
        if not isinstance(points, list) or len(points) < 3:
            fail(f"{where}.polygon", "expected at least 3 [lat, lon] points")
        vertices = []
        for i, pt in enumerate(points):
            ok = isinstance(pt, list) and len(pt) == 2
            ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in pt)
            if not ok or not (-90 <= pt[0] <= 90 and -180 <= pt[1] <= 180):
                fail(f"{where}.polygon[{i}]", f"expected [lat, lon] in degrees, got {shown(pt)}")
            vertices.append((float(pt[0]), float(pt[1])))
        kind = "inclusion" if entry["inclusion"] else "exclusion"
        polygons.append(
            FencePolygon(entry["inclusion"], np.array(vertices), f"{kind} {len(polygons) + 1}")
        )
    return Fence(polygons)


# --------------------------------------------------------------------------- building
def build_fence(spec: Any, flow: Any) -> Fence:
    """The fence of a mission spec over its ``flow`` (see the module docstring)."""
    geo: GeoFrame = spec.geo
    params = spec.mission
    b = flow.bounds
    grow = params.fence_margin / geo.length_scale
    polygons = [
        _box_polygon(
            True, (b.xmin - grow, b.xmax + grow, b.ymin - grow, b.ymax + grow), geo, "domain"
        )
    ]
    for k, box in enumerate(spec.planner.keep_out):
        polygons.append(_box_polygon(False, box, geo, f"keep-out {k + 1}"))
    land, summary = land_polygons(flow, params.fence_vertices, geo)
    for k, shape in enumerate(land):
        xy = np.asarray(shape.exterior.coords)[:-1]
        lat, lon = geo.domain_to_geodetic(xy[:, 0], xy[:, 1])
        polygons.append(FencePolygon(False, np.column_stack([lat, lon]), f"land {k + 1}"))
    return Fence(polygons, summary)


def _box_polygon(inclusion: bool, box, geo: GeoFrame, name: str) -> FencePolygon:
    x0, x1, y0, y1 = (float(v) for v in box)
    xs, ys = np.array([x0, x1, x1, x0]), np.array([y0, y0, y1, y1])
    lat, lon = geo.domain_to_geodetic(xs, ys)
    return FencePolygon(inclusion, np.column_stack([lat, lon]), name)


def land_polygons(flow: Any, budget: int, geo: GeoFrame) -> tuple[list[Any], LandSummary | None]:
    """Hole-free shapely polygons (domain units) inside the flow's masked cells with at most
    ``budget`` vertices in all, and their :class:`LandSummary` (None without land)."""
    from dcs_gcs.flow import masked_boxes

    boxes = masked_boxes(flow)
    if not len(boxes):
        return [], None
    land = shapely.union_all([shapely.box(x0, y0, x1, y1) for x0, x1, y0, y1 in boxes])
    pieces = [p for piece in _parts(land) for p in _without_holes(piece)]
    area = land.area
    cell = min(float(np.min(np.diff(flow.x))), float(np.min(np.diff(flow.y))))
    tol = 0.0
    while True:  # ends: a large enough tolerance erodes every piece away
        shapes = _inset(pieces, tol, land)
        count = sum(len(s.exterior.coords) - 1 for s in shapes)
        if count <= budget or not shapes:
            break
        tol = cell / 8 if tol == 0 else tol * 1.25
    covered = sum(s.area for s in shapes)
    summary = LandSummary(len(shapes), count, 2 * tol * geo.length_scale, covered / area)
    return shapes, summary


def _parts(geom: Any) -> list[Any]:
    """The polygons of a (multi)polygon or collection, empty ones dropped."""
    if geom.is_empty:
        return []
    if isinstance(geom, shapely.Polygon):
        return [geom]
    return [p for g in getattr(geom, "geoms", []) for p in _parts(g)]


def _without_holes(poly: Any) -> list[Any]:
    """``poly`` cut into pieces without holes, by vertical lines through its holes (the cut
    opens each hole; the pieces' union is ``poly``)."""
    if not poly.interiors:
        return [poly]
    from shapely.ops import split

    x = shapely.Polygon(poly.interiors[0]).representative_point().x
    _, y0, _, y1 = poly.bounds
    cut = shapely.LineString([(x, y0 - 1.0), (x, y1 + 1.0)])
    return [q for part in _parts(split(poly, cut)) for q in _without_holes(part)]


def _inset(pieces: list[Any], tol: float, land: Any) -> list[Any]:
    """Each piece simplified with ``tol`` (Douglas-Peucker: the boundary moves by up to
    ``tol`` either way) and then eroded by ``tol`` (so it lies inside ``land``)."""
    if tol == 0:
        return [p.simplify(0.0) for p in pieces]
    out = []
    for p in pieces:
        for q in _parts(p.simplify(tol).buffer(-tol, join_style="mitre").simplify(0.0)):
            q = shapely.make_valid(q) if not q.is_valid else q
            for r in _parts(q):
                if not land.buffer(1e-9 * max(1.0, tol)).contains(r):
                    r = next(
                        iter(sorted(_parts(r.intersection(land)), key=lambda g: -g.area)), None
                    )
                if r is not None and not r.is_empty and r.area > 0:
                    out.extend(_without_holes(r))
    return out


# --------------------------------------------------------------------------- checking
def check_mission(mission: Any, fence: Fence, geo: GeoFrame, acceptance_radius: float) -> list[str]:
    """Raise :class:`FenceViolation` if a leg between consecutive positional items of
    ``mission`` goes into an exclusion (by more than
    :data:`~dcs_gcs.mission.items.CHORD_TOLERANCE`, 1 cm) or leaves the inclusion; returns
    warnings for legs that pass within ``acceptance_radius`` metres of an exclusion."""
    from dcs_gcs.mission.items import CHORD_TOLERANCE

    points = mission.path_items
    problems, warnings = [], []
    closest: dict[str, tuple[float, int, int]] = {}
    for a, b in itertools.pairwise(points):
        pa, pb = (a.lat, a.lon), (b.lat, b.lon)
        for poly, metres in fence.crossings(pa, pb, geo):
            if not poly.inclusion and metres <= CHORD_TOLERANCE:
                continue  # a rounding error where the path touches the box
            what = (
                f"leaves {poly.name} for {metres:.2f} m"
                if poly.inclusion
                else (f"enters {poly.name} by {metres:.2f} m")
            )
            problems.append(f"the leg from item {a.seq} to {b.seq} {what}")
        near = fence.clearance(pa, pb, geo)
        if near is not None and near[1] < acceptance_radius:
            best = closest.get(near[0].name)
            if best is None or near[1] < best[0]:
                closest[near[0].name] = (near[1], a.seq, b.seq)
    if problems:
        more = f" (and {len(problems) - 3} more legs)" if len(problems) > 3 else ""
        raise FenceViolation(
            "the mission's straight legs violate the geofence: "
            + "; ".join(problems[:3])
            + more
            + ": nothing was uploaded"
        )
    for name, (metres, sa, sb) in closest.items():
        if math.isfinite(metres):
            warnings.append(
                f"the leg from item {sa} to {sb} passes {metres:.2f} m from {name}, within the "
                f"acceptance radius {acceptance_radius:g} m: the vehicle's tracking may breach it"
            )
    return warnings


# --------------------------------------------------------------------------- a plan's
def plan_fence(plan: Any, flow: Any = None) -> Fence:
    """The fence of ``plan``'s spec over its flow (loaded from the spec if not given)."""
    return build_fence(plan.spec, _plan_flow(plan) if flow is None else flow)


def _plan_flow(plan: Any) -> Any:
    """The plan's flow, or its error with a hint (the fence and its checks need it)."""
    from dcs_gcs.errors import DcsError

    try:
        return plan.spec.flow.open()
    except DcsError as exc:
        exc.args = (f"the geofence and the mission's check need the plan's flow: {exc}",)
        raise


def prepare_mission(
    plan: Any,
    *,
    vehicle: str | None = None,
    fence: bool | None = None,
    flow: Any = None,
    where: str = "plan",
) -> tuple[Any, list[str]]:
    """The plan's mission for a flight or an export, checked against its fence.

    ``vehicle`` and ``where`` (the plan's name in errors) as
    :func:`~dcs_gcs.mission.items.plan_to_mission`; ``fence`` whether to
    attach the fence to the mission (default ``spec.mission.fence``). The legs are checked
    against the fence either way (:func:`check_mission`: :class:`FenceViolation` if they
    cross it). Returns the mission and warnings (near misses, a land fence that covers
    little of the land).
    """
    from dcs_gcs.flow import masked_boxes
    from dcs_gcs.mission.items import plan_to_mission

    spec = plan.spec
    if flow is None:
        flow = _plan_flow(plan)
    boxes = np.vstack([np.asarray(spec.planner.keep_out).reshape(-1, 4), masked_boxes(flow)])
    mission = plan_to_mission(plan, vehicle=vehicle, avoid=boxes, where=where)
    geofence = plan_fence(plan, flow)
    warnings = check_mission(mission, geofence, spec.geo, spec.mission.acceptance_radius)
    if geofence.land is not None and geofence.land.warning:
        warnings.append(geofence.land.warning)
    if spec.mission.fence if fence is None else fence:
        mission.fence = geofence
    return mission, warnings
