"""Defaults that fit the flow: the geography of a flow file, start and goal in water at
opposite ends of its domain, and a vehicle in m/s for flows in metres.

``spec`` below is a :class:`dcs_gcs.spec.MissionSpec` (not imported: the flow package
imports no spec).

A spec leaves ``trajectory.start``, ``goal``, ``v_max`` and ``a_max`` unset (None) unless
the user gives them; :func:`fit_to_flow` fills them for the flow at hand and says what it
chose. The analytic flows keep their historical defaults (start (0.1, 0.1), goal
(1.9, 0.9), v_max 0.7, a_max 2.0 in the double gyre's units). Flows in metres and seconds
get ``METRIC_VEHICLE`` (a small survey boat: 2 m/s through the water, 0.5 m/s^2) and
water cells at the two ends of the domain's longer side.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from dcs_gcs.errors import SpecError
from dcs_gcs.flow.base import FlowField
from dcs_gcs.geo import GeoFrame

#: The analytic flows' defaults, in their domain units.
ANALYTIC = {"start": [0.1, 0.1], "goal": [1.9, 0.9], "v_max": 0.7, "a_max": 2.0}
#: The vehicle of a flow in metres and seconds: m/s through the water, m/s^2 over ground.
METRIC_VEHICLE = {"v_max": 2.0, "a_max": 0.5}
#: Where start and goal are aimed: this fraction of the long side in from each end.
END_INSET = 0.05

_GEO_KEYS = ("lat", "lon", "length_scale", "time_scale", "crs")


def fit_to_flow(spec: Any, flow: FlowField) -> list[str]:
    """Fill ``spec``'s flow-dependent keys in place for ``flow``; the notes say what was set.

    - ``geo``: a flow file with coordinates gives the frame (origin, projection, scales 1);
      a flow in metres without coordinates sets the scales to 1. ``geo.alt`` stays.
      A ``[geo]`` that contradicts the file is a :class:`SpecError`.
    - ``trajectory.v_max``, ``a_max``: ``METRIC_VEHICLE`` for flows in metres, else
      ``ANALYTIC``'s.
    - ``trajectory.start``, ``goal``: the analytic defaults where they lie in the domain;
      for gridded flows the water cells nearest the middles of the two short ends (a
      cell's neighbours must be water too when there are such cells).

    Calling it again on a filled spec changes nothing.
    """
    notes: list[str] = []
    metric = getattr(flow, "units", "domain") == "m"
    _fit_geo(spec, flow, metric, notes)
    t = spec.trajectory
    vehicle = METRIC_VEHICLE if metric else ANALYTIC
    unit = {"v_max": "m/s", "a_max": "m/s^2"} if metric else {"v_max": "", "a_max": ""}
    for key in ("v_max", "a_max"):
        if getattr(t, key) is None:
            setattr(t, key, float(vehicle[key]))
            what = "flows in metres" if metric else "the analytic flows"
            notes.append(f"trajectory.{key} = {vehicle[key]:g} {unit[key]} (default for {what})")
    if t.start is None or t.goal is None:
        start, goal, how = _ends(flow)
        frame = spec.geo
        for key, point in (("start", start), ("goal", goal)):
            if getattr(t, key) is not None:
                continue
            setattr(t, key, [float(point[0]), float(point[1])])
            where = ""
            if getattr(flow, "frame", None) is not None:
                lat, lon = frame.domain_to_geodetic(point[0], point[1])
                where = f", lat {float(lat):.5f} lon {float(lon):.5f}"
            notes.append(f"trajectory.{key} = ({point[0]:.6g}, {point[1]:.6g}){where}: {how[key]}")
    return notes


def fitted(spec: Any, flow: FlowField | None = None) -> Any:
    """A copy of ``spec`` with :func:`fit_to_flow` applied (the flow loaded if not given)."""
    out = copy.deepcopy(spec)
    fit_to_flow(out, flow if flow is not None else spec.flow.open())
    return out


def _fit_geo(spec: Any, flow: FlowField, metric: bool, notes: list[str]) -> None:
    frame: GeoFrame | None = getattr(flow, "frame", None)
    geo, default = spec.geo, GeoFrame()
    if frame is not None:
        if _same(geo, frame):
            return
        if not _same(geo, default):
            changed = [k for k in _GEO_KEYS if not _close(getattr(geo, k), getattr(default, k))]
            raise SpecError(
                f"geo.{changed[0]} is set, but the flow file {flow.source} gives its own "
                f"geography (origin {frame.lat:.6f}, {frame.lon:.6f}, its projection, "
                "metres and seconds); remove geo.lat, lon, length_scale, time_scale and crs "
                "from the spec (geo.alt may stay)"
            )
        spec.geo = GeoFrame(
            lat=frame.lat,
            lon=frame.lon,
            alt=geo.alt,
            length_scale=frame.length_scale,
            time_scale=frame.time_scale,
            crs=frame.crs,
        )
        notes.append(
            f"geo: from the file (origin {frame.lat:.6f}, {frame.lon:.6f}, "
            f"{_projection_name(frame.crs)}, metres and seconds)"
        )
    elif metric and (geo.length_scale, geo.time_scale) != (1.0, 1.0):
        if (geo.length_scale, geo.time_scale) != (default.length_scale, default.time_scale):
            raise SpecError(
                f"geo.length_scale and geo.time_scale must be 1 for a flow in metres and "
                f"seconds ({flow.source}), got {geo.length_scale:g} and {geo.time_scale:g}"
            )
        spec.geo = GeoFrame(
            lat=geo.lat, lon=geo.lon, alt=geo.alt, length_scale=1.0, time_scale=1.0, crs=geo.crs
        )
        notes.append("geo: length_scale = time_scale = 1 (the flow is in metres and seconds)")


def _projection_name(crs: str) -> str:
    from pyproj import CRS

    operation = CRS.from_user_input(crs).coordinate_operation
    return (operation.method_name if operation is not None else "projected").lower()


def _same(a: GeoFrame, b: GeoFrame) -> bool:
    return all(_close(getattr(a, k), getattr(b, k)) for k in _GEO_KEYS)


def _close(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)


def _ends(flow: FlowField) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """Start and goal at the two ends of the domain's longer side, and how they were found."""
    b = flow.bounds
    valid = getattr(flow, "valid", None)
    if valid is None:
        start, goal = np.array(ANALYTIC["start"]), np.array(ANALYTIC["goal"])
        if b.contains(*start) and b.contains(*goal):
            how = "the analytic flows' default"
            return start, goal, {"start": how, "goal": how}
    along_x = b.width >= b.height
    if along_x:
        inset = END_INSET * b.width
        aims = np.array(
            [[b.xmin + inset, (b.ymin + b.ymax) / 2], [b.xmax - inset, (b.ymin + b.ymax) / 2]]
        )
        names = ("west", "east")
    else:
        inset = END_INSET * b.height
        aims = np.array(
            [[(b.xmin + b.xmax) / 2, b.ymin + inset], [(b.xmin + b.xmax) / 2, b.ymax - inset]]
        )
        names = ("south", "north")
    if valid is None:
        how = {k: f"the domain's {n} end" for k, n in zip(("start", "goal"), names, strict=True)}
        return aims[0], aims[1], how
    x, y = np.asarray(flow.x), np.asarray(flow.y)
    interior = valid.copy()
    interior[1:-1, 1:-1] &= (
        valid[:-2, 1:-1]
        & valid[2:, 1:-1]
        & valid[1:-1, :-2]
        & valid[1:-1, 2:]
        & valid[:-2, :-2]
        & valid[:-2, 2:]
        & valid[2:, :-2]
        & valid[2:, 2:]
    )
    interior[[0, -1], :] = False
    interior[:, [0, -1]] = False
    cells = interior if interior.any() else valid
    iy, ix = np.nonzero(cells)
    pts = np.column_stack([x[ix], y[iy]])
    picked, how = [], {}
    for key, aim, name in zip(("start", "goal"), aims, names, strict=True):
        k = int(np.argmin(np.hypot(*(pts - aim).T)))
        picked.append(pts[k])
        margin = "water all round" if cells is interior else "water"
        how[key] = f"the {margin} cell nearest the middle of the domain's {name} end"
    return picked[0], picked[1], how
