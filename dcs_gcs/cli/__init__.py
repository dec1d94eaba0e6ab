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
from dcs_gcs.cli.common import (
    OneLineParser,
    UsageFailure,
    blas_threads,
    comma_boxes,
    emit_error,
    json_requested,
)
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
    """Run the CLI; bad input is one line on stderr and a non-zero exit code (with
    ``--json``, also one object ``{"error": ..., "exit": N}`` on stdout). The command runs
    with one BLAS thread (:func:`~dcs_gcs.cli.common.blas_threads`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = json_requested(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(comma_boxes(argv))
    except UsageFailure as exc:  # a bad argument: one line, exit code 2
        if as_json:
            emit_error(exc.message, exc.code)
        return exc.code
    except SystemExit as exc:  # --help / --version (0)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        with blas_threads():
            return int(args.func(args) or 0)
    except DcsError as exc:
        return _failed(args, str(exc), exc.exit_code, as_json)
    except KeyboardInterrupt:
        return _failed(args, "interrupted", 130, as_json)
    except Exception:
        if interrupt.requested():  # a native library turned the interrupt into its own error
            return _failed(args, "interrupted", 130, as_json)
        raise


def _failed(args: argparse.Namespace, message: str, code: int, as_json: bool) -> int:
    if code == 130:
        print(f"dcs-gcs {args.command}: {message}", file=sys.stderr)
    else:
        print(f"dcs-gcs {args.command}: error: {message}", file=sys.stderr)
    if as_json:
        emit_error(message, code)
    return code


if __name__ == "__main__":
    sys.exit(main())
