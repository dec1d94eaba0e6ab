"""The fuzz target: mutated inputs run through the real CLI entry point, each outcome judged.

A **target** makes cases from its seeds (``tests/fuzz/seeds``) with :mod:`mutate`:

- ``spec``: a mission spec TOML, run as ``dcs-gcs plan SPEC -o DIR --no-figures --json``;
- ``plan``: a plan.json, run as ``dcs-gcs export PLAN -o DIR/mission``;
- ``tlog``: a flight log (and its sidecar), ``dcs-gcs reconstruct LOG --plan PLAN --no-figures``;
- ``sidecar``: the log's ``.json`` sidecar alone, the same command;
- ``cli``: the numbers and choices of ``waypoints``, ``modes``, ``plan``, ``export``,
  ``reconstruct``, ``upload`` and ``fly`` (against a port nobody answers);
- ``npz``: a flow ``.npz`` (:mod:`flowfiles`: arrays dropped, retyped, reshaped, NaN/inf,
  constant, reordered; headers declaring huge shapes or pickles; bytes), run as ``modes``,
  ``waypoints`` or a small ``plan``;
- ``nc``: a NetCDF flow (CMEMS, ROMS, NEMO, polar-stereographic and plain seeds; variables,
  attributes, units, calendars, dimensions and values mutated; bytes), the same commands,
  with the ``[flow]`` options now and then;
- ``qgc`` and ``wpl``: a QGC ``.plan`` (tree and byte mutations) and a ``.waypoints`` (line
  and field mutations), read by :func:`dcs_gcs.mission.read_plan` / ``read_wpl``, written
  back and read again (:func:`mission_round_trip`, as pseudo-command :data:`MISSION`): the
  written file holds no NaN or Infinity and reads back as the same mission.

A new reader is covered by adding a target: seeds, a function making a case, one entry in
:data:`TARGETS`.

Cases run in worker processes, each case as ``main(argv)`` in-process (stdout and stderr
captured at the file descriptors, so the solvers' own output counts), in a fresh directory.
The parent kills a worker whose case uses more CPU time than the bound (a **hang**; or ten
times as much wall time, plus the wait a case asks for with ``--timeout``) and starts another.
An outcome is **ok** (exit 0), **refused** (exit 2, 3 or 4 with one stderr line
``dcs-gcs CMD: error: ...``, warnings aside), or a failure: a **traceback** (an exception out
of ``main``), **noisy** (an error with more on stderr than its one line, e.g. solver
warnings), **unnamed** (a refusal of bad input, exit 2, whose line names none of the case's
input files: the flow and mission targets require it), a **crash** (the worker died) or a
**hang**.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import multiprocessing
import os
import random
import re
import shutil
import sys
import tempfile
import time
import tomllib
import traceback
from collections import Counter
from collections.abc import Callable
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

import flowfiles
import mutate

HERE = Path(__file__).resolve().parent
SEEDS = HERE / "seeds"
CORPUS = HERE / "corpus"
#: CPU seconds a case may take before it is a hang (CPU time, so that the bound means the
#: same on a busy machine); :data:`WALL_FACTOR` times as many wall seconds in any case.
BOUND = 120.0
WALL_FACTOR = 10.0
#: The flow every target's spec and plan use: a coarse double gyre (fast to sample and fit).
FLOW_FILE = "gyre.npz"


@dataclasses.dataclass
class Case:
    """One input: ``files`` (name -> bytes) written to a fresh directory, the ``argv`` of
    ``dcs-gcs`` run there, and the ``recipe`` that rebuilds it."""

    target: str
    recipe: dict[str, Any]
    files: dict[str, bytes]
    argv: list[str]
    #: Input files a refusal (exit 2) must name, if any.
    names: tuple[str, ...] = ()

    @property
    def wait(self) -> float:
        """Seconds the case asks to wait (a valid ``--timeout``), allowed on top of the
        bound."""
        if "--timeout" not in self.argv[:-1]:
            return 0.0
        try:
            value = float(self.argv[self.argv.index("--timeout") + 1])
        except ValueError:
            return 0.0
        return value if 0 < value <= 60 else 0.0


@dataclasses.dataclass
class Outcome:
    case: Case
    kind: str  # ok, refused, traceback, noisy, crash, hang
    code: int | None
    seconds: float
    stderr: str = ""
    signature: str = ""
    cpu: float = 0.0

    @property
    def failed(self) -> bool:
        return self.kind not in ("ok", "refused")


# --------------------------------------------------------------------------- seeds
class Seeds:
    """The seed files, read once (the flow file is made on first use)."""

    def __init__(self, workdir: Path):
        self.spec_text = (SEEDS / "spec.toml").read_text()
        self.spec = tomllib.loads(self.spec_text)
        self.plan = json.loads((SEEDS / "plan.json").read_text())
        self.tlog = (SEEDS / "flight.tlog").read_bytes()
        self.sidecar = json.loads((SEEDS / "flight.tlog.json").read_text())
        self.records = mutate.tlog_records(self.tlog)
        self.decoded = mutate.decode_records(self.records)
        self.root = workdir
        self.flow = workdir / FLOW_FILE
        if not self.flow.exists():
            from dcs_gcs.flow import DoubleGyre, save_npz

            save_npz(self.flow, DoubleGyre(nx=20, ny=10, dt=0.1))

    @functools.cached_property
    def npz_arrays(self) -> dict[str, Any]:
        """The arrays of the coarse gyre's ``.npz`` (the npz target's seed)."""
        import numpy as np

        with np.load(self.flow) as data:
            return {k: data[k] for k in data.files}

    @functools.cached_property
    def netcdf(self) -> dict[str, Any]:
        """The nc target's seeds, raw Datasets by name (:data:`NC_SEEDS`)."""
        return {name: flowfiles.open_raw(path) for name, path in netcdf_seeds(self.root).items()}

    @functools.cached_property
    def missions(self) -> dict[str, str]:
        """The qgc and wpl targets' seeds: the seed plan's mission as ``.plan`` and
        ``.waypoints`` for PX4 (a boat) and ArduPilot (a copter: a take-off, a home item),
        with the plan's geofence."""
        return mission_seeds(self.plan_on_flow(), self.root)

    def plan_on_flow(self) -> dict[str, Any]:
        """The seed plan flown in the log, its flow the coarse gyre (the same field)."""
        plan = json.loads(json.dumps(self.plan))
        plan["spec"]["flow"]["source"] = str(self.flow)
        return plan


# --------------------------------------------------------------------------- targets
def _tree_case(rng: random.Random, tree: Any, text: Callable[[Any], str]) -> dict[str, Any]:
    """A recipe for a tree file: tree operations, byte operations or both."""
    mode = rng.choices(["tree", "bytes", "both"], weights=[70, 20, 10])[0]
    recipe: dict[str, Any] = {"tree": [], "bytes": []}
    if mode in ("tree", "both"):
        recipe["tree"] = mutate.random_tree_ops(rng, tree, rng.choice([1, 1, 1, 2, 3]))
    if mode in ("bytes", "both"):
        size = len(text(tree).encode())
        recipe["bytes"] = mutate.random_byte_ops(rng, size, rng.choice([1, 1, 2, 8]))
    return recipe


def _tree_bytes(tree: Any, recipe: dict[str, Any], text: Callable[[Any], str]) -> bytes:
    data = text(mutate.apply_tree(tree, recipe["tree"])).encode("utf-8", "surrogatepass")
    return mutate.apply_bytes(data, recipe["bytes"])


def spec_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    files = {
        "spec.toml": _tree_bytes(seeds.spec, recipe, mutate.to_toml),
        FLOW_FILE: seeds.flow,
    }
    argv = ["plan", "spec.toml", "-o", "out", "--no-figures", "--json"]
    return Case("spec", recipe, files, argv)


def plan_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    files = {"plan.json": _tree_bytes(seeds.plan, recipe, mutate.to_json)}
    argv = ["export", "plan.json", "-o", "out/mission", "--json"]
    return Case("plan", recipe, files, argv)


def _reconstruct_argv() -> list[str]:
    return ["reconstruct", "flight.tlog", "--plan", "plan.json", "--no-figures", "--json"]


def tlog_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    files = {
        "flight.tlog": mutate.apply_tlog(seeds.tlog, recipe["tlog"]),
        "flight.tlog.json": mutate.to_json(seeds.sidecar).encode(),
        "plan.json": mutate.to_json(seeds.plan_on_flow()).encode(),
    }
    return Case("tlog", recipe, files, _reconstruct_argv())


def sidecar_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    files = {
        "flight.tlog": seeds.tlog,
        "flight.tlog.json": _tree_bytes(seeds.sidecar, recipe, mutate.to_json),
        "plan.json": mutate.to_json(seeds.plan_on_flow()).encode(),
    }
    argv = _reconstruct_argv() + ["--time-origin", "start"] * recipe.get("start", 0)
    return Case("sidecar", recipe, files, argv)


#: Numbers tried for an option: hostile ones and a few small valid ones.
NUMBERS = [
    "nan", "inf", "-inf", "1e309", "-1", "0", "-0", "1e-320", "0.25", "1", "2", "3", "2.5",
    "abc", "", " ", "1" * 400, "0x10", "1_000", "5 ", "99999999999999999999", "-2147483649",
    "1e12", "1e13", "20", "21", "60", "61", "100", "101", "1000", "1001", "3600", "3601",
]  # fmt: skip
#: Commands of the cli target: the fixed arguments and the options with numbers.
COMMANDS: dict[str, tuple[list[str], dict[str, int]]] = {
    "waypoints": (
        [FLOW_FILE, "--json"],
        {"-m": 1, "--trials": 1, "--seed": 1, "--modes": 1, "--noise": 1},
    ),
    "modes": ([FLOW_FILE, "--json"], {}),
    "plan": (
        ["spec.toml", "-o", "out", "--no-figures", "--json"],
        {
            "-m": 1,
            "--c1": 1,
            "--c2": 1,
            "--candidates": 1,
            "--seed": 1,
            "--noise": 1,
            "--start": 2,
            "--goal": 2,
            "--vmax": 1,
            "--a-max": 1,
            "--weights": 3,
            "--t0": 1,
            "--nodes": 1,
            "--keep-out": 4,
        },
    ),
    "export": (["plan.json", "-o", "out/mission", "--json"], {}),
    "reconstruct": (_reconstruct_argv()[1:], {"--t0": 1, "--time-origin": 1}),
    "upload": (
        ["plan.json", "--connect", "udpout:127.0.0.1:9", "--json"],
        {"--timeout": 1, "--baud": 1, "--attempts": 1},
    ),
    "fly": (
        ["plan.json", "--connect", "udpout:127.0.0.1:9", "--no-log", "--no-arm", "--json"],
        {"--timeout": 1, "--rate": 1, "--attempts": 1},
    ),
}
#: Choices tried for options that take a word.
WORDS = {
    "--method": ["optimal", "qr", "cs", "random", "magic", ""],
    "--format": ["plan", "wpl", "both", "xml"],
    "--target": ["1:1", "0:0", "256:1", "1:-1", "x", "1:1:1"],
    "--speed-limit": ["relative", "ground", "up"],
    "--ordering": ["search", "shuffle", "best"],
}
WORD_OPTIONS = {
    "waypoints": ["--method"],
    "plan": ["--method", "--speed-limit", "--ordering"],
    "export": ["--format"],
    "upload": ["--target"],
    "fly": ["--target"],
}


def cli_recipe(rng: random.Random) -> dict[str, Any]:
    command = rng.choice(sorted(COMMANDS))
    fixed, options = COMMANDS[command]
    argv = [command, *fixed]
    chosen = rng.sample(sorted(options), min(len(options), rng.choice([1, 1, 2, 3])))
    for option in chosen:
        argv += [option, *(rng.choice(NUMBERS) for _ in range(options[option]))]
    for option in WORD_OPTIONS.get(command, []):
        if rng.random() < 0.3:
            argv += [option, rng.choice(WORDS[option])]
    if command in ("upload", "fly") and not any(o == "--timeout" for o in chosen):
        argv += ["--timeout", "0.5"]  # a port nobody answers: a short wait
    if command == "reconstruct" and "--time-origin" in chosen:
        i = argv.index("--time-origin")
        argv[i + 1] = rng.choice([*NUMBERS, "boot", "start", "Start"])
    return {"argv": argv}


def cli_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    spec = dict(seeds.spec)
    files = {
        "spec.toml": mutate.to_toml(spec).encode(),
        FLOW_FILE: seeds.flow,
        "plan.json": mutate.to_json(seeds.plan_on_flow()).encode(),
        "flight.tlog": seeds.tlog,
        "flight.tlog.json": mutate.to_json(seeds.sidecar).encode(),
    }
    return Case("cli", recipe, files, list(recipe["argv"]))


def spec_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    return _tree_case(rng, seeds.spec, mutate.to_toml)


def plan_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    return _tree_case(rng, seeds.plan, mutate.to_json)


def tlog_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    return {"tlog": mutate.random_tlog_ops(rng, seeds.records, seeds.decoded)}


def sidecar_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    recipe = _tree_case(rng, seeds.sidecar, mutate.to_json)
    recipe["start"] = rng.choice([0, 1])
    return recipe


# --------------------------------------------------------------------------- flow files
#: The flow target's spec for ``plan``: small and capped (a shuffled ordering, three nodes
#: per segment, a bounded solve), its flow the case's file.
FLOW_SPEC: dict[str, Any] = {
    "name": "fuzz-flow",
    "flow": {"source": ""},
    "planner": {
        "m": 2, "method": "qr", "c2": 1, "candidates": 1, "ordering": "shuffle",
        "max_seconds_per_order": 30.0, "max_iterations": 300,
    },
    "trajectory": {"nodes": 3},
}  # fmt: skip
#: Commands run on a flow file (with their shares) and the extra arguments tried.
FLOW_COMMANDS = {"modes": 35, "waypoints": 50, "plan": 15}
WAYPOINT_ARGS = [
    [], [], ["-m", "1"], ["-m", "3"], ["--noise", "0.01"], ["--method", "optimal"],
    ["--method", "cs", "--trials", "2"], ["-m", "1", "--noise", "1"], ["--modes", "1"],
]  # fmt: skip
#: ``[flow]`` options tried on NetCDF files.
FLOW_OPTIONS = [
    ["--depth", "10"], ["--depth", "1e6"], ["--depth", "5", "--depth-method", "interpolate"],
    ["--time", "2016-02-01T03:00", "2016-02-01T12:00"], ["--time", "2016-02-01", "2016-02-01"],
    ["--bbox", "-70.3", "-69.7", "39.8", "40.2"], ["--bbox", "10", "11", "0", "1"],
    ["--length-units", "km"], ["--time-units", "hours since 2016-01-01"],
    ["--time-units", "s"], ["--velocity-units", "cm/s"], ["--velocity", "uo", "vo"],
    ["--velocity", "a", "b"], ["--velocity-axes", "grid"], ["--stagger", "c"],
    ["--stagger", "none"], ["--resolution", "2000"], ["--resolution", "1"], ["--load", "lazy"],
]  # fmt: skip
#: The NetCDF seeds: ``ocean_files`` writers (tests/flow) and a plain metric grid.
NC_SEEDS = ("cmems", "roms", "nemo", "polar", "plain")


def netcdf_seeds(root: Path) -> dict[str, Path]:
    """Write the nc target's seed files (small: 9 snapshots on about 15 x 15 points)."""
    import importlib.util

    import xarray as xr

    folder = root / "nc-seeds"
    folder.mkdir(exist_ok=True)
    where = HERE.parent / "flow" / "ocean_files.py"
    spec = importlib.util.spec_from_file_location("ocean_files", where)
    of = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(of)
    paths = {name: folder / f"{name}.nc" for name in NC_SEEDS}
    full = folder / "full.nc"
    of.write_cmems(full)
    with xr.open_dataset(full, decode_cf=False) as ds:
        ds.isel(latitude=slice(13, 28), longitude=slice(13, 28)).load().to_netcdf(paths["cmems"])
    of.write_roms(paths["roms"], n=13)
    of.write_nemo(paths["nemo"], n=13)
    of.write_polar(full)
    with xr.open_dataset(full, decode_cf=False) as ds:
        ds.isel(x=slice(13, 28), y=slice(13, 28)).load().to_netcdf(paths["polar"])
    from dcs_gcs.flow import DoubleGyre, sample

    gyre = DoubleGyre(nx=16, ny=8, dt=0.5)
    grid = gyre.grid()
    snaps = sample(gyre, grid)
    metres, seconds = 1000.0, 600.0
    speed = {"units": "m/s"}
    xr.Dataset(
        {
            "u": (("time", "y", "x"), snaps.u * metres / seconds, speed),
            "v": (("time", "y", "x"), snaps.v * metres / seconds, speed),
        },
        coords={
            "time": ("time", grid.t * seconds, {"units": "s", "axis": "T"}),
            "y": ("y", grid.y * metres, {"units": "m", "axis": "Y"}),
            "x": ("x", grid.x * metres, {"units": "m", "axis": "X"}),
        },
    ).to_netcdf(paths["plain"])
    return paths


def flow_recipe_command(rng: random.Random, netcdf: bool) -> dict[str, Any]:
    command = rng.choices(list(FLOW_COMMANDS), weights=list(FLOW_COMMANDS.values()))[0]
    args: list[str] = []
    if command == "waypoints":
        args += rng.choice(WAYPOINT_ARGS)
    if netcdf and command != "plan" and rng.random() < 0.25:
        args += rng.choice(FLOW_OPTIONS)
    return {"command": command, "args": args}


def _flow_argv(recipe: dict[str, Any], name: str) -> tuple[list[str], dict[str, bytes]]:
    command = recipe["command"]
    if command == "plan":
        spec = json.loads(json.dumps(FLOW_SPEC))
        spec["flow"]["source"] = name
        files = {"spec.toml": mutate.to_toml(spec).encode()}
        return ["plan", "spec.toml", "-o", "out", "--no-figures", "--json"], files
    return [command, name, "--json", *recipe["args"]], {}


def npz_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    return {**flowfiles.npz_recipe(rng, seeds.npz_arrays), **flow_recipe_command(rng, False)}


def npz_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    argv, files = _flow_argv(recipe, "flow.npz")
    files["flow.npz"] = flowfiles.npz_bytes(seeds.npz_arrays, recipe)
    return Case("npz", recipe, files, argv, ("flow.npz", "spec.toml"))


def nc_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    seed = rng.choice(NC_SEEDS)
    recipe = flowfiles.nc_recipe(rng, seeds.netcdf[seed])
    return {"seed": seed, **recipe, **flow_recipe_command(rng, True)}


def nc_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    argv, files = _flow_argv(recipe, "flow.nc")
    files["flow.nc"] = flowfiles.nc_bytes(seeds.netcdf[recipe["seed"]], recipe)
    return Case("nc", recipe, files, argv, ("flow.nc", "spec.toml"))


# --------------------------------------------------------------------------- mission files
#: The pseudo-command of the qgc and wpl targets (:func:`mission_round_trip`).
MISSION = "__mission__"


def mission_seeds(plan_doc: dict[str, Any], root: Path) -> dict[str, str]:
    """``{px4,ardupilot}.{plan,waypoints}`` texts of the seed plan's mission."""
    from dcs_gcs.mission import write_plan, write_wpl
    from dcs_gcs.mission.fence import prepare_mission
    from dcs_gcs.plan import Plan

    out = {}
    for autopilot, vehicle in (("px4", "boat"), ("ardupilot", "copter")):
        doc = json.loads(json.dumps(plan_doc))
        doc["spec"]["mission"]["autopilot"] = autopilot
        path = root / f"seed-{autopilot}.json"
        path.write_text(json.dumps(doc))
        mission, _ = prepare_mission(Plan.load(path), vehicle=vehicle, fence=True)
        out[f"{autopilot}.plan"] = write_plan(root / f"{autopilot}.plan", mission).read_text()
        out[f"{autopilot}.waypoints"] = write_wpl(root / f"{autopilot}.wpl", mission).read_text()
    return out


def qgc_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    seed = rng.choice(["px4.plan", "ardupilot.plan"])
    return {"seed": seed, **_tree_case(rng, json.loads(seeds.missions[seed]), mutate.to_json)}


def qgc_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    tree = json.loads(seeds.missions[recipe["seed"]])
    files = {"mission.plan": _tree_bytes(tree, recipe, mutate.to_json)}
    return Case("qgc", recipe, files, [MISSION, "mission.plan"], ("mission.plan",))


def wpl_recipe(rng: random.Random, seeds: Seeds) -> dict[str, Any]:
    seed = rng.choice(["px4.waypoints", "ardupilot.waypoints"])
    recipe: dict[str, Any] = {"seed": seed, "lines": [], "bytes": []}
    recipe["autopilot"] = rng.choice(["px4", "ardupilot"]) if rng.random() < 0.2 else seed[:-10]
    if rng.random() < 0.85:
        recipe["lines"] = mutate.random_line_ops(rng, rng.choice([1, 1, 1, 2, 3, 8]))
    else:
        size = len(seeds.missions[seed].encode())
        recipe["bytes"] = mutate.random_byte_ops(rng, size, rng.choice([1, 1, 2, 8]))
    return recipe


def wpl_case(seeds: Seeds, recipe: dict[str, Any]) -> Case:
    text = mutate.apply_lines(seeds.missions[recipe["seed"]], recipe["lines"])
    data = mutate.apply_bytes(text.encode("utf-8", "surrogatepass"), recipe["bytes"])
    argv = [MISSION, "mission.waypoints", recipe["autopilot"]]
    return Case("wpl", recipe, {"mission.waypoints": data}, argv, ("mission.waypoints",))


class RoundTripError(AssertionError):
    """A mission file read, written and read again that came back changed (or not at all):
    silent wrongness, reported as a traceback."""


def mission_round_trip(argv: list[str]) -> int:
    """The qgc and wpl targets' "command": read the mission file ``argv[0]`` (a
    ``.waypoints`` as autopilot ``argv[1]``), write it back beside it, check the written file
    (strict JSON: no NaN or Infinity) and read it again: the same items, home, autopilot
    and fence. Bad input is one error line and its exit code, as the CLI does."""
    import math

    from dcs_gcs.errors import DcsError
    from dcs_gcs.mission import first_difference, read_plan, read_wpl, write_plan, write_wpl
    from dcs_gcs.mission.items import COMPARED_FIELDS

    path = Path(argv[0])
    if path.suffix == ".plan":
        read, write, back = read_plan, write_plan, path.with_name("back.plan")
    else:
        read = functools.partial(read_wpl, autopilot=argv[1])
        write, back = write_wpl, path.with_name("back.waypoints")
    try:
        mission = read(path)
    except DcsError as exc:
        print(f"dcs-gcs {MISSION}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    write(back, mission)
    if back.suffix == ".plan":

        def refuse(constant: str) -> None:
            raise RoundTripError(f"{back} holds {constant}")

        json.loads(back.read_text(), parse_constant=refuse)
    again = read(back)
    if len(again) != len(mission) or again.autopilot != mission.autopilot:
        raise RoundTripError(f"{len(mission)} items came back as {len(again)}")
    pairs = zip(mission.home, again.home, strict=True)
    if not all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in pairs):
        raise RoundTripError(f"home {mission.home} came back as {again.home}")
    for a, b in zip(mission.items, again.items, strict=True):
        changed = first_difference(a, b, ("seq", "current", *COMPARED_FIELDS))
        if changed:
            was, now = getattr(a, changed), getattr(b, changed)
            raise RoundTripError(f"item {a.seq}: {changed} {was!r} came back as {now!r}")
    fences = [m.fence for m in (mission, again)]
    if (fences[0] is None) != (fences[1] is None) or (
        fences[0] is not None
        and [(p.inclusion, p.vertices.tolist()) for p in fences[0].polygons]
        != [(p.inclusion, p.vertices.tolist()) for p in fences[1].polygons]
    ):
        raise RoundTripError("the fence came back changed")
    return 0


@dataclasses.dataclass(frozen=True)
class Target:
    recipe: Callable[[random.Random, Seeds], dict[str, Any]]
    case: Callable[[Seeds, dict[str, Any]], Case]
    #: Share of the generated cases.
    weight: float


TARGETS: dict[str, Target] = {
    "spec": Target(spec_recipe, spec_case, 0.25),
    "plan": Target(plan_recipe, plan_case, 0.30),
    "tlog": Target(tlog_recipe, tlog_case, 0.12),
    "sidecar": Target(sidecar_recipe, sidecar_case, 0.08),
    "cli": Target(lambda rng, seeds: cli_recipe(rng), cli_case, 0.25),
    "npz": Target(npz_recipe, npz_case, 0.15),
    "nc": Target(nc_recipe, nc_case, 0.15),
    "qgc": Target(qgc_recipe, qgc_case, 0.10),
    "wpl": Target(wpl_recipe, wpl_case, 0.10),
}


def generate(seeds: Seeds, count: int, seed: int, targets: list[str]) -> list[dict[str, Any]]:
    """``count`` entries (``{"target": ..., "recipe": ...}``, what :func:`replay` builds a
    case from), each target its share (:attr:`Target.weight`), from RNG ``seed``."""
    rng = random.Random(seed)
    weights = [TARGETS[t].weight for t in targets]
    share = [round(count * w / sum(weights)) for w in weights]
    share[-1] += count - sum(share)
    entries = []
    for name, n in zip(targets, share, strict=True):
        target = TARGETS[name]
        entries += [{"target": name, "recipe": target.recipe(rng, seeds)} for _ in range(n)]
    rng.shuffle(entries)
    return entries


def replay(seeds: Seeds, entry: dict[str, Any]) -> Case:
    """The case a corpus entry (``{"target": ..., "recipe": ...}``) describes."""
    return TARGETS[entry["target"]].case(seeds, entry["recipe"])


def load_corpus(path: Path = CORPUS) -> list[dict[str, Any]]:
    """Every entry of the corpus files (``*.jsonl``: one entry per line)."""
    entries = []
    for file in sorted(path.glob("*.jsonl")):
        for line in file.read_text().splitlines():
            if line.strip():
                entries.append(json.loads(line))
    return entries


# --------------------------------------------------------------------------- the worker
#: A line of the progress that long commands print on a stream that is not a terminal
#: (:class:`dcs_gcs.progress.ProgressBar` with ``lines``): output by design, not noise.
PROGRESS_LINE = re.compile(r"\[\d+/\d+\] .*\(\d+\.\d s\)")


def _judge(code: int, err: str, command: str, names: tuple[str, ...] = ()) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    lines = [line for line in lines if not PROGRESS_LINE.fullmatch(line)]
    prefix = f"dcs-gcs {command}: "
    warnings = [line for line in lines if line.startswith(prefix + "warning: ")]
    errors = [line for line in lines if line.startswith(prefix + "error: ")]
    other = [
        line
        for line in lines
        if line not in warnings and line not in errors and not PROGRESS_LINE.match(line)
    ]
    if code == 0:
        return "noisy" if other or errors else "ok"
    if code in (2, 3, 4) and len(errors) == 1 and not other:
        if code == 2 and names and not any(name in errors[0] for name in names):
            return "unnamed"
        return "refused"
    return "noisy"


def run_case(
    files: dict[str, bytes | str], argv: list[str], where: Path, names: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Run one case in this process (a worker): write ``files`` to ``where``, run
    ``main(argv)`` (or :func:`mission_round_trip` for :data:`MISSION`) there with fds 1 and 2
    captured (and ``sys.stdout`` / ``sys.stderr`` writing to them, whatever they were); the
    result as a dict (a refusal must name one of ``names``, if given)."""
    from dcs_gcs.cli import main

    if argv[:1] == [MISSION]:
        main = mission_round_trip
        argv = argv[1:]

    where.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        target = where / name
        if isinstance(data, str | Path) and Path(data).is_file():
            os.symlink(data, target)
        else:
            target.write_bytes(data)
    out_path, err_path = where / ".stdout", where / ".stderr"
    saved = os.dup(1), os.dup(2)
    cwd = os.getcwd()
    code, signature = None, ""
    started = time.perf_counter()
    streams = sys.stdout, sys.stderr
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(out.fileno(), 1), os.dup2(err.fileno(), 2)
        sys.stdout = open(1, "w", encoding="utf-8", errors="replace", closefd=False)  # noqa: SIM115
        sys.stderr = open(2, "w", encoding="utf-8", errors="replace", closefd=False)  # noqa: SIM115
        try:
            os.chdir(where)
            code = main(list(argv))
        except BaseException as exc:  # what the fuzz is looking for
            frames = [f for f in traceback.extract_tb(exc.__traceback__) if "dcs_gcs" in f.filename]
            place = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "?"
            signature = f"{type(exc).__name__} at {place}: {str(exc)[:100]}"
            traceback.print_exc()
        finally:
            sys.stdout.close(), sys.stderr.close()
            sys.stdout, sys.stderr = streams
            os.dup2(saved[0], 1), os.dup2(saved[1], 2)
            os.close(saved[0]), os.close(saved[1])
            os.chdir(cwd)
    seconds = time.perf_counter() - started
    stderr = err_path.read_text(errors="replace")
    command = MISSION if main is mission_round_trip else argv[0]
    kind = "traceback" if signature else _judge(code, stderr, command, tuple(names))
    if kind == "unnamed":
        signature = "unnamed: " + stderr.strip()[-200:]
    if kind == "noisy":
        signature = "noisy: " + " | ".join(stderr.strip().splitlines()[:3])[:200]
    return {"kind": kind, "code": code, "seconds": seconds, "stderr": stderr[-2000:],
            "signature": signature}  # fmt: skip


#: Commands of the pool's own test (``tests/fuzz/test_fuzz.py``): a case that spins, one that
#: kills its worker.
SPIN, DIE = "__spin__", "__die__"


def _worker(conn, root: str, preload: bool) -> None:
    if preload:  # the imports before the first case's clock starts
        import matplotlib

        matplotlib.use("Agg")
        import dcs_gcs.cli
        import dcs_gcs.planner  # noqa: F401

    conn.send("ready")
    n = 0
    while True:
        msg = conn.recv()
        if msg is None:
            return
        files, argv, names = msg
        if argv[:1] == [SPIN]:
            while True:
                pass
        if argv[:1] == [DIE]:
            os._exit(9)
        where = Path(root) / f"case{n}"
        n += 1
        result = run_case(files, argv, where, names)
        shutil.rmtree(where, ignore_errors=True)
        conn.send(result)


def _cpu(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used (Linux ``/proc``)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclasses.dataclass
class _Worker:
    proc: Any
    conn: Any
    case: Case | None = None
    wall: float = 0.0  # at the case's start
    cpu: float = 0.0


class Pool:
    """Worker processes that run cases, killed and replaced when a case hangs or kills them."""

    def __init__(self, jobs: int, root: Path, bound: float = BOUND, preload: bool = True):
        self.ctx = multiprocessing.get_context("spawn")
        self.root, self.bound, self.preload = root, bound, preload
        self.workers = [self._start(i) for i in range(jobs)]

    def _start(self, i: int) -> _Worker:
        parent, child = self.ctx.Pipe()
        where = str(self.root / f"w{i}")
        proc = self.ctx.Process(target=_worker, args=(child, where, self.preload), daemon=True)
        proc.start()
        child.close()
        if not parent.poll(300) or parent.recv() != "ready":
            raise RuntimeError("a fuzz worker did not start")
        return _Worker(proc, parent)

    def run(
        self,
        entries: list[Any],
        build: Callable[[Any], Case],
        on_outcome: Callable[[Outcome], None],
    ) -> None:
        """Run the case ``build(entry)`` of each entry (built when a worker is free, its files
        let go once sent)."""
        pending = list(reversed(entries))
        while pending or any(w.case is not None for w in self.workers):
            for w in self.workers:
                if w.case is None and pending:
                    w.case = build(pending.pop())
                    files = {
                        k: str(v) if isinstance(v, Path) else v for k, v in w.case.files.items()
                    }
                    w.conn.send((files, w.case.argv, w.case.names))
                    w.case.files = {}
                    w.wall, w.cpu = time.monotonic(), _cpu(w.proc.pid)
            ready = wait([w.conn for w in self.workers if w.case is not None], timeout=1.0)
            for i, w in enumerate(self.workers):
                if w.case is None:
                    continue
                wall, cpu = time.monotonic() - w.wall, _cpu(w.proc.pid) - w.cpu
                if w.conn in ready:
                    try:
                        r = w.conn.recv()
                    except (EOFError, OSError):
                        w.proc.join(5)
                        died = f"worker died ({w.proc.exitcode})"
                        on_outcome(Outcome(w.case, "crash", w.proc.exitcode, wall, "", died, cpu))
                        self._replace(i)
                        continue
                    kind, code, seconds = r["kind"], r["code"], r["seconds"]
                    on_outcome(
                        Outcome(w.case, kind, code, seconds, r["stderr"], r["signature"], cpu)
                    )
                    w.case = None
                elif cpu > self.bound or wall > WALL_FACTOR * self.bound + w.case.wait:
                    hang = f"hang: {' '.join(w.case.argv)}"
                    on_outcome(Outcome(w.case, "hang", None, wall, "", hang, cpu))
                    self._replace(i)

    def _replace(self, i: int) -> None:
        proc = self.workers[i].proc
        proc.kill()
        proc.join(10)
        self.workers[i] = self._start(i)

    def close(self) -> None:
        for w in self.workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                w.conn.send(None)
            w.proc.join(10)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(10)


# --------------------------------------------------------------------------- a run
@dataclasses.dataclass
class Report:
    outcomes: list[Outcome]
    seconds: float

    def refusals(self, top: int = 40) -> str:
        """The most frequent error messages of the refused cases (file names and numbers
        blanked), per target: what the readers said."""
        counts: Counter[str] = Counter()
        for o in self.outcomes:
            if o.kind == "refused":
                line = next((x for x in o.stderr.splitlines() if ": error: " in x), "? : error: ?")
                line = re.sub(r"/\S+/|[-+]?\d[\d.e+-]*", "#", line.split(": error: ", 1)[1])
                counts[f"{o.case.target}: {line[:110]}"] += 1
        return "\n".join(f"  {n:4d} x {text}" for text, n in counts.most_common(top))

    def count(self, kind: str, target: str | None = None) -> int:
        return sum(o.kind == kind and target in (None, o.case.target) for o in self.outcomes)

    @property
    def failures(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.failed]

    def table(self) -> str:
        targets = sorted({o.case.target for o in self.outcomes})
        kinds = ("ok", "refused", "traceback", "noisy", "unnamed", "crash", "hang")
        head = f"{'target':8} {'cases':>6} " + " ".join(f"{k:>9}" for k in kinds)
        head += "  max wall s  max CPU s"
        lines = [head]
        for t in [*targets, None]:
            mine = [o for o in self.outcomes if t in (None, o.case.target)]
            wall = max((o.seconds for o in mine), default=0.0)
            cpu = max((o.cpu for o in mine), default=0.0)
            lines.append(
                f"{t or 'all':8} {len(mine):6d} "
                + " ".join(f"{self.count(k, t):9d}" for k in kinds)
                + f"  {wall:10.1f}  {cpu:9.1f}"
            )
        signatures = Counter(o.signature for o in self.failures)
        lines += [f"  {n:4d} x {sig}" for sig, n in signatures.most_common(30)]
        for o in sorted(self.outcomes, key=lambda o: -o.cpu)[:3]:
            lines.append(
                f"  slowest: {o.cpu:.1f} CPU s ({o.seconds:.1f} s) {o.kind} {o.case.target} "
                f"{o.case.argv}"
            )
            lines.append(f"           {json.dumps(o.case.recipe)[:300]}")
        lines.append(f"{len(self.outcomes)} cases in {self.seconds:.0f} s")
        return "\n".join(lines)


def fuzz(
    count: int,
    *,
    seed: int = 0,
    jobs: int = 1,
    targets: list[str] | None = None,
    corpus: bool = True,
    bound: float = BOUND,
    progress: Callable[[int, int, Outcome], None] | None = None,
) -> Report:
    """Run ``count`` generated cases (and the corpus) and judge each."""
    started = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix="dcs-fuzz-"))
    try:
        seeds = Seeds(root)
        entries = load_corpus() if corpus else []
        entries += generate(seeds, count, seed, targets or sorted(TARGETS))
        outcomes: list[Outcome] = []

        def collect(outcome: Outcome) -> None:
            outcomes.append(outcome)
            if progress is not None:
                progress(len(outcomes), len(entries), outcome)

        pool = Pool(jobs, root, bound)
        try:
            pool.run(entries, lambda entry: replay(seeds, entry), collect)
        finally:
            pool.close()
        return Report(outcomes, time.perf_counter() - started)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def corpus_entry(case: Case, note: str) -> str:
    """A corpus line for ``case`` (its recipe), with a ``note`` of what it found."""
    return json.dumps({"target": case.target, "recipe": case.recipe, "note": note})
