"""``dcs-gcs export`` and ``dcs-gcs upload``: a plan as a mission, in files or on a vehicle.

``upload`` backends are functions ``(mission, args, progress) -> dict`` listed in
:data:`UPLOADERS` (``--via`` offers their names); the dict holds at least ``items``,
``seconds``, ``retries`` and ``verified``, and ``fence`` (the same for the geofence, which
goes first) when the mission has one. A second backend plugs in by adding one entry.

Both commands check the mission against the plan's geofence first
(:func:`dcs_gcs.mission.fence.prepare_mission`): a mission whose straight legs cross a
keep-out, the land or the domain's edge is refused (exit code 4) and nothing is written or
sent. ``export`` writes the fence into the ``.plan`` (``geoFence``) and, for MAVProxy's
``fence load``, as ``OUT.fence.waypoints`` next to the ``.waypoints``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dcs_gcs.cli.common import add_json_flag, add_link_arguments, emit, integer, verification
from dcs_gcs.errors import DcsError
from dcs_gcs.progress import ProgressBar, ProgressFn

FORMATS = {"plan": ".plan", "wpl": ".waypoints"}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export",
        help="write a plan's mission as QGC .plan and/or QGC WPL 110 .waypoints",
        description="Convert DIR/plan.json into mission items and write them to files.",
    )
    p.add_argument("plan", metavar="DIR/plan.json", help="a plan file, or its directory")
    p.add_argument(
        "--format",
        choices=("plan", "wpl", "both"),
        default="both",
        help="plan: QGroundControl's .plan (JSON, with the geofence); wpl: QGC WPL 110 "
        ".waypoints (MAVProxy's wp load, Mission Planner; the fence as .fence.waypoints); "
        "both (default: both)",
    )
    p.add_argument("--no-fence", action="store_true", help="export no geofence (default: do)")
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        help="output path without extension, or a directory (default: the plan's DIR/mission)",
    )
    add_json_flag(p)
    p.set_defaults(func=cmd_export)

    u = subparsers.add_parser(
        "upload",
        help="upload a plan's mission to a vehicle and verify it by downloading it back",
        description="Upload DIR/plan.json as a mission, download it back and compare.",
    )
    u.add_argument("plan", metavar="DIR/plan.json", help="a plan file, or its directory")
    add_link_arguments(u)
    u.add_argument(
        "--tlog", metavar="FILE", help="record the link to a .tlog (default: record nothing)"
    )
    u.add_argument(
        "--via",
        choices=sorted(UPLOADERS),
        default="pymavlink",
        help="upload backend (default: pymavlink)",
    )
    u.add_argument(
        "--attempts",
        type=integer(1, 100),
        default=3,
        help="start a transfer again after a timeout or a vehicle cancel, up to N times "
        "(default: 3)",
    )
    u.add_argument(
        "--no-fence",
        action="store_true",
        help="upload no geofence (the mission is still checked against it; default: upload it)",
    )
    add_json_flag(u)
    u.set_defaults(func=cmd_upload)


def plan_file(path: str) -> Path:
    """The plan file ``path`` names: itself, or ``path/plan.json`` for a directory."""
    p = Path(path)
    return p / "plan.json" if p.is_dir() else p


def load_plan(path: str):
    """A plan from ``DIR/plan.json`` or ``DIR``."""
    from dcs_gcs.plan import Plan

    return Plan.load(plan_file(path))


# --------------------------------------------------------------------------- export
def export_paths(plan_path: str, output: str | None, fmt: str) -> list[Path]:
    """The files ``export`` writes for ``--format fmt`` and ``-o output``."""
    base = Path(plan_path)
    plan_dir = base if base.is_dir() else base.parent
    if output is None:
        stem = plan_dir / "mission"
    else:
        out = Path(output)
        if out.is_dir():
            stem = out / "mission"
        elif out.suffix in FORMATS.values():
            stem = out.with_suffix("")
        else:
            stem = out
    kinds = ("plan", "wpl") if fmt == "both" else (fmt,)
    return [Path(f"{stem}{FORMATS[k]}") for k in kinds]


def checked_mission(plan: Any, no_fence: bool, path: Path) -> Any:
    """The plan's mission checked against its fence and MAVLink's limits (errors name
    ``path``, the plan file); warnings go to stderr."""
    from dcs_gcs.mission.fence import prepare_mission

    mission, warnings = prepare_mission(plan, fence=False if no_fence else None, where=str(path))
    for text in warnings:
        print(f"dcs-gcs: warning: {text}", file=sys.stderr)
    return mission


def cmd_export(args: argparse.Namespace) -> int:
    from dcs_gcs.mission import write_fence_wpl, write_plan, write_wpl

    plan = load_plan(args.plan)
    mission = checked_mission(plan, args.no_fence, plan_file(args.plan))  # before writing
    paths = export_paths(args.plan, args.output, args.format)
    writes = [(path, write_plan if path.suffix == ".plan" else write_wpl) for path in paths]
    if mission.fence is not None and args.format != "plan":
        wpl = next(p for p in paths if p.suffix == ".waypoints")
        fence_path = wpl.with_suffix(".fence.waypoints")
        writes.append((fence_path, lambda path, m: write_fence_wpl(path, m.fence)))
    for path, write in writes:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write(path, mission)
        except OSError as exc:
            raise DcsError(f"{path}: cannot write ({exc.strerror})") from None
    files = [str(p) for p, _ in writes]
    text = f"{len(mission)} mission items ({len(mission.sensing_seq)} sensing waypoints)\n"
    if mission.fence is not None:
        text += mission.fence.describe() + "\n"
    text += "".join(f"wrote {f}\n" for f in files)
    data = {
        "items": len(mission),
        "sensing": mission.sensing_seq,
        "fence": None if mission.fence is None else mission.fence.vertex_count,
        "files": files,
    }
    emit(args, data, text)
    return 0


# --------------------------------------------------------------------------- upload
def upload_pymavlink(mission: Any, args: argparse.Namespace, progress: ProgressFn) -> dict:
    """Upload with the pymavlink mission client and verify by download."""
    from dcs_gcs.link.connection import connect, parse_target
    from dcs_gcs.link.mission_client import MissionClient
    from dcs_gcs.mission.fence import FENCE_TYPE

    conn = connect(
        args.connect,
        timeout=args.timeout,
        target=parse_target(args.target),
        signing_key=args.signing_key,
        tlog=args.tlog,
        baud=args.baud,
    )
    with conn:
        client = MissionClient(conn, attempts=args.attempts)
        fence = None
        if mission.fence is not None:
            fence = client.upload(
                mission.fence.items(), mission_type=FENCE_TYPE, progress=progress
            ).to_dict()
        result = client.upload(mission.items, home_item=mission.has_home_item, progress=progress)
    return {**result.to_dict(), "fence": fence}


def upload_mavsdk(mission: Any, args: argparse.Namespace, progress: ProgressFn) -> dict:
    """Upload with MAVSDK's MissionRaw and verify by download. MAVSDK opens the link itself,
    or, with ``--tlog``, shares a recorded pymavlink link (its raw transport)."""
    from dcs_gcs.link.connection import MavConnection, parse_target
    from dcs_gcs.link.mavsdk_backend import MavsdkLink, MavsdkUnsupported

    if args.signing_key:
        raise MavsdkUnsupported(
            "MAVSDK 4 has no MAVLink 2 signing: use --via pymavlink with --signing-key"
        )
    target = parse_target(args.target)
    if args.tlog:
        conn = MavConnection(
            args.connect,
            target=target,
            tlog=args.tlog,
            baud=args.baud,
            heartbeat_interval=0.0,  # MAVSDK sends its own (and speaks first)
        )
        with conn, MavsdkLink(conn=conn.open(), target=target, timeout=args.timeout) as link:
            return _mavsdk_upload(link, mission, args, progress)
    link = MavsdkLink(args.connect, target=target, timeout=args.timeout, baud=args.baud)
    with link:
        return _mavsdk_upload(link, mission, args, progress)


def _mavsdk_upload(link: Any, mission: Any, args: argparse.Namespace, progress) -> dict:
    fence = None
    if mission.fence is not None:
        fence = link.upload_fence(mission.fence.items(), attempts=args.attempts).to_dict()
    result = link.upload(
        mission.items, home_item=mission.has_home_item, attempts=args.attempts, progress=progress
    )
    return {**result.to_dict(), "fence": fence}


#: ``--via`` backends: name -> function(mission, args, progress) -> summary dict.
UPLOADERS: dict[str, Callable[[Any, argparse.Namespace, ProgressFn], dict]] = {
    "pymavlink": upload_pymavlink,
    "mavsdk": upload_mavsdk,
}


def cmd_upload(args: argparse.Namespace) -> int:
    plan = load_plan(args.plan)
    mission = checked_mission(plan, args.no_fence, plan_file(args.plan))  # before sending
    with ProgressBar() as bar:
        summary = UPLOADERS[args.via](mission, args, bar)
    summary = {"via": args.via, **summary}
    if summary.get("verify_error"):
        print(
            f"dcs-gcs upload: warning: the vehicle accepted the mission, but the download "
            f"that checks it failed: {summary['verify_error']}",
            file=sys.stderr,
        )
    text = (
        f"uploaded {summary['items']} items via {args.via} in {summary['seconds']:.3f} s, "
        f"{summary['retries']} retries, {summary.get('restarts', 0)} restarts, "
        + verification(summary)
    )
    fence = summary.get("fence")
    if fence:
        text += f"\nuploaded the geofence: {fence['items']} items in {fence['seconds']:.3f} s, " + (
            "verified by download" if fence["verified"] else "not verified"
        )
    emit(args, summary, text)
    return 0
