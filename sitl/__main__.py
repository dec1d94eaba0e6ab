"""The ``dcs-sitl`` command: a MAVLink vehicle drifting and driving in a flow field.

After opening its socket it prints one line ``dcs-sitl ready KEY=VALUE ...`` on stdout
(:class:`sitl.launcher.SitlProcess` waits for it), then runs until SIGTERM / SIGINT or
``--duration``, and prints a summary line on stderr. Bad input is one line
``dcs-sitl: error: MESSAGE`` on stderr and exit code 2.

The vehicle's flow clock is held at ``--flow-t0`` until the mission or the offboard stream
starts (``--flow-clock free``: it runs from boot) and is reported on the wire
(:mod:`dcs_gcs.flow.clock`: NAMED_VALUE_FLOAT ``FLOW_T``, ``FLOW_RATE``, NAMED_VALUE_INT
``FLOW_EPOCH``, SYSTEM_TIME).

The process shows as ``dcs-sitl ...`` in ``ps`` (however it was started, e.g. ``python3 -m
sitl``), and with ``--parent-pid PID`` it stops as soon as process PID ends, however that
ends (:mod:`sitl.lifeline`; :class:`sitl.launcher.SitlProcess` passes its own pid).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import sys

from dcs_gcs.errors import DcsError
from sitl.clock import FLOW_CLOCK_MODES
from sitl.link import LinkConfigError, parse_signing_key
from sitl.mission_server import FAULTS
from sitl.modes import AUTOPILOTS, MAV_TYPES
from sitl.params import PARAMS

READY_PREFIX = "dcs-sitl ready"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dcs-sitl",
        description="Simulated PX4 / ArduPilot vehicle (MAVLink 2 over UDP) in a flow field.",
        epilog="Durations (hold times, telemetry rates, latency, physics) are simulation time: "
        "at --speedup K they pass K times faster than on the wall clock. The timeouts that "
        "guard the link (mission protocol, offboard stream loss) run on the wall clock, so "
        "clients answering in real time work at any speed-up; with --lockstep they too are "
        "simulation time (or with --link-clock sim).",
    )
    link = p.add_argument_group("link")
    link.add_argument(
        "--connect",
        default="udpout:127.0.0.1:14540",
        metavar="URL",
        help="udpout:HOST:PORT (send to a GCS listening there; default %(default)s) "
        "or udpin:HOST:PORT (listen; port 0 picks one)",
    )
    link.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    link.add_argument(
        "--parent-pid",
        type=int,
        metavar="PID",
        help="stop when process PID ends, however it ends (the launcher passes its own pid)",
    )
    link.add_argument("--compid", type=int, default=1, help="MAVLink component id (default 1)")
    link.add_argument(
        "--signing-key",
        metavar="HEX",
        help="MAVLink 2 signing key (64 hex digits): sign everything, accept only signed input",
    )
    veh = p.add_argument_group("vehicle")
    veh.add_argument("--autopilot", choices=AUTOPILOTS, default="px4")
    veh.add_argument("--vehicle", choices=tuple(MAV_TYPES), default="boat")
    veh.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="initial parameter value (repeatable): " + ", ".join(s.name for s in PARAMS),
    )
    world = p.add_argument_group("flow and geography")
    world.add_argument(
        "--flow",
        default="double-gyre",
        metavar="FLOW",
        help="'double-gyre' (default) or a .npz / .nc flow file",
    )
    world.add_argument(
        "--flow-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="flow file option, as the spec's [flow] key (repeatable; VALUE as JSON, e.g. "
        'depth=10 or \'time=["2016-02-01", "2016-02-02"]\')',
    )
    world.add_argument("--lat", type=float, help="latitude of domain (0, 0), degrees")
    world.add_argument("--lon", type=float, help="longitude of domain (0, 0), degrees")
    world.add_argument("--alt", type=float, help="altitude of domain (0, 0), metres")
    world.add_argument("--length-scale", type=float, help="metres per domain unit")
    world.add_argument("--time-scale", type=float, help="seconds per flow-time unit")
    world.add_argument(
        "--start",
        type=float,
        nargs=2,
        default=(0.1, 0.1),
        metavar=("X", "Y"),
        help="start and home position in domain units (default 0.1 0.1)",
    )
    clock = p.add_argument_group("clock")
    clock.add_argument(
        "--flow-t0",
        "--t0",
        dest="t0",
        type=float,
        default=0.0,
        metavar="T",
        help="flow time the vehicle's flow clock starts from (default 0; inside the record)",
    )
    clock.add_argument(
        "--flow-clock",
        choices=FLOW_CLOCK_MODES,
        default="held",
        help="held (default): the flow waits at --flow-t0, and the disarmed vehicle at its "
        "start, until the mission or the offboard stream starts; free: runs from boot",
    )
    clock.add_argument(
        "--epoch",
        metavar="UTC",
        help="UTC (ISO 8601) of flow time 0 (default: the flow file's own, if it has one); "
        "SYSTEM_TIME then starts at the UTC of --flow-t0",
    )
    clock.add_argument("--speedup", type=float, default=1.0, help="simulation speed factor")
    clock.add_argument(
        "--link-clock",
        choices=("wall", "sim"),
        default="wall",
        help="clock of the link timeouts (mission protocol, offboard loss) when free-running "
        "(default wall)",
    )
    clock.add_argument(
        "--lockstep",
        action="store_true",
        help="fixed physics step and no time slips (deterministic physics; seed 0 by default)",
    )
    clock.add_argument("--rate", type=float, default=50.0, help="physics steps per sim second")
    clock.add_argument("--seed", type=int, help="random seed (noise, loss)")
    clock.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    faults = p.add_argument_group("fault injection")
    faults.add_argument("--loss", type=float, default=0.0, help="packet loss probability")
    faults.add_argument("--latency", type=float, default=0.0, metavar="MS", help="one-way delay")
    faults.add_argument("--mission-fault", choices=FAULTS, metavar="NAME", help=", ".join(FAULTS))
    faults.add_argument(
        "--mission-fault-result",
        type=int,
        default=1,
        metavar="N",
        help="MAV_MISSION_RESULT sent by the error-ack faults (default 1, MAV_MISSION_ERROR)",
    )
    faults.add_argument(
        "--ack-copies",
        type=int,
        default=1,
        metavar="N",
        help="copies of the final mission-upload MISSION_ACK in one datagram, for clients that "
        "cannot recover a lost one (MAVSDK 4.1 on a lossy link); default 1, as PX4",
    )
    return p


def _params(parser: argparse.ArgumentParser, pairs: list[str]) -> dict[str, float]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            out[name.strip().upper()] = float(value)
        except ValueError:
            parser.error(f"--param {pair!r}: expected NAME=VALUE with a number")
        if not sep:
            parser.error(f"--param {pair!r}: expected NAME=VALUE")
    return out


def _flow_options(parser: argparse.ArgumentParser, pairs: list[str]) -> dict:
    import json

    out = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key.strip():
            parser.error(f"--flow-option {pair!r}: expected KEY=VALUE")
        try:
            value = json.loads(text)
        except ValueError:
            value = text  # a bare string such as depth_method=nearest
        out[key.strip()] = tuple(value) if isinstance(value, list) else value
    return out


def config_from_args(args: argparse.Namespace, flow):
    """A :class:`sitl.vehicle.SitlConfig` from parsed options and the loaded flow."""
    from sitl.vehicle import SitlConfig, SitlError, resolve_frame

    frame = resolve_frame(flow, None)
    given = {
        "lat": args.lat,
        "lon": args.lon,
        "alt": args.alt,
        "length_scale": args.length_scale,
        "time_scale": args.time_scale,
    }
    try:
        frame = dataclasses.replace(frame, **{k: v for k, v in given.items() if v is not None})
    except ValueError as exc:
        raise SitlError(str(exc)) from None
    key = None
    if args.signing_key:
        try:
            key = parse_signing_key(args.signing_key)
        except LinkConfigError as exc:
            raise SitlError(f"--signing-key: {exc}") from None
    seed = args.seed if args.seed is not None else (0 if args.lockstep else None)
    return SitlConfig(
        connect=args.connect,
        sysid=args.sysid,
        compid=args.compid,
        autopilot=args.autopilot,
        vehicle=args.vehicle,
        flow=args.flow,
        frame=frame,
        start=tuple(args.start),
        t0=args.t0,
        flow_clock=args.flow_clock,
        epoch=args.epoch,
        speedup=args.speedup,
        link_clock=args.link_clock,
        lockstep=args.lockstep,
        rate=args.rate,
        loss=args.loss,
        latency_ms=args.latency,
        mission_fault=args.mission_fault,
        mission_fault_result=args.mission_fault_result,
        ack_copies=args.ack_copies,
        signing_key=key,
        seed=seed,
        params=args.params,
    )


def main(argv: list[str] | None = None) -> int:
    from sitl.lifeline import set_process_name, watch_parent

    parser = build_parser()
    args = parser.parse_args(argv)
    set_process_name(sys.argv[1:] if argv is None else argv)
    args.params = _params(parser, args.param)
    from dcs_gcs.flow import load_flow
    from sitl.vehicle import SitlError, Vehicle

    try:
        flow = load_flow(args.flow, **_flow_options(parser, args.flow_option))
        vehicle = Vehicle(config_from_args(args, flow), flow=flow)
    except (SitlError, DcsError) as exc:
        print(f"dcs-sitl: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (OSError, ValueError) as exc:
        print(f"dcs-sitl: error: {exc}", file=sys.stderr)
        return 2

    def request_stop(signum, frame):
        vehicle.request_stop()

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    if args.parent_pid is not None:
        watch_parent(args.parent_pid, vehicle.request_stop)
    host, port = vehicle.local_address
    cfg = vehicle.config
    print(
        f"{READY_PREFIX} sysid={cfg.sysid} compid={cfg.compid} autopilot={cfg.autopilot} "
        f"vehicle={cfg.vehicle} connect={cfg.connect} local={host}:{port} "
        f"speedup={cfg.speedup:g} dt={vehicle.clock.dt:g} flow_t0={cfg.t0:g} "
        f"flow_clock={cfg.flow_clock}",
        flush=True,
    )
    try:
        vehicle.run(args.duration)
    finally:
        vehicle.stop()
    s = vehicle.stats()
    with contextlib.suppress(OSError):  # a parent that died took the pipe with it
        _summary(vehicle, s)
    return 0


def _summary(vehicle, s: dict) -> None:
    print(
        f"dcs-sitl: stopped at sim {s['sim_time']:.2f} s (flow time {vehicle.flow_time:.3f}); "
        f"received {s['received']} sent {s['sent']}; dropped in {s['dropped_in']} "
        f"out {s['dropped_out']}; rejected unsigned {s['rejected_unsigned']} "
        f"bad-signature {s['rejected_bad_signature']}; clock slips {s['slips']}; "
        f"cpu {s['cpu_seconds']:.2f} s",
        file=sys.stderr,
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
