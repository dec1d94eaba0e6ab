"""Helpers shared by the command modules: arguments, output, loading."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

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
    g.add_argument("--depth", type=float, metavar="M", help="metres below the surface (surface)")
    g.add_argument(
        "--depth-method", choices=("nearest", "interpolate"), help="level at --depth (nearest)"
    )
    g.add_argument("--time", nargs=2, metavar=("START", "END"), help="UTC window, ISO 8601")
    g.add_argument(
        "--bbox", type=float, nargs=4, metavar=("LON0", "LON1", "LAT0", "LAT1"), help="region"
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
    g.add_argument("--resolution", type=float, metavar="M", help="regridded cell size (data's)")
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
    parser.add_argument("--baud", type=int, help="serial baud rate (default 57600)")
    parser.add_argument(
        "--timeout", type=float, default=5.0, help="seconds to wait for the vehicle (5)"
    )


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    """Print ``data`` as JSON with ``--json``, else the readable ``text``."""
    if getattr(args, "json", False):
        json.dump(data, sys.stdout, indent=None)
        sys.stdout.write("\n")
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
