"""Mission specs: the inputs of a plan, read from and written to TOML.

A spec has five tables, every key optional (defaults below)::

    [flow]        source = "double-gyre" | "path/to/file.npz|.nc" | "files_*.nc"; A, epsilon,
                  omega, period; for NetCDF files: depth, depth_method, time, bbox, length_units,
                  time_units, velocity_units, velocity, velocity_axes, stagger, resolution,
                  load
    [planner]     m, method, c1, c2, ordering, modes, noise, seed, keep_out,
                  max_seconds_per_order, max_iterations
    [trajectory]  start, goal, v_max, a_max, rest_at_ends, weights = [a1, a2, a3], t0,
                  speed_limit, nodes
    [geo]         lat, lon, alt, length_scale, time_scale, crs
    [mission]     altitude, acceptance_radius, hold_time, spacing, autopilot, vehicle,
                  confirm, fence, fence_margin, fence_vertices, start_tolerance

Each key is a dataclass field: its type hint is the type a file must give (``int``, ``float``
(an integer is taken as a number), ``bool``, ``str``, ``list[float]``, ``list[list[float]]``,
``X | None``), and its :func:`rule` (field metadata) the condition the value must meet, checked
by :meth:`MissionSpec.validate`. A new key is one field with a hint and, where needed, a rule.

Numbers are finite (TOML's ``nan`` and ``inf`` are refused), strings hold no control
characters, and the counts that set a plan's time and memory have upper limits
(:data:`LIMITS`; the README's "Bounds on inputs" gives what each costs). A spec file is at
most :data:`MAX_FILE_BYTES`.

Errors name the file and the key: ``spec.toml: planner.m must be an integer from 1 to 20,
got 0`` (a rule) or ``spec.toml: planner.m: expected an integer, got 'x'`` (the type); a value
shows cut short (:func:`dcs_gcs.errors.shown`), however large or deep.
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

from dcs_gcs.errors import SpecError, shown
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


def _count(low: int, key: str) -> dict[str, Rule]:
    """An integer from ``low`` to ``LIMITS[key]``."""
    high = LIMITS[key]
    return rule(f"an integer from {low} to {high}", lambda v: low <= v <= high)


def _between(low: float, high: float, unit: str = "") -> dict[str, Rule]:
    unit = f" {unit}" if unit else ""
    return rule(f"a number from {low:g} to {high:g}{unit}", lambda v: low <= v <= high)


#: Upper limits of the counts that set a plan's time and memory (README, "Bounds on
#: inputs"): ``m`` waypoints, ``c1`` trials, ``c2`` shuffles, ``candidates`` of the search,
#: ``modes`` POD modes, ``nodes`` per segment, ``keep_out`` boxes, ``nlp_nodes`` the NLP's
#: size ``(m + 1) * nodes`` (one ordering's solve time grows as its square), and
#: ``fence_vertices`` the geofence's polygon vertices.
LIMITS = {
    "m": 20,
    "c1": 1000,
    "c2": 100,
    "candidates": 20,
    "modes": 100,
    "nodes": 40,
    "keep_out": 20,
    "nlp_nodes": 200,
    "fence_vertices": 1000,
}
#: The fastest and the most accelerating vehicle a spec may describe (m/s, m/s^2), in
#: metres and seconds through the geo frame's scales.
MAX_VEHICLE = {"v_max": 1000.0, "a_max": 1000.0}
#: The slowest and the least accelerating (m/s, m/s^2): below, times overflow or divide by
#: zero (a v_max of 5e-324 did), and no vehicle is that slow.
MIN_VEHICLE = {"v_max": 1e-3, "a_max": 1e-6}
#: ``planner.c2``: the search alone supplies orderings with ``c2 = 0``.
C2_RULE = f"an integer from 1 to {LIMITS['c2']} (or 0 with ordering = 'search')"
#: Smallest ``mission.spacing`` (m): closer path items lie within a GNSS fix's noise.
MIN_SPACING = 0.5
#: The default ``planner.keep_out_margin`` in acceptance radii: one for the corner a vehicle
#: cuts when it turns to the next item within the acceptance radius of the current one, one
#: for its tracking error (of the order of the radius its operator gives it).
KEEP_OUT_MARGIN_RADII = 2.0
#: Largest spec file read (bytes).
MAX_FILE_BYTES = 2**20
#: Longest string value (a flow file's path, a name).
MAX_STRING = 4096
#: Largest magnitude of any number in a spec (coordinates, times, flow parameters, limits):
#: their squares and products stay finite, and flow times keep a resolution of 1e-4.
MAX_MAGNITUDE = 1e12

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

    ``period`` (flow time) is the flow's period where the user knows it: the temporal model
    then uses its harmonics instead of estimating frequencies (None: the flow's own, e.g.
    the double gyre's, else estimated from the data).
    """

    source: str = "double-gyre"
    A: float | None = field(
        default=None,
        metadata=rule("a number with 1e-06 <= |A| <= 1e+06", lambda v: 1e-6 <= abs(v) <= 1e6),
    )
    epsilon: float | None = field(default=None, metadata=_between(-10, 10))
    omega: float | None = field(
        default=None,
        metadata=rule(
            "a number > 0 and <= 100 (6 snapshots a period at the least)", lambda v: 0 < v <= 100
        ),
    )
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
    period: float | None = field(
        default=None, metadata=rule("a number > 0", lambda v: math.isfinite(v) and v > 0)
    )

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
    ``[xmin, xmax, ymin, ymax]`` no waypoint or path may enter. ``c2 = 0`` (no shuffles)
    needs ``ordering = "search"``.

    ``max_seconds_per_order`` (wall seconds) and ``max_iterations`` (IPOPT iterations) cap
    the solves of one ordering (0: no cap); an ordering that reaches a cap is skipped, with
    the reason in the plan, and the plan is the best of the others.

    ``keep_out_margin`` (metres) is how far the planned path (between its nodes too) and the
    waypoints stay from every keep-out box and masked cell; unset (None) it is
    :data:`KEEP_OUT_MARGIN_RADII` times ``mission.acceptance_radius``
    (:meth:`MissionSpec.keep_out_margin`); 0 lets the path touch the boxes.
    """

    m: int = field(default=5, metadata=_count(1, "m"))
    method: str = field(default="optimal", metadata=_one_of(METHODS))
    c1: int = field(default=20, metadata=_count(1, "c1"))
    c2: int = field(default=7, metadata=rule(C2_RULE, lambda v: 0 <= v <= LIMITS["c2"]))
    ordering: str = field(default="search", metadata=_one_of(ORDERINGS))
    candidates: int = field(default=3, metadata=_count(1, "candidates"))
    modes: int = field(default=0, metadata=_count(0, "modes"))
    noise: float = field(
        default=0.0,
        metadata=rule(
            "0 (1 % of the flow's RMS speed) or a number >= 1e-09", lambda v: v == 0 or v >= 1e-9
        ),
    )
    seed: int = field(
        default=0, metadata=rule("an integer from 0 to 2**63 - 1", lambda v: 0 <= v < 2**63)
    )
    keep_out: list[list[float]] = field(
        default_factory=list,
        metadata=rule(
            "[xmin, xmax, ymin, ymax] with min < max",
            lambda b: len(b) == 4 and b[0] < b[1] and b[2] < b[3],
            each=True,
        ),
    )
    max_seconds_per_order: float = field(
        default=60.0,
        metadata=rule("a number >= 0 (0: no cap)", lambda v: math.isfinite(v) and v >= 0),
    )
    max_iterations: int = field(
        default=1500, metadata=rule("an integer >= 0 (0: no cap)", lambda v: v >= 0)
    )
    keep_out_margin: float | None = field(default=None, metadata=_between(0, 100_000, "m"))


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

    The default weights make the three terms comparable on the default mission (D about 5,
    F about 2, E about 3.5e-3 with 1 % noise): time first, energy shapes the path, and
    ``a2 = 1000`` lets information trade against a few percent of time. E includes the
    temporal model's floor, a constant of the path, so on flows the model holds poorly a2 E
    is large without steering the path more.
    """

    start: list[float] | None = field(default=None, metadata=_POINT)
    goal: list[float] | None = field(default=None, metadata=_POINT)
    v_max: float | None = field(default=None, metadata=_POSITIVE)
    a_max: float | None = field(default=None, metadata=_POSITIVE)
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
    nodes: int = field(default=10, metadata=_count(2, "nodes"))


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

    altitude: float = field(default=10.0, metadata=_between(-1000, 100_000, "m"))
    acceptance_radius: float = field(
        default=2.0, metadata=rule("a number > 0 and <= 10000 m", lambda v: 0 < v <= 10_000)
    )
    hold_time: float = field(default=0.0, metadata=_between(0, 86_400, "s"))
    spacing: float = field(default=10.0, metadata=_between(MIN_SPACING, 100_000, "m"))
    autopilot: str = field(default="px4", metadata=_one_of(AUTOPILOTS))
    vehicle: str = field(default="boat", metadata=_one_of(VEHICLES))
    confirm: bool = True
    fence: bool = True
    fence_margin: float = field(default=5.0, metadata=_between(0, 100_000, "m"))
    fence_vertices: int = field(default=64, metadata=_count(3, "fence_vertices"))
    start_tolerance: float = field(default=5.0, metadata=_between(0, 86_400, "s"))


@dataclass
class MissionSpec:
    """Everything a plan is computed from."""

    name: str = "mission"
    flow: FlowSpec = field(default_factory=FlowSpec)
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    geo: GeoFrame = field(default_factory=GeoFrame)
    mission: MissionParams = field(default_factory=MissionParams)

    def keep_out_margin(self) -> float:
        """Metres the path keeps from keep-out boxes and masked cells:
        ``planner.keep_out_margin``, or :data:`KEEP_OUT_MARGIN_RADII` times
        ``mission.acceptance_radius`` when it is unset."""
        margin = self.planner.keep_out_margin
        if margin is None:
            return KEEP_OUT_MARGIN_RADII * float(self.mission.acceptance_radius)
        return float(margin)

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
            raise SpecError(f"{where}: unknown key '{_key(sorted(map(str, unknown))[0])}'")
        name = data.get("name", "mission")
        try:
            read_typed(name, str)
        except ValueError as exc:
            raise SpecError(f"{where}: name: {type_problem(exc, str, name)}") from None
        kwargs: dict[str, Any] = {"name": name}
        for section, kind in _SECTIONS.items():
            kwargs[section] = _build(kind, data.get(section, {}), f"{where}: {section}")
        spec = cls(**kwargs)
        spec.validate(where)
        return spec

    @classmethod
    def load(cls, path: str | Path) -> MissionSpec:
        """Read and validate a spec file (at most :data:`MAX_FILE_BYTES`, UTF-8 TOML)."""
        path = Path(path)
        try:
            with path.open("rb") as f:
                raw = f.read(MAX_FILE_BYTES + 1)
        except FileNotFoundError:
            raise SpecError(f"{path}: no such file") from None
        except OSError as exc:
            raise SpecError(f"{path}: cannot read ({exc.strerror or exc})") from None
        if len(raw) > MAX_FILE_BYTES:
            raise SpecError(f"{path}: larger than {MAX_FILE_BYTES // 1024} KiB, not a spec")
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise SpecError(f"{path}: not UTF-8 text (byte {exc.start})") from None
        except ValueError as exc:  # TOMLDecodeError, or an integer of > 4300 digits
            raise SpecError(f"{path}: not valid TOML ({str(exc)[:200]})") from None
        except RecursionError:
            raise SpecError(f"{path}: not valid TOML (nested too deeply)") from None
        return cls.from_dict(data, where=str(path))

    @classmethod
    def for_source(cls, text: str | Path) -> MissionSpec:
        """The spec a command line's ``SPEC.toml`` or ``FLOW`` names: for a flow
        (:func:`names_flow`) the defaults with that flow source, else the spec file read by
        :meth:`load`, its relative flow path taken beside the spec when it is not found from
        the working directory."""
        from dcs_gcs.flow.io import BUILTIN_FLOWS

        if names_flow(text):
            spec = cls()
            spec.flow.source = str(text)
            return spec
        path = Path(text)
        spec = cls.load(path)
        source = Path(spec.flow.source)
        beside = path.parent / source
        if (
            spec.flow.source not in BUILTIN_FLOWS
            and not source.is_absolute()
            and not source.exists()
            and beside.exists()
        ):
            spec.flow.source = str(beside)
        return spec

    def save(self, path: str | Path) -> None:
        Path(path).write_text(tomli_w.dumps(self.to_dict()), encoding="utf-8")

    # ---------------------------------------------------------------- validation
    def validate(self, where: str = "spec") -> None:
        """Raise :class:`SpecError` naming the first value that does not have its field's type
        or break its field's :func:`rule` (or the rule :data:`GEO_RULES` gives it)."""
        for section in _SECTIONS:
            table = getattr(self, section)
            hints = _hints(type(table))
            for f in dataclasses.fields(table):
                found = f.metadata.get("rule") or GEO_RULES.get(f.name if section == "geo" else "")
                key = f"{section}.{f.name}"
                _check(getattr(table, f.name), hints[f.name], found, key, where)
        t, geo = self.trajectory, self.geo
        for key, value, unit, scale in (
            ("v_max", t.v_max, "m/s", geo.speed_scale),
            ("a_max", t.a_max, "m/s^2", geo.length_scale / geo.time_scale**2),
        ):
            if value is None:
                continue
            scaled = value * scale
            if scaled > MAX_VEHICLE[key]:
                side, limit = "more", MAX_VEHICLE[key]
            elif scaled >= MIN_VEHICLE[key]:
                continue
            else:
                side, limit = "less", MIN_VEHICLE[key]
            raise SpecError(
                f"{where}: trajectory.{key} = {value:g} is {scaled:.3g} {unit} with the "
                f"geo frame's scales, {side} than any vehicle's {limit:g} {unit}"
            )
        m, nodes = self.planner.m, self.trajectory.nodes
        if (m + 1) * nodes > LIMITS["nlp_nodes"]:
            raise SpecError(
                f"{where}: planner.m and trajectory.nodes: (m + 1) * nodes must be at most "
                f"{LIMITS['nlp_nodes']} (the NLP's size), got ({m} + 1) * {nodes} = "
                f"{(m + 1) * nodes}"
            )
        from dcs_gcs.flow.io import BUILTIN_FLOWS

        p = self.planner
        if p.c2 == 0 and p.ordering != "search":  # no orderings at all
            raise SpecError(f"{where}: planner.c2 must be {C2_RULE}, got 0")
        options = self.flow.file_options()
        if options and self.flow.source in BUILTIN_FLOWS:
            raise SpecError(
                f"{where}: flow.{sorted(options)[0]} applies to flow files only (source is "
                f"{self.flow.source!r})"
            )


def names_flow(text: str | Path) -> bool:
    """Whether a command line's ``SPEC.toml`` or ``FLOW`` names a flow: a built-in name, a
    ``.npz`` / NetCDF file, a glob of files, or a path that does not exist and does not end
    in ``.toml`` (the flow loader then says what is wrong with it); anything else is a
    spec."""
    from dcs_gcs.flow.io import BUILTIN_FLOWS, NETCDF_SUFFIXES

    text = str(text)
    path = Path(text)
    suffix = path.suffix.lower()
    return (
        text in BUILTIN_FLOWS
        or suffix in (".npz", *NETCDF_SUFFIXES)
        or (any(c in text for c in "*?[") and not path.exists())
        or (suffix != ".toml" and not path.exists())
    )


#: The rules of the geo frame's fields (:class:`~dcs_gcs.geo.GeoFrame` checks lat/lon itself).
GEO_RULES: dict[str, Rule] = {
    "alt": Rule("a number from -12000 to 100000 m", lambda v: -12_000 <= v <= 100_000),
    "length_scale": Rule("a number from 0.001 to 1e+07 m", lambda v: 1e-3 <= v <= 1e7),
    "time_scale": Rule("a number from 0.001 to 1e+07 s", lambda v: 1e-3 <= v <= 1e7),
}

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


class _NotFinite(ValueError):
    """A number that is NaN, infinite or larger than :data:`MAX_MAGNITUDE`."""


class _BadString(ValueError):
    """A string that is too long or holds control characters."""


def read_typed(value: Any, hint: Any) -> Any:
    """``value`` (from TOML) as type ``hint``: numbers as finite floats of magnitude at most
    :data:`MAX_MAGNITUDE`, strings of at most :data:`MAX_STRING` characters without control
    characters; raises ValueError if it is not of that type."""
    hint, optional = _optional(hint)
    if value is None and optional:
        return None
    if typing.get_origin(hint) is list:
        if not isinstance(value, list):
            raise ValueError
        return [read_typed(item, typing.get_args(hint)[0]) for item in value]
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = _is_int(value)
    elif hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if ok:
            try:
                value = float(value)
            except OverflowError:
                raise _NotFinite from None
            if not (math.isfinite(value) and abs(value) <= MAX_MAGNITUDE):
                raise _NotFinite
    elif hint is str:
        ok = isinstance(value, str)
        if ok and (len(value) > MAX_STRING or any(ord(c) < 32 or ord(c) == 127 for c in value)):
            raise _BadString
    else:
        raise TypeError(f"spec fields of type {hint!r} are not supported")
    if not ok:
        raise ValueError
    return value


def _key(name: str) -> str:
    """A key as an error shows it: as it is if it is a plain name, else quoted and cut."""
    return name if name.isidentifier() and len(name) <= 60 else shown(name)


def type_problem(exc: ValueError, hint: Any, value: Any) -> str:
    """What :func:`read_typed` refused (``exc``), as an error message says it."""
    if isinstance(exc, _NotFinite):
        return f"expected a finite number of magnitude <= {MAX_MAGNITUDE:g}, got {shown(value)}"
    if isinstance(exc, _BadString):
        return (
            f"expected a string of at most {MAX_STRING} characters without control "
            f"characters, got {shown(value)}"
        )
    return f"expected {_describe(hint)}, got {shown(value)}"


def _check(value: Any, hint: Any, found: Rule | None, key: str, where: str) -> None:
    """The field's type, then its rule; a :class:`SpecError` naming ``key`` if broken."""
    what = found.what if found else _describe(hint)
    try:
        read_typed(value, hint)
    except (_NotFinite, _BadString) as exc:
        raise SpecError(f"{where}: {key}: {type_problem(exc, hint, value)}") from None
    except ValueError:
        raise SpecError(f"{where}: {key} must be {what}, got {shown(value)}") from None
    if found is None or value is None:
        return
    if found.each and len(value) > LIMITS.get(key.rpartition(".")[2], len(value)):
        limit = LIMITS[key.rpartition(".")[2]]
        raise SpecError(f"{where}: {key} may have at most {limit} items, got {len(value)}")
    items = list(enumerate(value)) if found.each else [(None, value)]
    for i, item in items:
        if not found.ok(item):
            name = key if i is None else f"{key}[{i}]"
            raise SpecError(f"{where}: {name} must be {what}, got {shown(item)}")


def _build(kind: type, table: Any, where: str):
    """Instantiate dataclass ``kind`` from a TOML table; each value must have the type of its
    field's hint."""
    if not isinstance(table, dict):
        raise SpecError(f"{where}: expected a table, got {shown(table)}")
    hints = _hints(kind)
    unknown = set(table) - {f.name for f in dataclasses.fields(kind)}
    if unknown:
        raise SpecError(f"{where}.{_key(sorted(map(str, unknown))[0])}: unknown key")
    values = {}
    for name, value in table.items():
        try:
            values[name] = read_typed(value, hints[name])
        except ValueError as exc:
            raise SpecError(f"{where}.{name}: {type_problem(exc, hints[name], value)}") from None
    try:
        return kind(**values)
    except ValueError as exc:  # GeoFrame's own checks
        raise SpecError(f"{where}: {exc}") from None
