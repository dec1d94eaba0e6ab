"""Helpers shared by the command modules: arguments, output, loading.

Every number an option takes is parsed by a type of this module: :func:`number` (finite,
within a range), :func:`integer` (within a range) or :func:`spec_value` (the type and rule
of the spec key the option sets), so a bad number is one line naming the option
(``argument --vmax: must be a number > 0, got 'inf'``) before any work starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import typing
from collections.abc import Callable
from typing import Any

from dcs_gcs import jsonfile
from dcs_gcs.spec import MAX_MAGNITUDE, MissionSpec, read_typed, type_problem

#: What FLOW may be, for every command's help.
FLOW_HELP = (
    "'double-gyre', 'multi-gyre', 'quasi-periodic', a .npz / .nc flow file, or a quoted glob "
    "of NetCDF files read as one record"
)
#: The NetCDF loader's options (the spec's [flow] keys) that every flow command takes.
FLOW_FILE_OPTIONS = (
    "depth",
    "depth_method",
    "time",
    "bbox",
    "length_units",
    "time_units",
    "velocity_units",
    "velocity",
    "velocity_axes",
    "stagger",
    "resolution",
    "load",
)


def add_flow_options(parser: argparse.ArgumentParser) -> None:
    """The spec's ``[flow]`` file keys as options (``--depth``, ``--time``, ``--bbox``, ...)."""
    g = parser.add_argument_group("flow files (NetCDF; the spec's [flow] keys)")
    g.add_argument(
        "--depth",
        type=spec_value("flow", "depth"),
        metavar="M",
        help="metres below the surface (surface)",
    )
    g.add_argument(
        "--depth-method", choices=("nearest", "interpolate"), help="level at --depth (nearest)"
    )
    g.add_argument("--time", nargs=2, metavar=("START", "END"), help="UTC window, ISO 8601")
    g.add_argument(
        "--bbox", type=FINITE, nargs=4, metavar=("LON0", "LON1", "LAT0", "LAT1"), help="region"
    )
    for kind, example in (("length", "km"), ("time", "hours"), ("velocity", "cm/s")):
        g.add_argument(
            f"--{kind}-units", metavar="UNITS", help=f"{kind} units the file lacks (e.g. {example})"
        )
    g.add_argument("--velocity", nargs=2, metavar=("U", "V"), help="velocity variable names")
    g.add_argument(
        "--velocity-axes", choices=("east-north", "grid"), help="what the velocities point along"
    )
    g.add_argument("--stagger", choices=("none", "c"), help="force or forbid C-grid averaging")
    g.add_argument(
        "--resolution",
        type=spec_value("flow", "resolution"),
        metavar="M",
        help="regridded cell size (data's)",
    )
    g.add_argument("--load", choices=("auto", "eager", "lazy"), help="lazy: dask, out of core")


def flow_options(args: argparse.Namespace) -> dict[str, Any]:
    """The flow file options given on the command line (lists as tuples)."""
    out = {}
    for key in FLOW_FILE_OPTIONS:
        value = getattr(args, key, None)
        if value is not None:
            out[key] = tuple(value) if isinstance(value, list) else value
    return out


def flow_summary(flow) -> list[str]:
    """The loader's account of a flow file (units, depth, window, plane), indented."""
    describe = getattr(flow, "describe", None)
    return [f"  {line}" for line in (describe() if describe else [])]


def add_flow_argument(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    """FLOW: ``double-gyre`` (default), ``multi-gyre``, ``quasi-periodic`` or a file."""
    help_text = f"{FLOW_HELP} (default: double-gyre)"
    if positional:
        parser.add_argument(
            "flow", nargs="?", default="double-gyre", metavar="FLOW", help=help_text
        )
    else:
        parser.add_argument("--flow", default="double-gyre", metavar="FLOW", help=help_text)


def _bounds(low: float | None, high: float | None, above: bool) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if above else '>='} {low:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    return " and ".join(parts)


def number(
    low: float | None = None, high: float | None = None, *, above: bool = False
) -> Callable[[str], float]:
    """An option type: a finite number >= ``low`` (> with ``above``) and <= ``high``."""
    what = " ".join(["a finite number", _bounds(low, high, above)]).strip()

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (high is None or value <= high)
        if low is not None:
            ok = ok and (value > low if above else value >= low)
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """An option type: an integer from ``low`` to ``high``."""
    what = " ".join(["an integer", _bounds(low, high, False)]).strip()

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    parse.__name__ = "integer"
    return parse


#: The longest ``--timeout`` (s): what a command waiting for a vehicle may wait.
MAX_TIMEOUT = 60.0
#: Any finite number of a spec's size (an element of a list option such as ``--start``).
FINITE = number(-MAX_MAGNITUDE, MAX_MAGNITUDE)


def spec_value(section: str, key: str) -> Callable[[str], Any]:
    """An option type for the spec key ``section.key``: its type (an integer, or a finite
    number) and its rule, as the spec file would be checked."""
    kind = type(getattr(MissionSpec(), section))
    f = next(f for f in dataclasses.fields(kind) if f.name == key)
    hint = typing.get_type_hints(kind)[key]
    base = next((a for a in typing.get_args(hint) if a is not type(None)), hint)
    found = f.metadata.get("rule")

    def parse(text: str) -> Any:
        try:
            value = base(text)
        except ValueError:
            what = found.what if found else ("an integer" if base is int else "a number")
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        try:
            read_typed(value, hint)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(type_problem(exc, hint, text)) from None
        if found is not None and not found.ok(value):
            raise argparse.ArgumentTypeError(f"must be {found.what}, got {text!r}")
        return value

    parse.__name__ = key
    return parse


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``dcs-gcs plan: error:
    argument -m: ...``, and where to find the usage) with exit code 2."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """``--connect``, ``--target``, ``--signing-key``, ``--baud``, ``--timeout``."""
    parser.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyX[:BAUD] "
        "(MAVSDK's udpin://HOST:PORT forms too)",
    )
    parser.add_argument(
        "--target", default="1:1", metavar="SYS[:COMP]", help="the vehicle (default 1:1)"
    )
    parser.add_argument("--signing-key", metavar="HEX", help="MAVLink 2 signing key, 64 hex")
    parser.add_argument(
        "--baud", type=integer(50, 10_000_000), help="serial baud rate (default 57600)"
    )
    parser.add_argument(
        "--timeout",
        type=number(0, MAX_TIMEOUT, above=True),
        default=5.0,
        help=f"seconds to wait for the vehicle (5; at most {MAX_TIMEOUT:g})",
    )


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    """Print ``data`` as JSON with ``--json`` (strict: non-finite numbers as null), else the
    readable ``text``."""
    if getattr(args, "json", False):
        sys.stdout.write(jsonfile.dumps(data) + "\n")
    else:
        sys.stdout.write(text.rstrip("\n") + "\n")
    sys.stdout.flush()


def verification(upload: dict[str, Any]) -> str:
    """How an upload summary (``UploadResult.to_dict()``) was checked, in words."""
    if upload.get("verify_error"):
        return f"accepted by the vehicle, not verified ({upload['verify_error']})"
    if not upload["verified"]:
        return "not verified"
    if upload.get("final_ack") is False:
        return "verified by download (the final MISSION_ACK was lost; the vehicle holds it)"
    return "verified by download"
