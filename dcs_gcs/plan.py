"""The Plan: what the planner produces and every later stage consumes, saved as JSON.

A :class:`Trajectory` is a C1 cubic Hermite spline through time nodes: node ``i`` has time
``t[i]`` (flow time), position ``xy[i]`` and ground velocity ``velocity[i]`` (domain units),
and between nodes position is the cubic Hermite interpolant of those values. That
interpolant *is* the trajectory: costs, constraints and the vehicle's setpoints all refer
to it.

Schema: version 3 adds the plan's flow clock (``clock``: the flow's epoch, the UTC moment
of flow time 0, and ``time_scale``; with them the UTC of the start ``start_utc`` and the
plan's flow-time ``window``; see :mod:`dcs_gcs.flow.clock`). Version 2 saves the costs of an
ordering whose trajectory could not be computed as ``null``; versions 1 and 2 still load
(without an epoch: a relative-time plan), version 1's failed orderings' zero costs read as
unknown.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs import __version__
from dcs_gcs.errors import SpecError
from dcs_gcs.flow.clock import FlowClock
from dcs_gcs.spec import MissionSpec

SCHEMA_VERSION = 3
#: Versions :meth:`Plan.from_dict` reads.
READABLE_VERSIONS = (1, 2, 3)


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
        s2, s3 = s * s, s * s * s
        pos = (
            (2 * s3 - 3 * s2 + 1) * p0
            + (s3 - 2 * s2 + s) * m0
            + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * m1
        )
        vel = (
            (6 * s2 - 6 * s) * p0
            + (3 * s2 - 4 * s + 1) * m0
            + (-6 * s2 + 6 * s) * p1
            + (3 * s2 - 2 * s) * m1
        ) / h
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
    ``D``, ``E``, ``F``, ``J`` are ``None`` when no trajectory was found (saved as null).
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
            "selection": _jsonable(self.selection),
            "solver": _jsonable(self.solver),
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
        if not isinstance(data, dict):
            raise SpecError(f"{where}: expected a JSON object")
        version = data.get("schema_version")
        if version not in READABLE_VERSIONS or isinstance(version, bool):
            raise SpecError(
                f"{where}: schema_version {version!r} is not supported "
                f"(expected one of {', '.join(map(str, READABLE_VERSIONS))})"
            )
        try:
            plan = cls(
                spec=MissionSpec.from_dict(data["spec"], where=f"{where}: spec"),
                waypoints=data["waypoints"],
                indices=data["indices"],
                order=[int(i) for i in data["order"]],
                trajectory=Trajectory.from_dict(data["trajectory"]),
                costs=Costs.of(data["costs"]),
                orderings=[OrderingResult.from_dict(o, version) for o in data.get("orderings", [])],
                selection=data.get("selection", {}),
                solver=data.get("solver", {}),
                seconds=float(data.get("seconds", 0.0)),
                clock=FlowClock.from_dict(data["clock"]) if "clock" in data else None,
            )
        except KeyError as exc:
            raise SpecError(f"{where}: missing field {exc}") from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise SpecError(f"{where}: malformed plan ({exc})") from None
        if not math.isclose(plan.clock.time_scale, plan.spec.geo.time_scale, rel_tol=1e-9):
            raise SpecError(
                f"{where}: clock.time_scale {plan.clock.time_scale:g} differs from the spec's "
                f"geo.time_scale {plan.spec.geo.time_scale:g}"
            )
        return plan

    def save(self, path: str | Path) -> None:
        """Write the plan as JSON, creating the parent directories."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1), encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SpecError(f"{path}: no such file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SpecError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))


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


def _jsonable(value: Any) -> Any:
    """Numpy scalars and arrays inside nested dicts/lists as plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
