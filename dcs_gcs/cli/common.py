"""Helpers shared by the command modules: arguments, output, loading."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import FlowField, load_flow


def add_flow_argument(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    """FLOW: ``double-gyre`` (default) or a ``.npz`` / ``.nc`` file."""
    help_text = "'double-gyre' (default) or a .npz / .nc flow file"
    if positional:
        parser.add_argument(
            "flow", nargs="?", default="double-gyre", metavar="FLOW", help=help_text
        )
    else:
        parser.add_argument("--flow", default="double-gyre", metavar="FLOW", help=help_text)


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def open_flow(source: str) -> FlowField:
    """Load a flow, turning any unreadable input into a one-line :class:`DcsError`."""
    try:
        return load_flow(source)
    except DcsError:
        raise
    except (OSError, ValueError) as exc:
        raise DcsError(f"{source}: {exc}") from None


def emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    """Print ``data`` as JSON with ``--json``, else the readable ``text``."""
    if getattr(args, "json", False):
        json.dump(data, sys.stdout, indent=None)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(text.rstrip("\n") + "\n")
    sys.stdout.flush()
