"""Mission specs: the inputs of a plan, read from and written to TOML.

A spec has five tables, every key optional (defaults below)::

    [flow]        source = "double-gyre" | "path/to/file.npz|.nc"; A, epsilon, omega
    [planner]     m, method, c1, c2, ordering, modes, noise, seed, keep_out
    [trajectory]  start, goal, v_max, a_max, rest_at_ends, weights = [a1, a2, a3], t0,
                  speed_limit, nodes
    [geo]         lat, lon, alt, length_scale, time_scale
    [mission]     altitude, acceptance_radius, hold_time, spacing, autopilot

Errors name the file and the key: ``spec.toml: planner.m must be an integer >= 1, got 'x'``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from dcs_gcs.errors import SpecError
from dcs_gcs.geo import GeoFrame

METHODS = ("optimal", "qr", "cs", "random")
ORDERINGS = ("search", "shuffle")
SPEED_LIMITS = ("relative", "ground")
AUTOPILOTS = ("px4", "ardupilot")


@dataclass
class FlowSpec:
    """Where the flow comes from; A/epsilon/omega override the double gyre's defaults."""

    source: str = "double-gyre"
    A: float | None = None
    epsilon: float | None = None
    omega: float | None = None

    def double_gyre_params(self) -> dict[str, float]:
        return {
            k: getattr(self, k) for k in ("A", "epsilon", "omega") if getattr(self, k) is not None
        }


@dataclass
class PlannerSpec:
    """Algorithm 1's parameters.

    ``m`` waypoints chosen by ``method`` (best of ``c1`` trials for the randomised methods);
    ``c2`` random orderings tried, plus, when ``ordering = "search"``, the ``candidates``
    best orderings of the flow-aware search (see :mod:`dcs_gcs.ordering`); ``modes`` POD
    modes used (0: automatic, 2m); ``noise`` measurement sigma used in scoring and in the
    E term (0: E assumes 1 % of the flow's RMS velocity); ``keep_out`` rectangles
    ``[xmin, xmax, ymin, ymax]`` no waypoint or path may enter.
    """

    m: int = 5
    method: str = "optimal"
    c1: int = 20
    c2: int = 7
    ordering: str = "search"
    candidates: int = 3
    modes: int = 0
    noise: float = 0.0
    seed: int = 0
    keep_out: list[list[float]] = field(default_factory=list)


@dataclass
class TrajectorySpec:
    """Trajectory problem: start g1, goal g2, vehicle limits, cost weights J = a1 D + a2 E + a3 F.

    ``t0`` is the start time in flow time; ``speed_limit`` bounds the speed ``v_max``
    relative to the water (``relative``, the paper's) or over ground (``ground``); ``nodes``
    node intervals per segment (between consecutive waypoints).

    ``a_max`` is the vehicle's largest acceleration over ground, in domain units per
    flow-time unit squared: ``a[m/s^2] = a_max * length_scale / time_scale**2`` (the geo
    frame's scales); the default 2.0 is 2 m/s^2 with the default 100 m and 10 s per unit.
    ``rest_at_ends``: the vehicle starts at rest at g1 and ends at rest at g2 (ground
    velocity zero there), as a real vehicle waiting at the start does. The paper has
    neither constraint (``missions/paper.toml`` relaxes both).

    The default weights make the three terms comparable on the default mission (D about 8,
    F about 4, E about 1.5e-3 with 1 % noise): time first, energy shapes the path, and
    ``a2 = 1000`` lets information trade against a few percent of time.
    """

    start: list[float] = field(default_factory=lambda: [0.1, 0.1])
    goal: list[float] = field(default_factory=lambda: [1.9, 0.9])
    v_max: float = 0.7
    a_max: float = 2.0
    rest_at_ends: bool = True
    weights: list[float] = field(default_factory=lambda: [1.0, 1000.0, 1.0])
    t0: float = 0.0
    speed_limit: str = "relative"
    nodes: int = 10


@dataclass
class MissionParams:
    """How a plan becomes a MAVLink mission.

    ``altitude`` metres above home; ``acceptance_radius`` metres; ``hold_time`` seconds at
    each sensing waypoint; ``spacing`` metres between densified path items; ``autopilot``
    decides mission conventions (ArduPilot's item 0 is home).
    """

    altitude: float = 10.0
    acceptance_radius: float = 2.0
    hold_time: float = 0.0
    spacing: float = 10.0
    autopilot: str = "px4"


@dataclass
class MissionSpec:
    """Everything a plan is computed from."""

    name: str = "mission"
    flow: FlowSpec = field(default_factory=FlowSpec)
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    geo: GeoFrame = field(default_factory=GeoFrame)
    mission: MissionParams = field(default_factory=MissionParams)

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name}
        for section in _SECTIONS:
            value = dataclasses.asdict(getattr(self, section))
            out[section] = {k: v for k, v in value.items() if v is not None}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "spec") -> MissionSpec:
        """Build and validate a spec; errors name ``where`` and the key."""
        if not isinstance(data, dict):
            raise SpecError(f"{where}: expected a table, got {type(data).__name__}")
        unknown = set(data) - {"name", *_SECTIONS}
        if unknown:
            raise SpecError(f"{where}: unknown key '{sorted(unknown)[0]}'")
        kwargs: dict[str, Any] = {"name": str(data.get("name", "mission"))}
        for section, kind in _SECTIONS.items():
            kwargs[section] = _build(kind, data.get(section, {}), f"{where}: {section}")
        spec = cls(**kwargs)
        spec.validate(where)
        return spec

    @classmethod
    def load(cls, path: str | Path) -> MissionSpec:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SpecError(f"{path}: no such file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise SpecError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data, where=str(path))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(tomli_w.dumps(self.to_dict()), encoding="utf-8")

    # ---------------------------------------------------------------- validation
    def validate(self, where: str = "spec") -> None:
        """Raise :class:`SpecError` naming the first bad value."""
        p, t, m = self.planner, self.trajectory, self.mission

        def need(ok: bool, key: str, what: str, value: Any) -> None:
            if not ok:
                raise SpecError(f"{where}: {key} must be {what}, got {value!r}")

        need(_is_int(p.m) and p.m >= 1, "planner.m", "an integer >= 1", p.m)
        need(p.method in METHODS, "planner.method", f"one of {METHODS}", p.method)
        need(_is_int(p.c1) and p.c1 >= 1, "planner.c1", "an integer >= 1", p.c1)
        need(_is_int(p.c2) and p.c2 >= 1, "planner.c2", "an integer >= 1", p.c2)
        need(p.ordering in ORDERINGS, "planner.ordering", f"one of {ORDERINGS}", p.ordering)
        need(
            _is_int(p.candidates) and p.candidates >= 1,
            "planner.candidates",
            "an integer >= 1",
            p.candidates,
        )
        need(_is_int(p.modes) and p.modes >= 0, "planner.modes", "an integer >= 0", p.modes)
        need(p.noise >= 0, "planner.noise", "a number >= 0", p.noise)
        need(_is_int(p.seed), "planner.seed", "an integer", p.seed)
        for i, box in enumerate(p.keep_out):
            need(
                len(box) == 4 and box[0] < box[1] and box[2] < box[3],
                f"planner.keep_out[{i}]",
                "[xmin, xmax, ymin, ymax] with min < max",
                box,
            )
        for key in ("start", "goal"):
            value = getattr(t, key)
            need(len(value) == 2, f"trajectory.{key}", "[x, y]", value)
        need(t.v_max > 0, "trajectory.v_max", "a number > 0", t.v_max)
        need(math.isfinite(t.a_max) and t.a_max > 0, "trajectory.a_max", "a number > 0", t.a_max)
        need(
            isinstance(t.rest_at_ends, bool),
            "trajectory.rest_at_ends",
            "true or false",
            t.rest_at_ends,
        )
        need(
            len(t.weights) == 3 and all(w >= 0 for w in t.weights) and any(t.weights),
            "trajectory.weights",
            "[a1, a2, a3], non-negative, not all zero",
            t.weights,
        )
        need(
            t.speed_limit in SPEED_LIMITS,
            "trajectory.speed_limit",
            f"one of {SPEED_LIMITS}",
            t.speed_limit,
        )
        need(_is_int(t.nodes) and t.nodes >= 2, "trajectory.nodes", "an integer >= 2", t.nodes)
        need(
            m.acceptance_radius > 0,
            "mission.acceptance_radius",
            "a number > 0",
            m.acceptance_radius,
        )
        need(m.hold_time >= 0, "mission.hold_time", "a number >= 0", m.hold_time)
        need(m.spacing > 0, "mission.spacing", "a number > 0", m.spacing)
        need(m.autopilot in AUTOPILOTS, "mission.autopilot", f"one of {AUTOPILOTS}", m.autopilot)


_SECTIONS: dict[str, type] = {
    "flow": FlowSpec,
    "planner": PlannerSpec,
    "trajectory": TrajectorySpec,
    "geo": GeoFrame,
    "mission": MissionParams,
}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _build(kind: type, table: Any, where: str):
    """Instantiate dataclass ``kind`` from a TOML table, checking keys and value types."""
    if not isinstance(table, dict):
        raise SpecError(f"{where}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(kind)}
    unknown = set(table) - set(fields)
    if unknown:
        raise SpecError(f"{where}.{sorted(unknown)[0]}: unknown key")
    values = {}
    for name, value in table.items():
        default = getattr(kind(), name)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise SpecError(f"{where}.{name}: expected true or false, got {value!r}")
        elif isinstance(default, float) or (default is None and name in ("A", "epsilon", "omega")):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise SpecError(f"{where}.{name}: expected a number, got {value!r}")
            value = float(value)
        elif isinstance(default, str) and not isinstance(value, str):
            raise SpecError(f"{where}.{name}: expected a string, got {value!r}")
        elif isinstance(default, int) and not _is_int(value):
            raise SpecError(f"{where}.{name}: expected an integer, got {value!r}")
        elif isinstance(default, list):
            if not isinstance(value, list):
                raise SpecError(f"{where}.{name}: expected a list, got {value!r}")
            value = _numbers(value, f"{where}.{name}")
        values[name] = value
    try:
        return kind(**values)
    except ValueError as exc:  # GeoFrame's own checks
        raise SpecError(f"{where}: {exc}") from None


def _numbers(value: list, where: str) -> list:
    """A list of numbers (or of lists of numbers), as floats."""
    out = []
    for item in value:
        if isinstance(item, list):
            out.append(_numbers(item, where))
        elif isinstance(item, int | float) and not isinstance(item, bool):
            out.append(float(item))
        else:
            raise SpecError(f"{where}: expected numbers, got {item!r}")
    return out
