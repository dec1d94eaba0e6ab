"""The ``dcs-gcs`` command: one sub-command module per stage of the mission.

Each module in ``COMMAND_MODULES`` has ``register(subparsers)``, which adds its
sub-commands with ``set_defaults(func=...)``; a command function takes the parsed
arguments and returns an exit code. Modules import heavy libraries inside their command
functions so that ``dcs-gcs --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from dcs_gcs import __version__, interrupt
from dcs_gcs.cli.common import OneLineParser
from dcs_gcs.errors import DcsError

COMMAND_MODULES: tuple[str, ...] = (
    "dcs_gcs.cli.science",
    "dcs_gcs.cli.planning",
    "dcs_gcs.cli.mission_cmds",
    "dcs_gcs.cli.flight_cmds",
    "dcs_gcs.cli.tui_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="dcs-gcs",
        description="Ground-control mission planner for dynamic compressed sensing of flows.",
    )
    parser.add_argument("--version", action="version", version=f"dcs-gcs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; bad input is one line on stderr and a non-zero exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a bad argument (one line, 2), or --help / --version (0)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except DcsError as exc:
        print(f"dcs-gcs {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"dcs-gcs {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if interrupt.requested():  # a native library turned the interrupt into its own error
            print(f"dcs-gcs {args.command}: interrupted", file=sys.stderr)
            return 130
        raise


if __name__ == "__main__":
    sys.exit(main())
