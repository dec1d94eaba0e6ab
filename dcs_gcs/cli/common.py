"""Helpers shared by the command modules: arguments, output, loading."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

#: What FLOW may be, for every command's help.
FLOW_HELP = "'double-gyre', 'multi-gyre' or a .npz / .nc flow file"


def add_flow_argument(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    """FLOW: ``double-gyre`` (default), ``multi-gyre`` or a ``.npz`` / ``.nc`` file."""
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
