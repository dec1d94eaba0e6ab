"""Mission specs: the inputs of a plan, read from and written to TOML.

A spec has five tables, every key optional (defaults below)::

    [flow]        source = "double-gyre" | "path/to/file.npz|.nc" | "files_*.nc"; A, epsilon,
                  omega; for NetCDF files: depth, depth_method, time, bbox, length_units,
                  time_units, velocity_units, velocity, velocity_axes, stagger, resolution,
                  load
    [planner]     m, method, c1, c2, ordering, modes, noise, seed, keep_out
    [trajectory]  start, goal, v_max, a_max, rest_at_ends, weights = [a1, a2, a3], t0,
                  speed_limit, nodes
    [geo]         lat, lon, alt, length_scale, time_scale, crs
    [mission]     altitude, acceptance_radius, hold_time, spacing, autopilot, vehicle,
                  confirm, fence, fence_margin, fence_vertices, start_tolerance

Each key is a dataclass field: its type hint is the type a file must give (``int``, ``float``
(an integer is taken as a number), ``bool``, ``str``, ``list[float]``, ``list[list[float]]``,
``X | None``), and its :func:`rule` (field metadata) the condition the value must meet, checked
by :meth:`MissionSpec.validate`. A new key is one field with a hint and, where needed, a rule.

Errors name the file and the key: ``spec.toml: planner.m must be an integer >= 1, got 0``
(a rule) or ``spec.toml: planner.m: expected an integer, got 'x'`` (the type).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from dcs_gcs.errors import SpecError
from dcs_gcs.flow.options import CHECKS, LoadOptions
from dcs_gcs.geo import GeoFrame

METHODS = ("optimal", "qr", "cs", "random")
ORDERINGS = ("search", "shuffle")
SPEED_LIMITS = ("relative", "ground")
AUTOPILOTS = ("px4", "ardupilot")
VEHICLES = ("boat", "rover", "copter", "sub")


@dataclass(frozen=True)
class Rule:
    """A field's condition: ``ok(value)`` must hold (for each item with ``each``), else the
    error says the key "must be ``what``"."""

    what: str
    ok: Callable[[Any], bool]
    each: bool = False


def rule(what: str, ok: Callable[[Any], bool], *, each: bool = False) -> dict[str, Rule]:
    """Field metadata: ``field(default=5, metadata=rule("an integer >= 1", lambda v: v >= 1))``."""
    return {"rule": Rule(what, ok, each)}


def _one_of(choices: tuple[str, ...]) -> dict[str, Rule]:
    return rule(f"one of {choices}", lambda v: v in choices)


def _at_least(low: int) -> dict[str, Rule]:
    return rule(f"an integer >= {low}", lambda v: v >= low)


_POSITIVE = rule("a number > 0", lambda v: v > 0)
_NON_NEGATIVE = rule("a number >= 0", lambda v: v >= 0)
_POINT = rule("[x, y]", lambda v: len(v) == 2)


def _option(key: str) -> dict[str, Rule]:
    """The rule of a flow file key: the loader's own check (:data:`flow.options.CHECKS`)."""
    what, ok = CHECKS[key]
    return rule(what, ok)


@dataclass
class FlowSpec:
    """Where the flow comes from; A/epsilon/omega override the double gyre's defaults.

    The other keys tell the NetCDF loader what a file does not say or what part of it to
    use (:class:`dcs_gcs.flow.options.LoadOptions`): ``depth`` metres below the surface
    (``depth_method`` ``"nearest"`` level or ``"interpolate"``; default the surface),
    ``time = ["START", "END"]`` a UTC window, ``bbox = [lon0, lon1, lat0, lat1]``,
    ``length_units`` / ``time_units`` / ``velocity_units`` for missing or wrong units,
    ``velocity = ["U", "V"]`` the variable names, ``velocity_axes`` ``"east-north"`` or
    ``"grid"``, ``stagger`` ``"c"`` / ``"none"``, ``resolution`` metres of the regridded
    grid (0: the data's), ``load`` ``"auto"`` / ``"eager"`` / ``"lazy"`` (dask).
    """

    source: str = "double-gyre"
    A: float | None = None
    epsilon: float | None = None
    omega: float | None = None
    depth: float | None = field(default=None, metadata=_option("depth"))
    depth_method: str = field(default="nearest", metadata=_option("depth_method"))
    time: list[str] = field(default_factory=list, metadata=_option("time"))
    bbox: list[float] = field(default_factory=list, metadata=_option("bbox"))
    length_units: str = ""
    time_units: str = ""
    velocity_units: str = ""
    velocity: list[str] = field(default_factory=list, metadata=_option("velocity"))
    velocity_axes: str = field(default="auto", metadata=_option("velocity_axes"))
    stagger: str = field(default="auto", metadata=_option("stagger"))
    resolution: float = field(default=0.0, metadata=_option("resolution"))
    load: str = field(default="auto", metadata=_option("load"))

    def double_gyre_params(self) -> dict[str, float]:
        return {
            k: getattr(self, k) for k in ("A", "epsilon", "omega") if getattr(self, k) is not None
        }

    def file_options(self) -> dict[str, Any]:
        """The NetCDF loader options that differ from their defaults (lists as tuples)."""
        out = {}
        for f in dataclasses.fields(LoadOptions):
            value = getattr(self, f.name)
            value = tuple(value) if isinstance(value, list) else value
            if value != getattr(LoadOptions(), f.name):
                out[f.name] = value
        return out

    def load_params(self) -> dict[str, Any]:
        """Keyword arguments of :func:`dcs_gcs.flow.load_flow` for this table: the double
        gyre's parameters and the file options that are set."""
        return {**self.double_gyre_params(), **self.file_options()}

    def open(self):
        """The flow this table describes (:func:`dcs_gcs.flow.load_flow`)."""
        from dcs_gcs.flow import load_flow

        return load_flow(self.source, **self.load_params())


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

    m: int = field(default=5, metadata=_at_least(1))
    method: str = field(default="optimal", metadata=_one_of(METHODS))
    c1: int = field(default=20, metadata=_at_least(1))
    c2: int = field(default=7, metadata=_at_least(1))
    ordering: str = field(default="search", metadata=_one_of(ORDERINGS))
    candidates: int = field(default=3, metadata=_at_least(1))
    modes: int = field(default=0, metadata=_at_least(0))
    noise: float = field(default=0.0, metadata=_NON_NEGATIVE)
    seed: int = 0
    keep_out: list[list[float]] = field(
        default_factory=list,
        metadata=rule(
            "[xmin, xmax, ymin, ymax] with min < max",
            lambda b: len(b) == 4 and b[0] < b[1] and b[2] < b[3],
            each=True,
        ),
    )


@dataclass
class TrajectorySpec:
    """Trajectory problem: start g1, goal g2, vehicle limits, cost weights J = a1 D + a2 E + a3 F.

    ``t0`` is the start time in flow time; ``speed_limit`` bounds the speed ``v_max``
    relative to the water (``relative``, the paper's) or over ground (``ground``); ``nodes``
    node intervals per segment (between consecutive waypoints).

    ``a_max`` is the vehicle's largest acceleration over ground, in domain units per
    flow-time unit squared: ``a[m/s^2] = a_max * length_scale / time_scale**2`` (the geo
    frame's scales). For flows in metres and seconds (flow files with units) ``v_max`` is
    in m/s and ``a_max`` in m/s^2.

    ``start``, ``goal``, ``v_max`` and ``a_max`` left out (None) fit the flow
    (:func:`dcs_gcs.flow.defaults.fit_to_flow`): the analytic flows' (0.1, 0.1), (1.9, 0.9),
    0.7 and 2.0 (2 m/s^2 with the default 100 m and 10 s per unit); for a flow file, water
    cells at the two ends of its domain and a 2 m/s, 0.5 m/s^2 vehicle.
    ``rest_at_ends``: the vehicle starts at rest at g1 and ends at rest at g2 (ground
    velocity zero there), as a real vehicle waiting at the start does. The paper has
    neither constraint (``missions/paper.toml`` relaxes both).

    The default weights make the three terms comparable on the default mission (D about 8,
    F about 4, E about 1.5e-3 with 1 % noise): time first, energy shapes the path, and
    ``a2 = 1000`` lets information trade against a few percent of time.
    """

    start: list[float] | None = field(default=None, metadata=_POINT)
    goal: list[float] | None = field(default=None, metadata=_POINT)
    v_max: float | None = field(default=None, metadata=_POSITIVE)
    a_max: float | None = field(
        default=None, metadata=rule("a number > 0", lambda v: math.isfinite(v) and v > 0)
    )
    rest_at_ends: bool = True
    weights: list[float] = field(
        default_factory=lambda: [1.0, 1000.0, 1.0],
        metadata=rule(
            "[a1, a2, a3], non-negative, not all zero",
            lambda w: len(w) == 3 and all(x >= 0 for x in w) and any(w),
        ),
    )
    t0: float = 0.0
    speed_limit: str = field(default="relative", metadata=_one_of(SPEED_LIMITS))
    nodes: int = field(default=10, metadata=_at_least(2))


@dataclass
class MissionParams:
    """How a plan becomes a MAVLink mission.

    ``altitude`` metres above home; ``acceptance_radius`` metres; ``hold_time`` seconds at
    each sensing waypoint; ``spacing`` metres between densified path items; ``autopilot``
    decides mission conventions (ArduPilot's item 0 is home); ``vehicle`` the kind of
    vehicle (a copter's mission begins with NAV_TAKEOFF to ``altitude``; a connected
    vehicle's own HEARTBEAT type decides when flying).

    Safety: ``confirm`` (default true) makes ``dcs-gcs fly`` ask before it uploads and
    arms (false, or ``--yes``, for scripted use); ``fence`` uploads the geofence with the
    mission (:mod:`dcs_gcs.mission.fence`): the domain grown by ``fence_margin`` metres,
    the keep-out boxes, and the land of a gridded flow in at most ``fence_vertices``
    polygon vertices.

    ``start_tolerance`` (seconds, default 5): how far the vehicle's flow time at the start
    may be from the plan's ``t0`` (``fly``, the TUI's go key and ``dcs fly`` refuse beyond
    it and offer to wait for the scheduled start or to re-time the plan).
    """

    altitude: float = 10.0
    acceptance_radius: float = field(default=2.0, metadata=_POSITIVE)
    hold_time: float = field(default=0.0, metadata=_NON_NEGATIVE)
    spacing: float = field(default=10.0, metadata=_POSITIVE)
    autopilot: str = field(default="px4", metadata=_one_of(AUTOPILOTS))
    vehicle: str = field(default="boat", metadata=_one_of(VEHICLES))
    confirm: bool = True
    fence: bool = True
    fence_margin: float = field(
        default=5.0, metadata=rule("a number >= 0 (metres)", lambda v: math.isfinite(v) and v >= 0)
    )
    fence_vertices: int = field(default=64, metadata=_at_least(3))
    start_tolerance: float = field(
        default=5.0, metadata=rule("a number >= 0 (seconds)", lambda v: math.isfinite(v) and v >= 0)
    )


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
        """Raise :class:`SpecError` naming the first value that does not have its field's type
        or break its field's :func:`rule`."""
        for section in _SECTIONS:
            table = getattr(self, section)
            hints = _hints(type(table))
            for f in dataclasses.fields(table):
                _check(getattr(table, f.name), hints[f.name], f, f"{section}.{f.name}", where)
        from dcs_gcs.flow.io import BUILTIN_FLOWS

        options = self.flow.file_options()
        if options and self.flow.source in BUILTIN_FLOWS:
            raise SpecError(
                f"{where}: flow.{sorted(options)[0]} applies to flow files only (source is "
                f"{self.flow.source!r})"
            )


_SECTIONS: dict[str, type] = {
    "flow": FlowSpec,
    "planner": PlannerSpec,
    "trajectory": TrajectorySpec,
    "geo": GeoFrame,
    "mission": MissionParams,
}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _hints(kind: type) -> dict[str, Any]:
    return typing.get_type_hints(kind)


def _optional(hint: Any) -> tuple[Any, bool]:
    """``(X, True)`` for ``X | None``, else ``(hint, False)``."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return hint, False


_PLURAL = {
    "a number": "numbers",
    "an integer": "integers",
    "a string": "strings",
    "true or false": "booleans",
}


def _describe(hint: Any) -> str:
    """What a value of type ``hint`` is, in an error message."""
    hint, _ = _optional(hint)
    if typing.get_origin(hint) is list:
        inner = _describe(typing.get_args(hint)[0])
        return "a list of " + _PLURAL.get(inner, inner.replace("a list", "lists"))
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if hint not in names:
        raise TypeError(f"spec fields of type {hint!r} are not supported")
    return names[hint]


def _read(value: Any, hint: Any) -> Any:
    """``value`` (from TOML) as type ``hint``: numbers as floats; raises ValueError if it is
    not of that type."""
    hint, optional = _optional(hint)
    if value is None and optional:
        return None
    if typing.get_origin(hint) is list:
        if not isinstance(value, list):
            raise ValueError
        return [_read(item, typing.get_args(hint)[0]) for item in value]
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = _is_int(value)
    elif hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif hint is str:
        ok = isinstance(value, str)
    else:
        raise TypeError(f"spec fields of type {hint!r} are not supported")
    if not ok:
        raise ValueError
    return value


def _check(value: Any, hint: Any, f: dataclasses.Field, key: str, where: str) -> None:
    """The field's type, then its rule; a :class:`SpecError` naming ``key`` if broken."""
    found: Rule | None = f.metadata.get("rule")
    what = found.what if found else _describe(hint)
    try:
        _read(value, hint)
    except ValueError:
        raise SpecError(f"{where}: {key} must be {what}, got {value!r}") from None
    if found is None or value is None:
        return
    items = list(enumerate(value)) if found.each else [(None, value)]
    for i, item in items:
        if not found.ok(item):
            name = key if i is None else f"{key}[{i}]"
            raise SpecError(f"{where}: {name} must be {what}, got {item!r}")


def _build(kind: type, table: Any, where: str):
    """Instantiate dataclass ``kind`` from a TOML table; each value must have the type of its
    field's hint."""
    if not isinstance(table, dict):
        raise SpecError(f"{where}: expected a table, got {table!r}")
    hints = _hints(kind)
    unknown = set(table) - {f.name for f in dataclasses.fields(kind)}
    if unknown:
        raise SpecError(f"{where}.{sorted(unknown)[0]}: unknown key")
    values = {}
    for name, value in table.items():
        try:
            values[name] = _read(value, hints[name])
        except ValueError:
            raise SpecError(
                f"{where}.{name}: expected {_describe(hints[name])}, got {value!r}"
            ) from None
    try:
        return kind(**values)
    except ValueError as exc:  # GeoFrame's own checks
        raise SpecError(f"{where}: {exc}") from None
