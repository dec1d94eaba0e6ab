"""Benchmark of the geofence: the SITL's cost of enforcing it, and the ground station's cost
of building and checking it.

1. The vehicle's physics step (lockstep ``Vehicle.step()`` in the double gyre, telemetry to
   a local socket) armed in a mission, without a fence (the baseline, same process) and
   with the fence of a gridded flow with land (domain, two keep-outs, land polygons within
   64 vertices): time a step (best of three, alternated), and the ratio.
2. :func:`dcs_gcs.mission.fence.build_fence` on that flow (land union, hole cuts,
   simplification) and :func:`~dcs_gcs.mission.fence.prepare_mission` (mission, leg
   refinement, check) for a 3-waypoint synthetic plan, against ``plan_to_mission`` alone.

    python bench/bench_fence.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.mission import build_fence, plan_to_mission
from dcs_gcs.mission.fence import prepare_mission
from dcs_gcs.spec import MissionSpec
from sitl.mission_server import Item
from sitl.vehicle import SitlConfig, Vehicle

KEEP_OUT = [[0.85, 1.15, 0.7, 0.9], [1.4, 1.6, 0.0, 0.2]]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.sitl.helpers


def land_flow() -> GriddedFlow:
    """The double gyre on a 101 x 51 grid with an island and an atoll (NaN cells)."""
    x, y, t = np.linspace(0, 2, 101), np.linspace(0, 1, 51), np.linspace(0, 10, 11)
    X, Y = np.meshgrid(x, y)
    u, v = DoubleGyre().velocity(X[None], Y[None], t[:, None, None])
    r2 = (X - 0.5) ** 2 + (Y - 0.6) ** 2
    land = ((X - 1.0) ** 2 / 0.04 + (Y - 0.45) ** 2 / 0.02 < 1) | ((r2 < 0.04) & (r2 > 0.015))
    return GriddedFlow(x, y, t, np.where(land, np.nan, u), np.where(land, np.nan, v))


def wire(it) -> Item:
    return Item(
        it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2,
        it.param3, it.param4, int(it.x), int(it.y), float(it.z), it.mission_type,
    )  # fmt: skip


def step_time(flow, fence_items, steps: int) -> float:
    """Seconds per physics step of an armed vehicle in a mission across the domain (set up
    over the wire by a small ground station, as the SITL tests do)."""
    from pymavlink.dialects.v20 import common as M

    from tests.sitl.helpers import Bench, Gcs

    gcs = Gcs()
    config = SitlConfig(connect=f"udpout:127.0.0.1:{gcs.port}", lockstep=True)
    vehicle = Vehicle(config, flow=flow)
    gcs.target = ("127.0.0.1", vehicle.local_address[1])
    bench = Bench(vehicle, gcs)
    try:
        if fence_items:
            assert bench.upload([wire(it) for it in fence_items], 1) == M.MAV_MISSION_ACCEPTED
        lat, lon = vehicle.frame.domain_to_geodetic(1.9, 0.1)
        goal = Item(0, 6, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0)
        assert bench.upload([goal]) == M.MAV_MISSION_ACCEPTED
        assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert bench.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        vehicle.run_for(1.0)  # warm up
        t0 = time.perf_counter()
        for _ in range(steps):
            vehicle.step()  # the GCS reads nothing now: the kernel drops what overflows
        return (time.perf_counter() - t0) / steps
    finally:
        vehicle.stop()
        gcs.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=5000)
    args = ap.parse_args()
    flow = land_flow()
    spec = MissionSpec()
    spec.planner.keep_out = KEEP_OUT
    build_fence(spec, flow)  # imports (shapely, the trajectory package) out of the timing
    t0 = time.perf_counter()
    fence = build_fence(spec, flow)
    t_build = time.perf_counter() - t0
    print(f"build_fence: {t_build * 1000:.1f} ms; {fence.describe()}")
    gyre = DoubleGyre()  # an analytic flow: the step is cheap, the fence's share shows
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(3):  # alternated, best of three: the machine is shared
        for with_fence in (False, True):
            items = fence.items() if with_fence else []
            times[with_fence].append(step_time(gyre, items, args.steps))
    base, fenced = min(times[False]), min(times[True])
    print(
        f"SITL step without a fence {base * 1e6:.0f} us, with {len(fence)} polygons "
        f"({fence.vertex_count} vertices) {fenced * 1e6:.0f} us: {fenced / base:.2f}x"
    )
    import importlib.util

    conftest = Path(__file__).resolve().parents[1] / "tests" / "mission" / "conftest.py"
    module_spec = importlib.util.spec_from_file_location("mission_fixtures", conftest)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    plan = module.make_plan()
    runs = 5
    t0 = time.perf_counter()
    for _ in range(runs):
        plan_to_mission(plan)
    t_plain = (time.perf_counter() - t0) / runs
    t0 = time.perf_counter()
    for _ in range(runs):
        prepare_mission(plan, flow=DoubleGyre())
    t_checked = (time.perf_counter() - t0) / runs
    print(
        f"plan_to_mission {t_plain * 1000:.1f} ms, prepare_mission (fence, refinement, check) "
        f"{t_checked * 1000:.1f} ms: {t_checked / t_plain:.2f}x"
    )


if __name__ == "__main__":
    main()
