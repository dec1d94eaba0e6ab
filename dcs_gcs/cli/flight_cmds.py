"""``dcs-gcs fly``, ``dcs-gcs reconstruct`` and ``dcs-gcs demo``: the closed loop.

``fly`` flies a plan on a vehicle (mission or offboard, pymavlink or MAVSDK) and records
the link to a ``.tlog``, after the operator confirms on a terminal what it is about to do
(``--yes`` or ``mission.confirm = false`` for scripts; without a terminal and without
either it refuses with exit code 2 and sends nothing); a start off the plan's flow time
(:mod:`dcs_gcs.link.flow_clock`) is refused with exit code 4 unless ``--off-schedule``
(or the operator, asked on a terminal) says to wait, to re-time the plan
(:func:`dcs_gcs.retime.retime_plan`) or to go anyway; ``reconstruct`` rebuilds the flow
from such a log, next to the reconstruction from the planned path (the paper's Fig. 8);
``demo`` does everything on the built-in double gyre: plan, start ``dcs-sitl`` as a child
process, fly, reconstruct, summarise (its own simulated vehicle: no confirmation). SIGTERM
is handled like Ctrl-C (the vehicle is put in HOLD, child processes are stopped; a clean-up
that hangs is cut short after :data:`CLEANUP_GRACE` seconds or at a second Ctrl-C), and
every error is one line with an exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from dcs_gcs import interrupt
from dcs_gcs.cli.common import (
    add_json_flag,
    add_link_arguments,
    add_signing_argument,
    emit,
    integer,
    number,
    spec_value,
    verification,
)
from dcs_gcs.errors import DcsError, output_directory
from dcs_gcs.progress import ProgressBar
from dcs_gcs.spec import MAX_MAGNITUDE
from sitl.options import SENSOR_NOISE

MODE_HELP = (
    "mission: upload and run it; offboard: stream the trajectory as setpoints (default: mission)"
)
VIA_HELP = "pymavlink or MAVSDK 4 (no signing) (default: pymavlink)"
DEMO_SPEEDUP = 20.0
#: What ``fly`` does when the start is off the plan's flow time.
OFF_SCHEDULE = ("ask", "refuse", "wait", "retime", "go")
#: Seconds the clean-up after Ctrl-C / SIGTERM may take before the process ends anyway.
CLEANUP_GRACE = 10.0


def register(subparsers: argparse._SubParsersAction) -> None:
    f = subparsers.add_parser(
        "fly",
        help="fly a plan on a vehicle (mission or offboard) and record the link",
        description="Upload (mission) or stream (offboard) DIR/plan.json with its geofence, "
        "arm, run it to the end with the vehicle left in HOLD, and record every message to a "
        ".tlog. Asks for confirmation on a terminal first.",
    )
    f.add_argument("plan", metavar="DIR/plan.json", help="a plan file, or its directory")
    add_link_arguments(f)
    f.add_argument("--mode", choices=("mission", "offboard"), default="mission", help=MODE_HELP)
    f.add_argument("--via", choices=("pymavlink", "mavsdk"), default="pymavlink", help=VIA_HELP)
    f.add_argument(
        "--log", metavar="FILE", help="the .tlog to write (default: the plan's DIR/flight.tlog)"
    )
    f.add_argument("--no-log", action="store_true", help="record nothing")
    f.add_argument("--no-arm", action="store_true", help="do not arm the vehicle")
    f.add_argument(
        "-y",
        "--yes",
        action="store_true",
        help="do not ask before uploading and arming (scripts; or mission.confirm = false)",
    )
    f.add_argument(
        "--no-fence",
        action="store_true",
        help="do not upload the geofence (the mission is still checked against it)",
    )
    f.add_argument(
        "--off-schedule",
        choices=OFF_SCHEDULE,
        default="ask",
        help="when the flow time at the start is off the plan's t0 by more than "
        "mission.start_tolerance: ask (on a terminal; else refuse, exit 4), refuse, wait "
        "(an early start on a running clock: count down to the scheduled start), retime "
        "(re-solve the plan for the flow time at the start, upload, go) or go (fly off "
        "schedule, flagged) (default: ask)",
    )
    f.add_argument(
        "--start-tolerance",
        type=spec_value("mission", "start_tolerance"),
        metavar="S",
        help="seconds the start may be off the plan's t0 (default: the plan's "
        "mission.start_tolerance, 5 unless its spec says)",
    )
    f.add_argument(
        "--rate",
        type=number(0, 1000, above=True),
        default=20.0,
        help="offboard setpoints per vehicle second (default: 20; at most 1000)",
    )
    f.add_argument(
        "--attempts",
        type=integer(1, 100),
        default=3,
        help="upload attempts after transient failures (default: 3)",
    )
    add_json_flag(f)
    f.set_defaults(func=cmd_fly)

    r = subparsers.add_parser(
        "reconstruct",
        help="reconstruct the flow from a flight log and compare with the planned path",
        description="Reconstruct the whole flow field from the flow samples in LOG.tlog and "
        "from the planned path's samples, side by side (the paper's Fig. 8).",
    )
    r.add_argument("log", metavar="LOG.tlog")
    r.add_argument(
        "--plan",
        metavar="DIR/plan.json",
        help="the flown plan (default: the re-timed plan the log's LOG.json names)",
    )
    r.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="figure directory (default: LOG-reconstruction beside the log, out/flight-"
        "reconstruction for out/flight.tlog: a plan's own reconstruction.png is never replaced)",
    )
    r.add_argument(
        "--no-figures", action="store_true", help="write no figures (default: three PNG)"
    )
    r.add_argument(
        "--t0",
        type=spec_value("trajectory", "t0"),
        help="flow time at the time origin (default: the plan's first time)",
    )
    r.add_argument(
        "--time-origin",
        default="auto",
        metavar="auto|boot|start|SECONDS",
        help="flow time of the samples: auto (default: the vehicle's flow clock in the log, "
        "else its UTC and the plan's epoch, else the flight's start as t0), or the vehicle "
        "time of t0: boot (its clock's zero), start (when the flight began) or seconds",
    )
    r.add_argument(
        "--keep-outside-record",
        action="store_true",
        help="keep the samples outside a finite flow record (left out by default)",
    )
    add_json_flag(r)
    r.set_defaults(func=cmd_reconstruct)

    d = subparsers.add_parser(
        "demo",
        help="plan, fly on the built-in SITL, log and reconstruct: the whole loop",
        description="Plan a mission on the built-in double gyre, start dcs-sitl as a child "
        "process, fly the plan at a speed-up, log it, reconstruct the flow and write the "
        "figures.",
    )
    d.add_argument(
        "-o", "--output", default="demo-out", metavar="DIR", help="output (default: demo-out)"
    )
    d.add_argument(
        "--speedup",
        type=number(0, 1000, above=True),
        default=DEMO_SPEEDUP,
        help="SITL speed-up asked for (default: 20; at most 1000); the one achieved is printed",
    )
    d.add_argument("--mode", choices=("mission", "offboard"), default="mission", help=MODE_HELP)
    d.add_argument("--via", choices=("pymavlink", "mavsdk"), default="pymavlink", help=VIA_HELP)
    d.add_argument(
        "--spec",
        metavar="SPEC.toml",
        help="mission spec (default: the built-in defaults, double gyre, m = 5)",
    )
    d.add_argument(
        "--plan",
        metavar="DIR/plan.json",
        help="fly this plan instead of planning one (default: plan one)",
    )
    add_signing_argument(
        d,
        "sign the link (MAVLink 2, 64 hex digits): the SITL and the ground station (default: "
        "unsigned)",
    )
    d.add_argument(
        "--noise",
        type=number(0, 10),
        default=SENSOR_NOISE,
        help=f"flow-sensor noise as a fraction of the flow's RMS speed (default: {SENSOR_NOISE:g})",
    )
    add_json_flag(d)
    d.set_defaults(func=cmd_demo)


@contextlib.contextmanager
def interrupt_handling(
    force: Callable[[], None] | None = None, grace: float = CLEANUP_GRACE
) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt, so that the clean-up
    runs (the vehicle put in HOLD, child processes stopped). Should the process still be
    running ``grace`` seconds after the first signal, or at a second signal, ``force()``
    runs (e.g. kill the child processes) and it exits with 130 at once."""
    interrupted = threading.Event()

    def end_now() -> None:
        print("dcs-gcs: the clean-up did not finish: ending now", file=sys.stderr, flush=True)
        if force is not None:
            with contextlib.suppress(Exception):
                force()
        os._exit(130)

    def handler(signum, frame):
        if interrupted.is_set():
            end_now()
        interrupted.set()
        timer = threading.Timer(grace, end_now)
        timer.daemon = True
        timer.start()
        interrupt.interrupted(signum)  # raises, or (inside an IPOPT solve) ends it

    with interrupt.handling(handler):
        yield


# --------------------------------------------------------------------------- fly
def cmd_fly(args: argparse.Namespace) -> int:
    from dcs_gcs.cli.mission_cmds import load_plan
    from dcs_gcs.link.connection import parse_target
    from dcs_gcs.link.fly import fly

    plan = load_plan(args.plan)
    confirm = operator_confirmation(args.yes or not plan.spec.mission.confirm, "fly")
    tolerance = args.start_tolerance
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise DcsError(f"--start-tolerance must be a number of seconds >= 0, got {tolerance}")
    base = Path(args.plan)
    log = None
    if not args.no_log:
        log = (
            Path(args.log) if args.log else (base if base.is_dir() else base.parent) / "flight.tlog"
        )
        _check_writable(log)
    with interrupt_handling(), ProgressBar(width=16, label_width=46) as bar:
        result = fly(
            plan,
            args.connect,
            mode=args.mode,
            via=args.via,
            log=log,
            arm=not args.no_arm,
            progress=bar,
            target=parse_target(args.target),
            signing_key=args.signing_key,
            timeout=args.timeout,
            rate=args.rate,
            attempts=args.attempts,
            baud=args.baud,
            fence=False if args.no_fence else None,
            confirm=confirm,
            schedule=off_schedule(args.off_schedule, plan, bar),
            start_tolerance=tolerance,
        )
    emit(args, result.to_dict(), _flight_text(result))
    return 0


def off_schedule(action: str, plan: Any, progress: Any = None) -> Callable[[Any], Any]:
    """``fly``'s ``schedule(check)``: what to do with a start off the plan's flow time
    (:data:`OFF_SCHEDULE`; ``ask`` asks on a terminal and refuses without one). Says what it
    does on stderr; re-timing prints the new plan's costs."""

    def say(text: str) -> None:
        print(f"\ndcs-gcs fly: {text}", file=sys.stderr, flush=True)

    def decide(check: Any) -> Any:
        say(f"off schedule: {check.describe()}")
        for note in check.notes:
            say(f"note: {note}")
        choice = action
        if choice == "ask":
            choice = _ask_schedule(check)
        if choice == "wait" and not check.can_wait:
            say("waiting cannot help: the vehicle's clock does not run toward t0")
            return None
        if choice == "wait":
            say(f"waiting {check.wait_seconds:.1f} s (vehicle time) for the scheduled start")
            return "wait"
        if choice == "go":
            say("flying off schedule as asked (flagged in the log and by reconstruct)")
            return "go"
        if choice == "retime":
            from dcs_gcs.link.flow_clock import RETIME_MARGIN

            return _retime(plan, check.retime_target(RETIME_MARGIN), say, progress)
        return None

    return decide


def _ask_schedule(check: Any) -> str:
    """The operator's choice on a terminal (refuse without one)."""
    if not (sys.stdin.isatty() and sys.stderr.isatty()):
        return "refuse"
    keys = {"r": "retime", "g": "go", "n": "refuse", "": "refuse"}
    if check.can_wait:
        keys["w"] = "wait"
    offer = (
        "[w]ait for the scheduled start, " if check.can_wait else ""
    ) + "[r]e-time the plan, [g]o anyway, [N]o? "
    sys.stderr.write(offer)
    sys.stderr.flush()
    return keys.get(sys.stdin.readline().strip().lower()[:1], "refuse")


def _retime(plan: Any, t0: float, say: Callable[[str], None], progress: Any) -> Any:
    from dcs_gcs.retime import retime_plan

    say(f"re-timing the plan from t0 = {plan.window[0]:.6g} to {t0:.6g} ...")
    new = retime_plan(plan, t0, progress=progress)
    old = plan.costs
    say(
        f"re-timed in {new.solver['retime_seconds']:.1f} s: {new.costs.line()} (was "
        f"{old.line()}); flying it"
    )
    return new


def operator_confirmation(assume_yes: bool, command: str) -> Callable[[str, list[str]], bool]:
    """The ``confirm(summary, warnings)`` of a command that arms or moves a vehicle.

    With ``assume_yes`` it prints the summary and warnings on stderr and goes on; else it
    asks on the terminal (y/N). Without a terminal and without ``assume_yes`` it refuses at
    once (:class:`DcsError`, exit code 2): it never waits for input that cannot come.
    """
    if not assume_yes and not (sys.stdin.isatty() and sys.stderr.isatty()):
        raise DcsError(
            f"{command} arms and moves the vehicle: run it on a terminal to confirm, or pass "
            "--yes (or set mission.confirm = false in the spec)"
        )

    def confirm(summary: str, warnings: list[str]) -> bool:
        for text in warnings:
            print(f"dcs-gcs {command}: warning: {text}", file=sys.stderr, flush=True)
        if assume_yes:
            print(f"dcs-gcs {command}: {summary}", file=sys.stderr, flush=True)
            return True
        print(f"\n{summary}", file=sys.stderr, flush=True)
        sys.stderr.write("Go ahead? [y/N] ")
        sys.stderr.flush()
        answer = sys.stdin.readline()
        return answer.strip().lower() in ("y", "yes")

    return confirm


def _check_writable(path: Path) -> None:
    if not path.parent.is_dir():
        raise DcsError(f"{path}: the directory {path.parent} does not exist")


def _flight_text(r: Any) -> str:
    lines = [f"flew {r.mode} via {r.via} in {r.seconds:.1f} s (vehicle clock x{r.speedup:.3g})"]
    if r.upload:
        u = r.upload
        lines.append(
            f"  upload: {u['items']} items in {u['seconds']:.3f} s, {u['retries']} retries, "
            + verification(u)
        )
        lines.append(f"  mission: {r.reached} of {r.items} items reached")
    if r.offboard:
        o = r.offboard
        lines.append(
            f"  offboard: {o['setpoints']} setpoints at {o['rate']:g} Hz, {o['late']} late, "
            f"longest gap {o['max_gap']:.3f} s"
        )
    if r.start_time is not None and r.end_time is not None:
        lines.append(f"  vehicle time {r.start_time:.2f} s to {r.end_time:.2f} s")
    lines.append(f"  {len(r.samples)} flow samples, {len(r.track)} position fixes")
    if r.offset_mean is not None:
        lines.append(
            f"  track offset from plan: mean {r.offset_mean:.2f} m, max {r.offset_max:.2f} m"
        )
    if r.fence:
        f = r.fence
        lines.insert(
            1,
            f"  fence: {f['items']} items ({f['polygons']} polygons) in {f['seconds']:.3f} s, "
            + ("verified" if f["verified"] else "not verified"),
        )
    lines += _schedule_lines(r)
    if r.aborted:
        lines.append(f"  aborted: {r.aborted} (vehicle left in HOLD)")
    if r.log is not None:
        lines.append(f"  log: {r.log}")
    return "\n".join(lines)


def _schedule_lines(r: Any) -> list[str]:
    """The flight's flow clock: the start check and what was done, the flow window beside
    the plan's, the arrivals against the schedule, the epoch."""
    out = []
    sched = r.schedule or {}
    check = sched.get("check")
    if check:
        action = sched.get("action", "on time")
        offset = check["offset"]
        said = {
            "on time": f"on time ({offset:+.1f} s, tolerance {check['tolerance']:g} s)",
            "wait": f"{-offset:.1f} s early: waited for the scheduled start",
            "go": f"OFF SCHEDULE: {abs(offset):.1f} s {'late' if offset > 0 else 'early'}, "
            "flown anyway",
            "retime": "",
        }[action]
        if action == "retime":
            rt = sched["retimed"]
            said = (
                f"{abs(offset):.1f} s {'late' if offset > 0 else 'early'}: plan re-timed from "
                f"t0 = {rt['from_t0']:.6g} to {rt['to_t0']:.6g} (D {rt['costs']['D']:.4g}, "
                f"F {rt['costs']['F']:.4g}, J {rt['costs']['J']:.4g}, {rt['seconds']:.1f} s)"
            )
        out.append(f"  start: {said} by {check['source']} clock")
    if r.plan is not None and r.flow_window is not None:
        (f0, f1), (p0, p1) = r.flow_window, r.plan.window
        out.append(f"  flow time flown {f0:.6g}-{f1:.6g} (plan {p0:.6g}-{p1:.6g})")
    if r.arrivals:
        worst = max(r.arrivals, key=lambda a: abs(a.behind))
        out.append(f"  first sensing {r.arrivals[0].text()}")
        if len(r.arrivals) > 1:
            out.append(f"  largest offset: {worst.text()}")
    if r.epoch:
        source = r.clock.get("epoch_source") or "flow"
        out.append(f"  epoch (flow time 0): {r.epoch} ({source})")
    return out


# --------------------------------------------------------------------------- reconstruct
def _time_origin(text: str) -> float | str:
    if text == "auto":
        return "auto"
    if text == "boot":
        return 0.0
    if text == "start":
        return "start"
    try:
        value = float(text)
    except ValueError:
        raise DcsError(f"--time-origin {text!r}: expected auto, boot, start or seconds") from None
    if not (math.isfinite(value) and abs(value) <= MAX_MAGNITUDE):
        raise DcsError(f"--time-origin {text!r}: expected a finite number of seconds")
    return value


def cmd_reconstruct(args: argparse.Namespace) -> int:
    from dcs_gcs.analysis import review_flight
    from dcs_gcs.link.flight_log import read_flight

    origin = _time_origin(args.time_origin)
    plan, note = _reviewed_plan(args.log, args.plan)
    flight = read_flight(args.log, plan, t0=args.t0, time_origin=origin)
    figures = contextlib.nullcontext(None)
    if not args.no_figures:
        figures = output_directory(args.output or reconstruction_folder(args.log))
    with figures as outdir, ProgressBar() as bar:
        review = review_flight(
            plan, flight, outdir=outdir, progress=bar, keep_outside_record=args.keep_outside_record
        )
    _warn_json(args, review.warnings)
    data = {**review.to_dict(), "clock": flight.mapping, "plan_t0": plan.window[0]}
    emit(args, data, _review_text(review, flight, plan, note))
    return 0


def reconstruction_folder(log: str | Path) -> Path:
    """Where ``reconstruct`` writes its figures by default: ``LOG-reconstruction`` beside
    the log (``out/flight.tlog`` -> ``out/flight-reconstruction/``), so that they replace
    neither a plan's own ``reconstruction.png`` nor another flight's."""
    log = Path(log)
    return log.parent / f"{log.stem}-reconstruction"


def _warn_json(args: argparse.Namespace, warnings: list[Any]) -> None:
    """With ``--json`` the warnings (:class:`~dcs_gcs.reconstruct.ModelWarning`) are in the
    JSON, and on stderr (the text has them too)."""
    if getattr(args, "json", False):
        for w in warnings:
            print(f"dcs-gcs {args.command}: warning: {w.message}", file=sys.stderr)


def _reviewed_plan(log: str, given: str | None) -> tuple[Any, str]:
    """The plan to review a log against, and a note: the re-timed plan the flight flew (its
    sidecar names it) unless another is given; ``--plan`` is needed otherwise."""
    from dcs_gcs.cli.mission_cmds import load_plan
    from dcs_gcs.link.flight_log import flown_plan

    flown = flown_plan(log) if Path(log).is_file() else None
    if given is None:
        if flown is None:
            raise DcsError(f"{log}: the log names no flown plan: give --plan DIR/plan.json")
        return flown, f"plan: the re-timed plan the flight flew (t0 = {flown.window[0]:.6g})"
    plan = load_plan(given)
    if flown is not None and abs(flown.window[0] - plan.window[0]) > 1e-9:
        return plan, (
            f"warning: the flight flew a plan re-timed to t0 = {flown.window[0]:.6g} (the "
            f"log's {Path(log).name}.plan.json), reviewed against --plan with t0 = "
            f"{plan.window[0]:.6g} as asked"
        )
    return plan, ""


def _review_text(r: Any, flight: Any = None, plan: Any = None, note: str = "") -> str:
    from dcs_gcs.link.flight_log import MAPPING_TEXT

    lines = [note] if note else []
    if flight is not None and plan is not None and r.screen is not None:
        sc = r.screen
        flown = "-" if sc.flow_window is None else "{:.6g}-{:.6g}".format(*sc.flow_window)
        lines.append(
            f"flow time: flight {flown}, plan {plan.window[0]:.6g}-{plan.window[1]:.6g} "
            f"({MAPPING_TEXT[flight.mapping]})"
        )
    lines += [
        f"{r.samples} flow samples: reconstruction error {r.error:.4g} "
        f"(floor {r.floor:.4g}, {r.ratio:.2f}x)",
        f"planned path ({r.planned_samples} samples): error {r.planned_error:.4g} "
        f"({r.planned_error / r.floor:.2f}x floor)",
        f"noise sigma {r.sigma:.3g} ({r.noise_source})",
    ]
    if r.report is not None:  # the flown samples' figures over the record and the window
        lines.append(f"flown: {r.report.describe()}")
    if r.offset_mean is not None:
        lines.append(
            f"track offset from plan: mean {r.offset_mean:.2f} m, max {r.offset_max:.2f} m"
        )
    lines += r.notes + [f"warning: {w.message}" for w in r.warnings]
    lines += [f"wrote {p}" for p in r.figures]
    lines.append(f"{r.seconds:.1f} s")
    return "\n".join(lines)


# --------------------------------------------------------------------------- demo
def _stage(n: int, total: int, text: str) -> None:
    print(f"[{n}/{total}] {text}", file=sys.stderr, flush=True)


def cmd_demo(args: argparse.Namespace) -> int:
    key = None
    if args.signing_key:
        from dcs_gcs.link.connection import parse_signing_key
        from dcs_gcs.link.mavsdk_backend import MavsdkUnsupported

        key = parse_signing_key(args.signing_key).hex()
        if args.via == "mavsdk":
            raise MavsdkUnsupported(
                "MAVSDK 4 has no MAVLink 2 signing: use --via pymavlink with --signing-key"
            )
    with output_directory(args.output) as out:
        return _demo(args, out, key)


def _demo(args: argparse.Namespace, out: Path, key: str | None) -> int:
    from dcs_gcs.analysis import reference_flow, review_flight
    from dcs_gcs.cli.mission_cmds import load_plan
    from dcs_gcs.link.flight_log import read_flight
    from dcs_gcs.link.fly import fly
    from dcs_gcs.mission.sitl import sitl_arguments
    from dcs_gcs.spec import MissionSpec
    from sitl.launcher import SitlProcess
    from sitl.vehicle import SitlError

    started = time.perf_counter()
    total = 4
    children: list[SitlProcess] = []
    with interrupt_handling(force=lambda: [child.kill() for child in children]):
        # 1. plan (its flow's reference kept for the reconstruction)
        reference = None
        if args.plan:
            plan = load_plan(args.plan)
            _stage(1, total, f"plan: {args.plan}")
        else:
            from dcs_gcs.planner import build_reference, plan_mission

            spec = MissionSpec.load(args.spec) if args.spec else MissionSpec()
            _stage(1, total, f"planning on {spec.flow.source} (m={spec.planner.m})")
            with ProgressBar(lines=True) as bar:
                reference = build_reference(spec)
                plan = plan_mission(spec, progress=bar, context=reference)
        plan_path = out / "plan.json"
        plan.save(plan_path)
        t_plan = time.perf_counter() - started

        # 2-3. vehicle and flight
        flow = reference.flow if reference else reference_flow(plan.spec)
        sitl_args, params = sitl_arguments(
            plan.spec, plan, speedup=args.speedup, noise=args.noise, flow=flow
        )
        if key:
            sitl_args += ["--signing-key", key]
        sitl = SitlProcess(["--connect", "udpin:127.0.0.1:0", *sitl_args])  # it picks a port
        children.append(sitl)
        log = out / "flight.tlog"
        try:
            try:
                sitl.start()
            except SitlError as exc:
                raise DcsError(f"dcs-sitl: {exc}") from None
            port = sitl.local_port
            _stage(
                2,
                total,
                f"dcs-sitl started (pid {sitl.pid}, udp port {port}, x{args.speedup:g} asked)",
            )
            _stage(3, total, f"flying {args.mode} via {args.via}")
            with ProgressBar() as bar:
                flight = fly(
                    plan,
                    sitl.gcs_url,
                    mode=args.mode,
                    via=args.via,
                    log=log,
                    progress=bar,
                    timeout=10.0,
                    signing_key=args.signing_key,
                )
        finally:
            sitl.stop()
        # 4. reconstruct
        _stage(4, total, "reconstructing")
        flown = read_flight(log, plan)
        with ProgressBar() as bar:
            review = review_flight(plan, flown, reference=reference, outdir=out, progress=bar)
    summary = {
        "plan": str(plan_path),
        "waypoints": plan.ordered_waypoints.tolist(),
        "costs": plan.costs.to_dict(),
        "plan_seconds": t_plan,
        "sitl": {
            "pid": sitl.pid,
            "address": sitl.info.get("local"),
            "speedup": args.speedup,
            "speedup_achieved": flight.speedup,
            "params": params,
            "signed": bool(args.signing_key),
        },
        "flight": flight.to_dict(),
        "reconstruction": review.to_dict(),
        "seconds": time.perf_counter() - started,
    }
    _warn_json(args, review.warnings)
    emit(args, summary, _demo_text(plan, flight, review, summary))
    return 0


#: An achieved speed-up below this fraction of the one asked for is said as a warning.
SLOW_SITL = 0.8


def speedup_lines(achieved: float | None, asked: float) -> tuple[str, list[str]]:
    """``x19.8 of x20 asked``: the vehicle clock's rate against the wall clock that the
    flight measured, beside the SITL's ``--speedup``; and a warning when it fell short (a
    busy machine: the vehicle's times hold, the wall time is longer)."""
    if achieved is None or not math.isfinite(achieved):
        return f"x{asked:g} asked, achieved not measured", []
    text = f"x{achieved:.3g} of x{asked:g} asked"
    if achieved >= SLOW_SITL * asked:
        return text, []
    return text, [
        f"warning: the SITL ran at x{achieved:.3g}, below the x{asked:g} asked (a busy "
        "machine): the flight's vehicle times hold, its wall time was longer"
    ]


def _demo_text(plan: Any, flight: Any, review: Any, s: dict) -> str:
    from dcs_gcs.link.fly import sidecar_path

    wps = ", ".join(f"({x:.2f}, {y:.2f})" for x, y in plan.ordered_waypoints)
    lines = [
        f"plan: {len(plan.ordered_waypoints)} waypoints in visiting order {wps}",
        f"  costs {plan.costs.line()} ({s['plan_seconds']:.1f} s)",
    ]
    if flight.upload:
        u = flight.upload
        lines.append(
            f"upload via {flight.via}: {u['items']} items in {u['seconds'] * 1000:.0f} ms, "
            f"{u['retries']} retries, " + verification(u)
        )
    span = ""
    if flight.start_time is not None and flight.end_time is not None:
        span = f"{flight.end_time - flight.start_time:.1f} s of vehicle time "
    speedup, slow = speedup_lines(flight.speedup, s["sitl"]["speedup"])
    lines.append(
        f"flight ({flight.mode}, SITL {speedup}): {span}in {flight.seconds:.1f} s, "
        f"{review.samples} flow samples"
    )
    lines += slow
    if review.offset_mean is not None:
        lines.append(
            f"  track offset from plan: mean {review.offset_mean:.2f} m, "
            f"max {review.offset_max:.2f} m"
        )
    lines += _schedule_lines(flight)
    lines += [f"  {n}" for n in review.notes]
    predicted = getattr(review.report, "predicted", None)
    expected = "" if predicted is None else f" (the estimate predicted {predicted:.4g})"
    lines.append(
        f"reconstruction error {review.error:.4g}{expected}, model floor {review.floor:.4g} "
        f"({review.ratio:.2f}x); planned path {review.planned_error:.4g} "
        f"({review.planned_error / review.floor:.2f}x)"
    )
    lines += [f"warning: {w.message}" for w in review.warnings]
    files = [s["plan"], str(flight.log), str(sidecar_path(flight.log)), *review.figures]
    lines += [f"wrote {p}" for p in files]
    lines.append(f"done in {s['seconds']:.1f} s")
    return "\n".join(lines)
