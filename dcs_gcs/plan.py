"""The Plan: what the planner produces and every later stage consumes, saved as JSON.

A :class:`Trajectory` is a C1 cubic Hermite spline through time nodes: node ``i`` has time
``t[i]`` (flow time), position ``xy[i]`` and ground velocity ``velocity[i]`` (domain units),
and between nodes position is the cubic Hermite interpolant of those values (the basis of
:mod:`dcs_gcs.hermite`). That interpolant *is* the trajectory: costs, constraints and the
vehicle's setpoints all refer to it.

Schema: version 3 adds the plan's flow clock (``clock``: the flow's epoch, the UTC moment
of flow time 0, and ``time_scale``; with them the UTC of the start ``start_utc`` and the
plan's flow-time ``window``; see :mod:`dcs_gcs.flow.clock`). Version 2 saves the costs of an
ordering whose trajectory could not be computed as ``null``; versions 1 and 2 still load
(without an epoch: a relative-time plan), version 1's failed orderings' zero costs read as
unknown.

Reading checks every value a later stage uses (:meth:`Plan.from_dict`): types, shapes,
finite numbers, an ``order`` that is a permutation, strictly increasing times, and positions,
speeds (at the nodes and between them) and times a vehicle on Earth can have
(:data:`MAX_DISTANCE`, :data:`MAX_SPEED`, :data:`MAX_DURATION`), a flow clock whose time
scale is the spec's; an error names the file and the key. The file itself is strict JSON
(:mod:`dcs_gcs.jsonfile`); writing turns non-finite numbers into null.
"""

from __future__ import annotations

import math
import typing
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs import __version__, jsonfile
from dcs_gcs.errors import SpecError, shown
from dcs_gcs.flow.clock import FlowClock
from dcs_gcs.hermite import hermite
from dcs_gcs.spec import MAX_MAGNITUDE, MissionSpec, read_typed, type_problem

SCHEMA_VERSION = 3
#: Versions :meth:`Plan.from_dict` reads.
READABLE_VERSIONS = (1, 2, 3)
#: The farthest a plan's point may be from the geo origin (m): half the Earth's circumference.
MAX_DISTANCE = 2.0e7
#: The largest ground speed a plan may have at a node, or between two (m/s).
MAX_SPEED = 1.0e4
#: The longest a plan's trajectory may last (s): 11.6 days.
MAX_DURATION = 1.0e6
#: The most trajectory nodes a plan may have (the spec's limits give at most 1261).
MAX_NODES = 100_000


@dataclass
class Trajectory:
    """Time nodes ``t`` (N,), positions ``xy`` (N, 2), ground velocities ``velocity`` (N, 2).

    ``waypoint_nodes`` (m + 2,) are the node indices of the start, of each sensing waypoint
    in visiting order, and of the goal.
    """

    t: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    waypoint_nodes: np.ndarray

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.xy = np.asarray(self.xy, dtype=float).reshape(-1, 2)
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(-1, 2)
        self.waypoint_nodes = np.asarray(self.waypoint_nodes, dtype=int)
        n = self.t.size
        if n < 2 or self.xy.shape[0] != n or self.velocity.shape[0] != n:
            raise ValueError(
                f"trajectory needs matching t, xy, velocity with >= 2 nodes; got "
                f"{self.t.shape}, {self.xy.shape}, {self.velocity.shape}"
            )
        if not np.all(np.diff(self.t) > 0):
            raise ValueError("trajectory times must increase strictly")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position (..., 2) and ground velocity (..., 2) at times ``t`` (clamped to the span)."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        h = (self.t[k + 1] - self.t[k])[..., None]
        s = ((t - self.t[k]) / h[..., 0])[..., None]
        p0, p1 = self.xy[k], self.xy[k + 1]
        m0, m1 = self.velocity[k] * h, self.velocity[k + 1] * h
        pos = hermite(s, p0, m0, p1, m1)
        vel = hermite(s, p0, m0, p1, m1, order=1) / h
        return pos, vel

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times, positions and velocities every ``dt`` (the last node included)."""
        times = np.arange(self.t[0], self.t[-1], dt)
        times = np.append(times, self.t[-1])
        pos, vel = self.at(times)
        return times, pos, vel

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": self.t.tolist(),
            "xy": self.xy.tolist(),
            "velocity": self.velocity.tolist(),
            "waypoint_nodes": self.waypoint_nodes.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trajectory:
        return cls(data["t"], data["xy"], data["velocity"], data["waypoint_nodes"])


@dataclass(frozen=True)
class Costs:
    """The costs of a trajectory: ``D`` its duration, ``E`` the expected reconstruction
    error, ``F`` the energy, ``J = a1 D + a2 E + a3 F``; ``None`` where not known (an
    ordering without a trajectory). ``costs["J"]`` reads like ``costs.J``."""

    D: float | None = None
    E: float | None = None
    F: float | None = None
    J: float | None = None

    @classmethod
    def of(cls, value: Costs | Mapping[str, Any]) -> Costs:
        """``value`` itself, or the costs a mapping names (missing, null or non-finite:
        ``None``); other keys are an error."""
        if isinstance(value, Costs):
            return value
        unknown = set(value) - set(COST_KEYS)
        if unknown:
            raise ValueError(f"unknown cost {sorted(unknown)[0]!r}")
        return cls(**{k: _finite(value.get(k)) for k in COST_KEYS})

    def __getitem__(self, key: str) -> float | None:
        if key not in COST_KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def text(self, key: str, spec: str = ".4g") -> str:
        """One cost formatted with ``spec``; ``-`` when not known."""
        value = self[key]
        return "-" if value is None else format(value, spec)

    def line(self, keys: str = "DEFJ", spec: str = ".4g", sep: str = "  ") -> str:
        """``D 4.744  E 0.002424  F 1.623  J 8.792`` (the ``keys`` in that order)."""
        return sep.join(f"{k} {self.text(k, spec)}" for k in keys)

    @property
    def known(self) -> bool:
        """All four costs are known."""
        return all(getattr(self, k) is not None for k in COST_KEYS)

    def to_dict(self) -> dict[str, float | None]:
        return asdict(self)


COST_KEYS = tuple(f.name for f in fields(Costs))


def _finite(value: Any) -> float | None:
    """A cost as a float; None, NaN and infinities are not known."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass
class OrderingResult:
    """One waypoint ordering the planner solved: costs and solver outcome.

    ``order`` indexes :attr:`Plan.waypoints`; ``source`` is ``"search"`` or ``"shuffle"``;
    ``D``, ``E``, ``F``, ``J`` are ``None`` when no trajectory was found (saved as null);
    ``iterations`` and ``seconds`` are what its solves took (IPOPT iterations as the cap
    counts them, the initial point of each solve included); ``skipped`` the reason when a
    cap (``planner.max_seconds_per_order``, ``planner.max_iterations``) ended its solves
    (``success`` is then False).
    """

    order: list[int]
    source: str
    D: float | None
    E: float | None
    F: float | None
    J: float | None
    success: bool
    iterations: int = 0
    seconds: float = 0.0
    skipped: str | None = None

    def __post_init__(self) -> None:
        for key in COST_KEYS:
            setattr(self, key, _finite(getattr(self, key)))

    @property
    def costs(self) -> Costs:
        return Costs(self.D, self.E, self.F, self.J)

    def to_dict(self) -> dict[str, Any]:
        return {**vars(self), "order": list(map(int, self.order))}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], version: int = SCHEMA_VERSION) -> OrderingResult:
        """From :meth:`to_dict`; in a version-1 plan the zero costs of a failed ordering
        stood for unknown ones."""
        data = dict(data)
        if version == 1 and not data.get("success", False):
            data.update({k: None for k in COST_KEYS if data.get(k) == 0.0})
        return cls(**data)


@dataclass
class Plan:
    """Algorithm 1's output and all its inputs.

    ``waypoints`` (m, 2) in domain units, as selected; ``indices`` their candidate-location
    indices; ``order`` the visiting order (0-based indices into ``waypoints``); ``costs`` the
    :class:`Costs` of the chosen trajectory (a mapping is taken too); ``selection`` the waypoint
    method's report (``method``, ``error``, ``pod_floor``, ``modes``, ...); ``solver`` the
    NLP statistics; ``clock`` the flow-time <-> UTC mapping of the plan's flow (default: no
    epoch, the spec's ``geo.time_scale``).
    """

    spec: MissionSpec
    waypoints: np.ndarray
    indices: np.ndarray
    order: list[int]
    trajectory: Trajectory
    costs: Costs
    orderings: list[OrderingResult] = field(default_factory=list)
    selection: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    clock: FlowClock | None = None

    def __post_init__(self) -> None:
        self.waypoints = np.asarray(self.waypoints, dtype=float).reshape(-1, 2)
        self.indices = np.asarray(self.indices, dtype=int)
        self.costs = Costs.of(self.costs)
        if self.clock is None:
            self.clock = FlowClock(None, float(self.spec.geo.time_scale))

    @property
    def window(self) -> tuple[float, float]:
        """The flow-time span the trajectory was optimised for, ``(t0, t0 + D)``."""
        return float(self.trajectory.t[0]), float(self.trajectory.t[-1])

    @property
    def schedule(self) -> np.ndarray:
        """(m + 2,) planned flow times at the start, each sensing waypoint in visiting order,
        and the goal."""
        return self.trajectory.t[self.trajectory.waypoint_nodes].copy()

    @property
    def start_utc(self) -> str | None:
        """ISO 8601 UTC of the plan's start ``t0`` (None without an epoch)."""
        return self.clock.utc_text(self.window[0])

    @property
    def warnings(self) -> list[dict[str, Any]]:
        """Warnings about the plan's figures (the model's floor, the record, ...), each
        ``{"code", "message", "data"}`` (:mod:`dcs_gcs.reconstruct.diagnostics`; empty for
        plans saved before they existed)."""
        return list(self.selection.get("warnings", []))

    @property
    def ordered_waypoints(self) -> np.ndarray:
        """Waypoints in visiting order, (m, 2)."""
        return self.waypoints[self.order]

    @property
    def visit_numbers(self) -> np.ndarray:
        """(m,) each selected waypoint's number in visiting order, 1-based, indexed like
        :attr:`waypoints`: the number every figure, table and message gives a waypoint (its
        1-based selection index, where shown, goes alongside)."""
        numbers = np.zeros(len(self.order), dtype=int)
        numbers[np.asarray(self.order, dtype=int)] = np.arange(1, len(self.order) + 1)
        return numbers

    def order_text(self, order: list[int] | None = None) -> str:
        """An ordering (default: the plan's) as the visiting numbers of the plan's waypoints,
        ``1-2-3`` for the plan's own order."""
        numbers = self.visit_numbers
        return "-".join(str(numbers[k]) for k in (self.order if order is None else order))

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            "dcs_gcs_version": __version__,
            "spec": self.spec.to_dict(),
            "waypoints": self.waypoints.tolist(),
            "indices": self.indices.tolist(),
            "order": list(map(int, self.order)),
            "trajectory": self.trajectory.to_dict(),
            "costs": self.costs.to_dict(),
            "orderings": [o.to_dict() for o in self.orderings],
            "selection": jsonfile.plain(self.selection),
            "solver": jsonfile.plain(self.solver),
            "seconds": float(self.seconds),
            "clock": {
                **self.clock.to_dict(),
                "t0": self.window[0],
                "start_utc": self.start_utc,
                "window": list(self.window),
            },
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "plan") -> Plan:
        """Read a plan (:meth:`to_dict`'s layout), checking every value (module docstring);
        a :class:`SpecError` naming ``where`` and the key otherwise. Keys it does not know
        are ignored."""
        r = _Reader(where)
        data = r.table(data, "(file)")
        version = data.get("schema_version")
        if version not in READABLE_VERSIONS or isinstance(version, bool):
            raise SpecError(
                f"{where}: schema_version {shown(version)} is not supported "
                f"(expected one of {', '.join(map(str, READABLE_VERSIONS))})"
            )
        spec = MissionSpec.from_dict(r.need(data, "spec"), where=f"{where}: spec")
        waypoints = r.array(r.need(data, "waypoints"), "waypoints", columns=2, min_rows=1)
        m = waypoints.shape[0]
        indices = r.array(r.need(data, "indices"), "indices", kind=int, rows=m, low=0)
        order = r.permutation(r.need(data, "order"), "order", m)
        trajectory = r.trajectory(r.need(data, "trajectory"), m, spec)
        costs = r.costs(r.need(data, "costs"), "costs")
        raw_orderings = data.get("orderings", [])
        if not isinstance(raw_orderings, list):
            r.fail("orderings", "a list", raw_orderings)
        orderings = [
            r.ordering(o, f"orderings[{i}]", m, version) for i, o in enumerate(raw_orderings)
        ]
        selection = r.table(data.get("selection", {}), "selection")
        for key, shape in SELECTION_KEYS.items():
            if key in selection:
                selection[key] = r.shaped(selection[key], shape, f"selection.{key}")
        solver = r.table(data.get("solver", {}), "solver")
        seconds = r.typed(data.get("seconds", 0.0), float, "seconds")
        clock = r.clock(data["clock"], spec) if "clock" in data else None
        return cls(
            spec=spec,
            waypoints=waypoints,
            indices=indices,
            order=order,
            trajectory=trajectory,
            costs=costs,
            orderings=orderings,
            selection=selection,
            solver=solver,
            seconds=seconds,
            clock=clock,
        )

    def save(self, path: str | Path) -> None:
        """Write the plan as JSON (non-finite numbers as null), creating the parent
        directories."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        jsonfile.write(path, self.to_dict(), indent=1)

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """Read and check a plan file (strict JSON, :meth:`from_dict`)."""
        return cls.from_dict(jsonfile.read(path, SpecError), where=str(path))


def track_offset(plan: Plan, track: Any) -> tuple[np.ndarray, np.ndarray]:
    """How far a flown ``track`` (``t``, ``x``, ``y`` arrays in plan-aligned flow time and
    domain units) was from the plan: the track's times within the trajectory's span, and the
    distance in metres from each fix to the planned position at that time."""
    traj = plan.trajectory
    t = np.asarray(track.t, dtype=float)
    inside = (t >= traj.t[0]) & (t <= traj.t[-1])
    pos, _ = traj.at(t[inside])
    x, y = np.asarray(track.x, dtype=float)[inside], np.asarray(track.y, dtype=float)[inside]
    dist = np.hypot(x - pos[..., 0], y - pos[..., 1])
    return t[inside], dist * plan.spec.geo.length_scale


#: The expected error of a planned path over one time span (``planner.expected_error_summary``).
_ERROR_PART = {"total": float, "floor": float, "estimation": float, "span": list[float]}
#: Keys of a plan's ``selection`` that the front ends read, and their shapes: a type hint, an
#: object of keys (others are kept as they are), a one-item list (a list of that shape) or a
#: tuple of alternatives.
SELECTION_KEYS: dict[str, Any] = {
    "method": str,
    "error": float | None,
    "pod_floor": float | None,
    # over the record and the sampled window; a number in plans before the temporal models
    "expected_error": ({"record": _ERROR_PART, "window": _ERROR_PART}, float | None),
    "trial_errors": list[float | None] | None,
    "temporal_model": {"kind": str, "description": str, "floor": float},
    "warnings": [{"code": str, "message": str}],
}


class _Reader:
    """The checks of :meth:`Plan.from_dict`: each raises a :class:`SpecError` naming the file
    and the key."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, key: str, what: str, value: Any) -> typing.NoReturn:
        raise SpecError(f"{self.where}: {key} must be {what}, got {shown(value)}")

    def table(self, value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(key, "an object", value)
        return dict(value)

    def need(self, table: dict[str, Any], key: str, prefix: str = "") -> Any:
        if key not in table:
            raise SpecError(f"{self.where}: missing field '{prefix}{key}'")
        return table[key]

    def typed(self, value: Any, hint: Any, key: str) -> Any:
        """``value`` as type ``hint`` (:func:`dcs_gcs.spec.read_typed`: finite numbers)."""
        try:
            return read_typed(value, hint)
        except ValueError as exc:
            raise SpecError(f"{self.where}: {key}: {type_problem(exc, hint, value)}") from None

    def clock(self, value: Any, spec: MissionSpec) -> FlowClock:
        """The plan's flow clock: an ISO 8601 UTC epoch or null, the spec's time scale."""
        table = self.table(value, "clock")
        epoch = self.typed(table.get("epoch"), str | None, "clock.epoch")
        scale = self.typed(table.get("time_scale", 1.0), float, "clock.time_scale")
        source = self.typed(table.get("source", ""), str | None, "clock.source") or ""
        try:
            clock = FlowClock(epoch, scale, source)
        except ValueError as exc:
            raise SpecError(f"{self.where}: clock: {exc}") from None
        if not math.isclose(scale, spec.geo.time_scale, rel_tol=1e-9):
            raise SpecError(
                f"{self.where}: clock.time_scale {scale:g} differs from the spec's "
                f"geo.time_scale {spec.geo.time_scale:g}"
            )
        return clock

    def shaped(self, value: Any, shape: Any, key: str) -> Any:
        """``value`` of ``shape`` (see :data:`SELECTION_KEYS`), every number finite."""
        if isinstance(shape, tuple):
            for alternative in shape[:-1]:
                try:
                    return self.shaped(value, alternative, key)
                except SpecError:
                    pass
            return self.shaped(value, shape[-1], key)
        if isinstance(shape, dict):
            table = self.table(value, key)
            for name, inner in shape.items():
                table[name] = self.shaped(self.need(table, name, f"{key}."), inner, f"{key}.{name}")
            return table
        if isinstance(shape, list):
            if not isinstance(value, list):
                self.fail(key, "a list", value)
            return [self.shaped(v, shape[0], f"{key}[{i}]") for i, v in enumerate(value)]
        return self.typed(value, shape, key)

    def array(
        self,
        value: Any,
        key: str,
        *,
        columns: int | None = None,
        kind: type = float,
        rows: int | None = None,
        min_rows: int = 0,
        low: float | None = None,
    ) -> np.ndarray:
        """A list of ``kind`` (``columns`` None) or of lists of ``columns`` of them, with
        ``rows`` (or at least ``min_rows``) entries, each finite and >= ``low``."""
        what = "finite numbers" if kind is float else "integers"
        if columns is not None:
            what = f"rows of {columns} {what}"
        if rows is not None:
            what = f"a list of {rows} {what}"
        else:
            what = f"a list of at least {min_rows} {what}" if min_rows else f"a list of {what}"
        if not isinstance(value, list) or len(value) > MAX_NODES:
            self.fail(key, what, value)
        if (rows is not None and len(value) != rows) or len(value) < min_rows:
            self.fail(key, what, value)
        flat = value
        if columns is not None:
            if not all(isinstance(row, list) and len(row) == columns for row in value):
                self.fail(key, what, value)
            flat = [v for row in value for v in row]
        numbers = (int, float) if kind is float else (int,)
        if not all(type(v) in numbers for v in flat):  # bools and strings are not numbers
            self.fail(key, what, value)
        try:
            out = np.array(flat, dtype=kind)
        except OverflowError:
            self.fail(key, what, value)
        if kind is float and not np.all(np.abs(out) <= MAX_MAGNITUDE):  # NaN fails too
            self.fail(key, f"{what} of magnitude <= {MAX_MAGNITUDE:g}", value)
        if kind is int and flat and max(abs(v) for v in flat) > MAX_NODES:
            self.fail(key, f"{what} of at most {MAX_NODES}", value)
        if low is not None and out.size and out.min() < low:
            self.fail(key, f"{what}, each >= {low:g}", value)
        return out.reshape(-1, columns) if columns is not None else out

    def permutation(self, value: Any, key: str, m: int) -> list[int]:
        order = self.array(value, key, kind=int, rows=m)
        if sorted(order.tolist()) != list(range(m)):
            self.fail(key, f"a permutation of 0..{m - 1} (the waypoints' indices)", value)
        return order.tolist()

    def trajectory(self, value: Any, m: int, spec: MissionSpec) -> Trajectory:
        data = self.table(value, "trajectory")
        need = {k: self.need(data, k, "trajectory.") for k in ("t", "xy", "velocity")}
        t = self.array(need["t"], "trajectory.t", min_rows=2)
        n = t.size
        xy = self.array(need["xy"], "trajectory.xy", columns=2, rows=n)
        velocity = self.array(need["velocity"], "trajectory.velocity", columns=2, rows=n)
        if not np.all(np.diff(t) > 0):
            self.fail("trajectory.t", "strictly increasing times", need["t"])
        geo = spec.geo
        if t[-1] - t[0] > MAX_DURATION / geo.time_scale:  # divided: no overflow
            self.fail("trajectory.t", f"a span of at most {MAX_DURATION:g} s", need["t"])
        if np.abs(xy).max() > MAX_DISTANCE / geo.length_scale:
            self.fail("trajectory.xy", f"points within {MAX_DISTANCE:g} m of the origin", xy)
        if np.abs(velocity).max() > MAX_SPEED / geo.speed_scale:
            self.fail("trajectory.velocity", f"speeds of at most {MAX_SPEED:g} m/s", velocity)
        chord = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)  # between nodes: no overflow here
        if chord.max() > MAX_SPEED / geo.speed_scale:
            i = int(np.argmax(chord))
            self.fail(
                "trajectory.xy",
                f"nodes a vehicle can fly between at {MAX_SPEED:g} m/s (nodes {i} and {i + 1}: "
                f"{chord[i] * geo.speed_scale:.3g} m/s)",
                xy,
            )
        raw_nodes = self.need(data, "waypoint_nodes", "trajectory.")
        nodes = self.array(raw_nodes, "trajectory.waypoint_nodes", kind=int, rows=m + 2)
        if nodes[0] != 0 or nodes[-1] != n - 1 or np.any(np.diff(nodes) <= 0):
            self.fail(
                "trajectory.waypoint_nodes",
                f"increasing node indices from 0 to {n - 1} (start, waypoints, goal)",
                raw_nodes,
            )
        return Trajectory(t, xy, velocity, nodes)

    def costs(self, value: Any, key: str, version: int = SCHEMA_VERSION) -> Costs:
        data = self.table(value, key)
        unknown = set(data) - set(COST_KEYS)
        if unknown:
            raise SpecError(f"{self.where}: {key}: unknown cost {shown(sorted(unknown)[0])}")
        return Costs(**{k: self.typed(data.get(k), float | None, f"{key}.{k}") for k in data})

    def ordering(self, value: Any, key: str, m: int, version: int) -> OrderingResult:
        data = self.table(value, key)
        known = {f.name: f for f in fields(OrderingResult)}
        unknown = set(data) - set(known)
        if unknown:
            raise SpecError(f"{self.where}: {key}: unknown field {shown(sorted(unknown)[0])}")
        hints = typing.get_type_hints(OrderingResult)
        values: dict[str, Any] = {}
        for name, f in known.items():
            if name not in data:
                if f.default is MISSING and f.default_factory is MISSING:
                    if name not in COST_KEYS:
                        self.need(data, name, f"{key}.")
                    values[name] = None  # a missing cost is unknown
                continue
            if name == "order":
                values[name] = self.permutation(data[name], f"{key}.order", m)
            else:
                values[name] = self.typed(data[name], hints[name], f"{key}.{name}")
        return OrderingResult.from_dict(values, version)
