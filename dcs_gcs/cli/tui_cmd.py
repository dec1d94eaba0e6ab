"""``dcs-gcs tui``: the operator's terminal UI."""

from __future__ import annotations

import argparse
import signal

from dcs_gcs.cli.common import FLOW_HELP, add_flow_options, flow_options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "tui",
        help="the operator's terminal UI (flow, plan, vehicle, reconstruct)",
        description="Keyboard-first terminal UI over the same library calls as the CLI. "
        "Press F1 or ? inside it for every key.",
    )
    p.add_argument(
        "--spec",
        metavar="SPEC.toml",
        help="mission spec to load at start (default: the built-in defaults)",
    )
    p.add_argument(
        "--flow",
        metavar="FLOW",
        help=f"{FLOW_HELP} (default: the spec's flow source)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="do not ask before arming, RTL, or disconnecting or quitting while armed "
        "(scripts; or mission.confirm = false in the spec)",
    )
    p.add_argument(
        "--via",
        choices=("pymavlink", "mavsdk"),
        default="pymavlink",
        help="backend of the Vehicle view's commands and uploads (default: pymavlink)",
    )
    add_flow_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the app; SIGTERM (and SIGINT, which a terminal in raw mode sends only by
    ``kill``) ends it like quitting, with exit code 130 (a planner child is stopped on the
    way out)."""
    from dcs_gcs.tui.app import DcsApp

    app = DcsApp(
        spec_path=args.spec,
        flow=args.flow,
        flow_options=flow_options(args),
        confirm=not args.yes,
        via=args.via,
    )

    def stop(signum, frame) -> None:
        app.call_later(app.exit, return_code=130)

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        app.run()
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return app.return_code or 0
