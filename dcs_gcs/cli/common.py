"""Helpers shared by the command modules: arguments, output, loading.

Every number an option takes is parsed by a type of this module: :func:`number` (finite,
within a range), :func:`integer` (within a range) or :func:`spec_value` (the type and rule
of the spec key the option sets), so a bad number is one line naming the option
(``argument --vmax: must be a number > 0, got 'inf'``) before any work starts.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import sys
import typing
from collections.abc import Callable, Iterator
from typing import Any

from dcs_gcs import jsonfile
from dcs_gcs.errors import DcsError
from dcs_gcs.flow.options import AXES, DEPTH_METHODS, LOADS, STAGGERS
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
        help="metres below the surface (default: the surface level)",
    )
    g.add_argument(
        "--depth-method",
        choices=DEPTH_METHODS,
        help="the level at --depth (default: nearest)",
    )
    g.add_argument(
        "--time",
        nargs=2,
        metavar=("START", "END"),
        help="UTC window, ISO 8601 (default: the whole record)",
    )
    g.add_argument(
        "--bbox",
        type=FINITE,
        nargs=4,
        metavar=("LON0", "LON1", "LAT0", "LAT1"),
        help="region (default: the whole grid)",
    )
    for kind, example in (("length", "km"), ("time", "hours"), ("velocity", "cm/s")):
        g.add_argument(
            f"--{kind}-units",
            metavar="UNITS",
            help=f"{kind} units the file lacks (e.g. {example}; default: the file's)",
        )
    g.add_argument(
        "--velocity",
        nargs=2,
        metavar=("U", "V"),
        help="velocity variable names (default: found by standard_name, else u and v)",
    )
    g.add_argument(
        "--velocity-axes",
        choices=AXES,
        help="what the velocities point along (default: auto, from the file)",
    )
    g.add_argument(
        "--stagger",
        choices=STAGGERS,
        help="force (c) or forbid (none) C-grid averaging (default: auto, from the file)",
    )
    g.add_argument(
        "--resolution",
        type=spec_value("flow", "resolution"),
        metavar="M",
        help="regridded cell size in metres (default: 0, the data's own)",
    )
    g.add_argument(
        "--load",
        choices=LOADS,
        help="lazy: dask, out of core (default: auto, lazy above 2 GiB of velocities)",
    )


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


def add_flow_argument(parser: argparse.ArgumentParser) -> None:
    """``--flow FLOW`` (default ``double-gyre``), the form every command takes; FLOW given
    positionally is accepted too (the older form of ``modes`` and ``waypoints``).
    :func:`flow_argument` reads the two."""
    parser.add_argument(
        "--flow", dest="flow_option", metavar="FLOW", help=f"{FLOW_HELP} (default: double-gyre)"
    )
    parser.add_argument("flow", nargs="?", metavar="FLOW", help="the same as --flow FLOW")


def flow_argument(args: argparse.Namespace, default: str | None = "double-gyre") -> str | None:
    """The FLOW of :func:`add_flow_argument`'s two forms (one line when both are given)."""
    given = [v for v in (args.flow, args.flow_option) if v is not None]
    if len(given) > 1:
        raise DcsError(f"FLOW given twice ({given[0]!r} and --flow {given[1]!r}): give it once")
    return given[0] if given else default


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


class UsageFailure(SystemExit):
    """A bad command line: exit code 2, and the one-line ``message`` (for ``--json``)."""

    def __init__(self, message: str):
        super().__init__(2)
        self.message = message


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``dcs-gcs plan: error:
    argument -m: ...``, and where to find the usage) with exit code 2
    (:class:`UsageFailure`, a ``SystemExit``)."""

    def error(self, message: str) -> typing.NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise UsageFailure(message)


#: The options whose value is a rectangle (four numbers; ``A,B,C,D`` is read as ``A B C D``).
BOX_OPTIONS = ("--keep-out",)


def comma_boxes(argv: list[str]) -> list[str]:
    """``argv`` with ``--keep-out A,B,C,D`` (and ``--keep-out=A,B,C,D``) written as
    ``--keep-out A B C D``, the documented form (the comma form is ``waypoints``'s older
    one, still accepted)."""
    out: list[str] = []
    tokens = iter(argv)
    for token in tokens:
        if token == "--":
            out += [token, *tokens]
            break
        option, eq, value = token.partition("=")
        if option in BOX_OPTIONS and not eq:
            value = next(tokens, None)
            if value is None:
                out.append(token)
                break
        if option in BOX_OPTIONS and "," in value:
            out += [option, *value.split(",")]
        elif option in BOX_OPTIONS and not eq:
            out += [token, value]
        else:
            out.append(token)
    return out


def add_keep_out_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--keep-out XMIN XMAX YMIN YMAX``, repeatable (a list of 4-lists, or None)."""
    parser.add_argument(
        "--keep-out",
        type=FINITE,
        nargs=4,
        action="append",
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help=f"{help_text}; repeatable, XMIN,XMAX,YMIN,YMAX is read the same",
    )


def _link_value(parse: Callable[[str], Any], name: str) -> Callable[[str], str]:
    """An option type that checks the text with ``parse`` (a link parser, imported when
    the option is given) and keeps it: a bad value is a bad argument (exit code 2)."""

    def check(text: str) -> str:
        try:
            parse(text)
        except DcsError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text

    check.__name__ = name
    return check


def _url(text: str) -> Any:
    from dcs_gcs.link.connection import ConnectionUrl

    return ConnectionUrl.parse(text)


def _target(text: str) -> Any:
    from dcs_gcs.link.connection import parse_target

    return parse_target(text)


def _signing_key(text: str) -> Any:
    from dcs_gcs.link.connection import parse_signing_key

    return parse_signing_key(text)


CONNECTION_URL = _link_value(_url, "URL")
TARGET = _link_value(_target, "target")
SIGNING_KEY = _link_value(_signing_key, "signing key")


def add_signing_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--signing-key", type=SIGNING_KEY, metavar="HEX", help=help_text)


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """``--connect``, ``--target``, ``--signing-key``, ``--baud``, ``--timeout``."""
    parser.add_argument(
        "--connect",
        required=True,
        type=CONNECTION_URL,
        metavar="URL",
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyX[:BAUD] "
        "(MAVSDK's udpin://HOST:PORT forms too; required)",
    )
    parser.add_argument(
        "--target",
        type=TARGET,
        default="1:1",
        metavar="SYS[:COMP]",
        help="the vehicle (default: 1:1)",
    )
    add_signing_argument(parser, "MAVLink 2 signing key, 64 hex digits (default: unsigned)")
    parser.add_argument(
        "--baud",
        type=integer(50, 10_000_000),
        help="serial baud rate (default: the URL's, else 57600)",
    )
    parser.add_argument(
        "--timeout",
        type=number(0, MAX_TIMEOUT, above=True),
        default=5.0,
        help=f"seconds to wait for the vehicle (default: 5; at most {MAX_TIMEOUT:g})",
    )


def json_requested(argv: list[str]) -> bool:
    """Whether ``--json`` is among the options of ``argv`` (before a ``--``)."""
    for token in argv:
        if token == "--":
            return False
        if token == "--json":
            return True
    return False


def emit_error(message: str, code: int) -> None:
    """A failure as ``--json`` reports it: one object ``{"error": ..., "exit": N}`` on
    stdout (the one line on stderr is written too, by the caller)."""
    sys.stdout.write(jsonfile.dumps({"error": message, "exit": code}) + "\n")
    sys.stdout.flush()


@contextlib.contextmanager
def blas_threads() -> Iterator[None]:
    """One BLAS / OpenMP thread within the block: for the libraries loaded now
    (threadpoolctl), those loaded later and the child processes started (the environment),
    unless the user set a thread count in the environment (``OMP_NUM_THREADS``,
    ``OPENBLAS_NUM_THREADS`` or ``MKL_NUM_THREADS``), which is then left as it is. On a few
    busy cores a BLAS thread pool is several times slower than one thread (the randomised
    POD of the double gyre: see ``bench/bench_cli.py``)."""
    from threadpoolctl import threadpool_limits

    from dcs_gcs.planner_process import THREAD_VARS, single_threaded_children

    if any(os.environ.get(var) for var in THREAD_VARS):
        yield
        return
    with single_threaded_children(), threadpool_limits(limits=1):
        yield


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
