"""MAVLink mission items, and the conversion of a Plan into a mission (and back).

A plan's trajectory (a C1 cubic Hermite spline in domain units and flow time) becomes a list
of ``MISSION_ITEM_INT``-shaped items::

    [home]           ArduPilot only: item 0, NAV_WAYPOINT at the start, MAV_FRAME_GLOBAL
                     (ArduPilot's own frame for item 0, lat/lon * 1e7 in MISSION_ITEM_INT),
                     z = the geo origin's altitude (ArduPilot treats item 0 as home)
    [takeoff]        copters only: NAV_TAKEOFF at the start to ``spec.mission.altitude``
    start            NAV_WAYPOINT at the trajectory's first node
    DO_CHANGE_SPEED  ground speed (m/s) of the next leg
    NAV_WAYPOINT     path items about ``spec.mission.spacing`` metres apart along the spline
    ...              (a DO_CHANGE_SPEED before a leg whose speed differs by more than
                     ``speed_tolerance`` from the speed in force)
    sensing point    NAV_WAYPOINT exactly at ``plan.ordered_waypoints[k]``, hold time
                     ``spec.mission.hold_time`` s
    ...
    goal             NAV_WAYPOINT at the trajectory's last node

Positional items use ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`` (x, y = lat, lon * 1e7 as ints,
z = ``spec.mission.altitude`` metres above home), param1 the hold time, param2 the acceptance
radius ``spec.mission.acceptance_radius``, param3 0 (fly through), param4 NaN (keep yaw).

Timing: between two consecutive NAV items the vehicle flies the straight chord; the speed
set for a leg is ``chord / planned time`` of that leg, so a vehicle that holds the commanded
ground speed arrives at every item at the planned time (hold times add to that). All
conversions go through :class:`dcs_gcs.geo.GeoFrame`.

Limits, checked before any item is made (so before anything is written or sent): a mission
has at most :data:`MAX_MISSION_ITEMS` items (MISSION_COUNT is 16 bits), and
``mission.spacing`` is at least :data:`MIN_SPACING` metres.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import SpecError
from dcs_gcs.geo import GeoFrame
from dcs_gcs.plan import Plan

#: Metres a straight leg between items may go into a box to avoid (far below GPS precision:
#: a spline that touches a box has legs a rounding error inside it).
CHORD_TOLERANCE = 0.01
#: Most times one leg is split to keep clear of the boxes (each split shrinks the cut ~4x).
CHORD_SPLITS = 8
#: The most items a mission may have: MISSION_COUNT and the item seq are uint16.
MAX_MISSION_ITEMS = 65535
#: The smallest ``mission.spacing`` (m): closer path items lie within a GNSS fix's noise
#: (metres; centimetres with RTK) and a few MAVLink position steps (1e-7 deg, about 1 cm).
MIN_SPACING = 0.5

MISSION_TYPES = {
    "mission": mavlink.MAV_MISSION_TYPE_MISSION,
    "fence": mavlink.MAV_MISSION_TYPE_FENCE,
    "rally": mavlink.MAV_MISSION_TYPE_RALLY,
}

#: Frames whose x/y are latitude/longitude (int degrees * 1e7 in MISSION_ITEM_INT).
GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Frames whose altitude is absolute (AMSL), not relative to home.
ABSOLUTE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})

#: Commands whose x/y/z are a position.
POSITION_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
        mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
    }
)

# Files (QGC .plan, WPL) use the float frames. Read back, the relative and terrain frames
# become the _INT frames the missions use; MAV_FRAME_GLOBAL stays (ArduPilot's home frame).
_TO_FILE_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
_TO_WIRE_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}

_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
#: Fields compared when checking a downloaded mission against the uploaded one.
COMPARED_FIELDS = (
    "frame",
    "command",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)


@dataclass
class MissionItem:
    """One mission item, field for field a ``MISSION_ITEM_INT``.

    For global frames ``x``, ``y`` are latitude and longitude in degrees * 1e7 (ints);
    otherwise they are plain numbers. ``z`` is the altitude in metres (relative to home in
    the ``RELATIVE_ALT`` frames).
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int | float = 0
    y: int | float = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def has_position(self) -> bool:
        """Whether x/y/z are a geographic position (a NAV command in a global frame)."""
        return self.is_global and self.command in POSITION_COMMANDS

    @property
    def lat(self) -> float:
        """Latitude in degrees (global frames only)."""
        return self.x / 1e7

    @property
    def lon(self) -> float:
        """Longitude in degrees (global frames only)."""
        return self.y / 1e7

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    def file_frame(self) -> int:
        """The frame number as mission files write it (``*_INT`` frames -> float frames)."""
        return _TO_FILE_FRAME.get(self.frame, self.frame)

    @staticmethod
    def wire_frame(frame: int) -> int:
        """The frame to use on the wire for a frame read from a file (float -> ``*_INT``)."""
        return _TO_WIRE_FRAME.get(frame, frame)

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)


def same_value(name: str, a: float, b: float) -> bool:
    """Equality as the wire sees it: float fields as float32 (NaN equals NaN), x/y exact."""
    if name in _FLOAT_FIELDS:
        fa, fb = np.float32(a), np.float32(b)
        return bool(fa == fb or (np.isnan(fa) and np.isnan(fb)))
    return round(float(a)) == round(float(b))


def first_difference(
    a: MissionItem, b: MissionItem, fields_: tuple[str, ...] = COMPARED_FIELDS
) -> str | None:
    """Name of the first field in ``fields_`` where ``a`` and ``b`` differ, else None.

    ``current`` is not compared by default: vehicles report their own current item.
    """
    for name in fields_:
        if not same_value(name, getattr(a, name), getattr(b, name)):
            return name
    return None


@dataclass
class Mission:
    """Mission items plus what files and displays need to know about them.

    ``home`` is (lat, lon, alt AMSL) of the planned home (the plan's start); for
    ``autopilot == "ardupilot"`` ``items[0]`` is that home. ``sensing_seq`` are the seq
    numbers of the sensing waypoints; ``arrival`` (len(items),) the planned arrival flow
    time of each NAV item (NaN for the others, for home and for the take-off). ``fence``
    (a :class:`dcs_gcs.mission.fence.Fence`) is uploaded and exported with the mission.
    """

    items: list[MissionItem]
    home: tuple[float, float, float]
    autopilot: str = "px4"
    sensing_seq: list[int] = field(default_factory=list)
    arrival: np.ndarray | None = None
    fence: Any = None

    def __len__(self) -> int:
        return len(self.items)

    @property
    def has_home_item(self) -> bool:
        return self.autopilot == "ardupilot"

    @property
    def start_seq(self) -> int:
        """Seq of the plan's start item: after ArduPilot's home item and a take-off."""
        seq = 1 if self.has_home_item else 0
        while seq < len(self.items) and self.items[seq].command == mavlink.MAV_CMD_NAV_TAKEOFF:
            seq += 1
        return seq

    @property
    def path_items(self) -> list[MissionItem]:
        """Positional items without the ArduPilot home item."""
        skip = 1 if self.has_home_item else 0
        return [it for it in self.items[skip:] if it.has_position]

    def geodetic(self) -> np.ndarray:
        """(K, 3) lat, lon (degrees), z (metres) of :attr:`path_items`."""
        return items_to_geodetic(self.path_items)

    def domain(self, geo: GeoFrame) -> np.ndarray:
        """(K, 2) domain positions of :attr:`path_items`."""
        return items_to_domain(self.path_items, geo)


# --------------------------------------------------------------------------- plan -> items
def plan_to_mission(
    plan: Plan,
    *,
    speed_tolerance: float = 0.05,
    resolution: int = 64,
    vehicle: str | None = None,
    avoid: np.ndarray | None = None,
    where: str = "plan",
) -> Mission:
    """Turn a plan into mission items (see the module docstring for the layout).

    ``speed_tolerance``: relative speed change below which no new DO_CHANGE_SPEED item is
    emitted (0 emits one before every leg); ``resolution``: samples per spline segment used
    to measure arc length; ``vehicle`` the kind of vehicle (default ``spec.mission.vehicle``;
    ``"copter"`` gets a NAV_TAKEOFF); ``avoid`` boxes ``(K, 4)`` (domain units; default the
    spec's keep-outs) the straight legs between items must stay out of: where the spline
    hugs a box, a leg that cuts its corner is split at the spline's midpoint until it enters
    by at most :data:`CHORD_TOLERANCE` metres; ``where``: the plan's name in error messages
    (its file). Raises :class:`SpecError` for a plan whose trajectory does not pass through
    its ordered waypoints, for a ``mission.spacing`` below :data:`MIN_SPACING`, and for a
    mission of more than :data:`MAX_MISSION_ITEMS` items (before making them).
    """
    spec, traj = plan.spec, plan.trajectory
    geo, params = spec.geo, spec.mission
    if not params.spacing >= MIN_SPACING:
        raise SpecError(
            f"{where}: mission.spacing = {params.spacing:g} m is below {MIN_SPACING:g} m "
            "(path items closer than that lie within a GNSS fix's noise)"
        )
    nodes = np.asarray(traj.waypoint_nodes, dtype=int)
    sensing = plan.ordered_waypoints
    if nodes.size != sensing.shape[0] + 2:
        raise SpecError(
            f"{where}: trajectory has {nodes.size} waypoint nodes, expected "
            f"{sensing.shape[0] + 2} (start, {sensing.shape[0]} waypoints, goal)"
        )
    if np.any(np.diff(nodes) <= 0) or nodes[0] != 0 or nodes[-1] != traj.t.size - 1:
        raise SpecError(f"{where}: trajectory waypoint_nodes {nodes.tolist()} are not increasing")
    off = np.abs(traj.xy[nodes[1:-1]] - sensing).max(initial=0.0)
    if off > 1e-6:
        raise SpecError(f"{where}: trajectory misses its waypoints by {off:.3g} domain units")

    # Targets: the exact node positions (sensing waypoints from the plan itself).
    anchors = traj.xy[nodes].copy()
    anchors[1:-1] = sensing

    legs = [
        _arc(traj, nodes[leg], nodes[leg + 1], geo, resolution, where)
        for leg in range(nodes.size - 1)
    ]
    counts = [_count(s, params.spacing) for _, s in legs]
    _check_size(1 + sum(counts), params, where)  # NAV items alone, before making any

    points: list[np.ndarray] = [anchors[0]]
    times: list[float] = [float(traj.t[nodes[0]])]
    kinds: list[str] = ["start"]
    for leg, ((tau, s), count) in enumerate(zip(legs, counts, strict=True)):
        pts, taus = _densify(traj, tau, s, count, anchors[leg + 1])
        points.extend(pts)
        times.extend(taus)
        kinds.extend(["path"] * (len(pts) - 1))
        kinds.append("sensing" if leg + 1 < nodes.size - 1 else "goal")
    boxes = np.asarray(spec.planner.keep_out if avoid is None else avoid, dtype=float)
    points, times, kinds = _clear_of(traj, points, times, kinds, boxes.reshape(-1, 4), geo)
    xy = np.array(points)
    lat, lon = geo.domain_to_geodetic(xy[:, 0], xy[:, 1], params.altitude)
    north, east = geo.domain_to_ned(xy[:, 0], xy[:, 1])
    chord = np.hypot(np.diff(north), np.diff(east))
    seconds = geo.to_seconds(np.diff(times))
    speed = np.divide(chord, seconds, out=np.zeros_like(chord), where=seconds > 0)

    items: list[MissionItem] = []
    arrival: list[float] = []
    sensing_seq: list[int] = []
    home_x, home_y = _e7(lat[0]), _e7(lon[0])
    home = (home_x / 1e7, home_y / 1e7, float(geo.alt))
    if params.autopilot == "ardupilot":
        items.append(
            MissionItem(
                0,
                mavlink.MAV_FRAME_GLOBAL,
                mavlink.MAV_CMD_NAV_WAYPOINT,
                x=home_x,
                y=home_y,
                z=float(geo.alt),
            )
        )
        arrival.append(math.nan)
    if (vehicle or params.vehicle) == "copter":
        items.append(
            MissionItem(
                len(items),
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mavlink.MAV_CMD_NAV_TAKEOFF,
                param4=math.nan,  # yaw: unchanged
                x=_e7(lat[0]),
                y=_e7(lon[0]),
                z=float(params.altitude),
            )
        )
        arrival.append(math.nan)
    in_force = None
    for i, kind in enumerate(kinds):
        if i > 0 and speed[i - 1] > 0:
            v = float(speed[i - 1])
            if in_force is None or abs(v - in_force) > speed_tolerance * in_force:
                items.append(_speed_item(len(items), v))
                arrival.append(math.nan)
                in_force = v
        hold = params.hold_time if kind == "sensing" else 0.0
        if kind == "sensing":
            sensing_seq.append(len(items))
        items.append(
            MissionItem(
                len(items),
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mavlink.MAV_CMD_NAV_WAYPOINT,
                param1=float(hold),
                param2=float(params.acceptance_radius),
                param3=0.0,
                param4=math.nan,
                x=_e7(lat[i]),
                y=_e7(lon[i]),
                z=float(params.altitude),
            )
        )
        arrival.append(times[i])
    _check_size(len(items), params, where)  # with the speed items
    items[0].current = 1
    return Mission(items, home, params.autopilot, sensing_seq, np.array(arrival))


def _check_size(count: int, params, where: str) -> None:
    if count > MAX_MISSION_ITEMS:
        needed = params.spacing * count / MAX_MISSION_ITEMS
        raise SpecError(
            f"{where}: mission.spacing = {params.spacing:g} m gives {count} mission items, "
            f"more than MAVLink's {MAX_MISSION_ITEMS} (use mission.spacing >= {needed:.3g} m)"
        )


def _arc(
    traj, a: int, b: int, geo: GeoFrame, res: int, where: str
) -> tuple[np.ndarray, np.ndarray]:
    """Flow times (after node ``a`` through node ``b``, ``res`` per spline segment) and the
    arc length in metres along the leg at each."""
    tau = np.linspace(float(traj.t[a]), float(traj.t[b]), res * (b - a) + 1)
    pos, _ = traj.at(tau)
    north, east = geo.domain_to_ned(pos[:, 0], pos[:, 1])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(north), np.diff(east)))])
    if not np.isfinite(s[-1]):
        raise SpecError(f"{where}: trajectory between nodes {a} and {b} is not finite")
    return tau, s


def _count(s: np.ndarray, spacing: float) -> int:
    """Items for a leg of arc lengths ``s`` about ``spacing`` metres apart (at least one)."""
    return max(1, round(s[-1] / spacing))


def _densify(traj, tau: np.ndarray, s: np.ndarray, count: int, end: np.ndarray):
    """``count`` points along a leg (sampled at flow times ``tau`` with arc lengths ``s``)
    at equal arc-length steps, the last one ``end`` at the leg's end."""
    t_b = float(tau[-1])
    if s[-1] > 0:
        taus = np.interp(s[-1] * np.arange(1, count + 1) / count, s, tau)
    else:
        taus = np.full(count, t_b)
    taus[-1] = t_b
    pts = list(traj.at(taus)[0])
    pts[-1] = np.asarray(end, dtype=float)
    return pts, [float(t) for t in taus]


def _chord_depth(a: np.ndarray, b: np.ndarray, boxes: np.ndarray) -> float:
    """How far (domain units) the straight chord from ``a`` to ``b`` goes into ``boxes``:
    the largest, along the chord, of the depth ``min(x - xmin, xmax - x, y - ymin, ymax - y)``,
    exactly (a concave piecewise-linear function of the position along the chord: its
    maximum is at an end or where two of the four distances are equal)."""
    d = b - a
    # the four distances at s in [0, 1]: c0 + c1 * s, shape (K, 4)
    c0 = np.column_stack(
        [a[0] - boxes[:, 0], boxes[:, 1] - a[0], a[1] - boxes[:, 2], boxes[:, 3] - a[1]]
    )
    c1 = np.array([d[0], -d[0], d[1], -d[1]])[None, :].repeat(len(boxes), axis=0)
    cand = [np.zeros(len(boxes)), np.ones(len(boxes))]
    for i, j in itertools.combinations(range(4), 2):
        slope = c1[:, i] - c1[:, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            cand.append(np.clip(np.where(slope != 0, (c0[:, j] - c0[:, i]) / slope, 0.0), 0, 1))
    s = np.stack(cand, axis=1)  # (K, C)
    depth = (c0[:, None, :] + c1[:, None, :] * s[:, :, None]).min(axis=2)
    return float(max(depth.max(), 0.0))


def _clear_of(traj, points, times, kinds, boxes: np.ndarray, geo: GeoFrame):
    """Split chords that cut into ``boxes`` by more than half :data:`CHORD_TOLERANCE` at the
    spline's midpoint time (at most :data:`CHORD_SPLITS` times each)."""
    if not len(boxes):
        return points, times, kinds
    limit = 0.5 * CHORD_TOLERANCE / geo.length_scale
    out_p, out_t, out_k = [points[0]], [times[0]], [kinds[0]]
    for k in range(1, len(points)):
        pending = [(points[k], times[k], kinds[k], 0)]
        while pending:
            b, tb, kb, depth = pending[-1]
            a, ta = out_p[-1], out_t[-1]
            if depth >= CHORD_SPLITS or _chord_depth(np.asarray(a), np.asarray(b), boxes) <= limit:
                out_p.append(b)
                out_t.append(tb)
                out_k.append(kb)
                pending.pop()
                continue
            tm = 0.5 * (ta + tb)
            mid = traj.at(tm)[0]
            pending[-1] = (b, tb, kb, depth + 1)
            pending.append((mid, tm, "path", depth + 1))
    return out_p, out_t, out_k


def _speed_item(seq: int, speed: float) -> MissionItem:
    return MissionItem(
        seq,
        mavlink.MAV_FRAME_MISSION,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        param1=1.0,  # ground speed
        param2=speed,
        param3=-1.0,  # throttle unchanged
        param4=0.0,
    )


def plain_xy(frame: int, x: float, y: float) -> tuple[int | float, int | float]:
    """x/y of a non-global item read from a file: MAV_FRAME_MISSION params are ints on the
    wire (MISSION_ITEM_INT), local coordinates stay numbers."""
    if frame == mavlink.MAV_FRAME_MISSION and not (math.isnan(x) or math.isnan(y)):
        return round(x), round(y)
    return x, y


def _e7(deg: float) -> int:
    return round(float(deg) * 1e7)


# --------------------------------------------------------------------------- items -> points
def items_to_geodetic(items: list[MissionItem]) -> np.ndarray:
    """(K, 3) lat, lon (degrees) and z (metres) of the positional items, in order."""
    rows = [(it.lat, it.lon, float(it.z)) for it in items if it.has_position]
    return np.array(rows, dtype=float).reshape(-1, 3)


def items_to_domain(items: list[MissionItem], geo: GeoFrame) -> np.ndarray:
    """(K, 2) domain positions of the positional items, in order (via ``geo``)."""
    pos = [it for it in items if it.has_position]
    if not pos:
        return np.zeros((0, 2))
    lat = np.array([it.lat for it in pos])
    lon = np.array([it.lon for it in pos])
    height = np.array(
        [float(it.z) - geo.alt if it.frame in ABSOLUTE_FRAMES else float(it.z) for it in pos]
    )
    x, y = geo.geodetic_to_domain(lat, lon, height)
    return np.column_stack([x, y])
