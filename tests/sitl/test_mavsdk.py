"""The SITL with the real MAVSDK library as the client (loopback UDP)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import re
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionPlan
from mavsdk.asyncio.plugins.mission import MissionItem as PlanItem
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from dcs_gcs.geo import GeoFrame
from sitl.launcher import SitlProcess, start_vehicle
from sitl.vehicle import SitlConfig
from tests.ports import free_udp_port
from tests.timing import LATE

FRAME = GeoFrame()


@contextlib.asynccontextmanager
async def connected(**config):
    """MAVSDK listening on a free port, and an in-process vehicle sending to it."""
    port = free_udp_port()
    mavsdk_config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(mavsdk_config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        started = time.monotonic()
        vehicle = start_vehicle(SitlConfig(connect=f"udpout:127.0.0.1:{port}", **config))
        try:
            system = await mavsdk.first_autopilot(timeout_s=5.0)
            assert system is not None, "no autopilot discovered"
            yield system, vehicle, time.monotonic() - started
        finally:
            vehicle.stop()


def run(coro, timeout: float = 60.0):
    return asyncio.run(asyncio.wait_for(coro, timeout))


def raw_items(n: int, hold: float = 0.0, radius: float = 1.0) -> list[MissionItem]:
    out = []
    for i in range(n):
        lat, lon = FRAME.domain_to_geodetic(0.1 + 0.01 * (i % 10), 0.1 + 0.01 * (i // 10))
        out.append(
            MissionItem(
                i, 6, 16, int(i == 0), 1, hold, radius, 0.0, math.nan,
                round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0, 0,
            )
        )  # fmt: skip
    return out


def same_items(a: MissionItem, b: MissionItem) -> bool:
    fields = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
    floats = ("param1", "param2", "param3", "param4", "z")
    return all(getattr(a, f) == getattr(b, f) for f in fields) and all(
        getattr(a, f) == getattr(b, f) or (math.isnan(getattr(a, f)) and math.isnan(getattr(b, f)))
        for f in floats
    )


def test_discovery_is_prompt():
    async def scenario():
        async with connected(speedup=1.0) as (system, _, elapsed):
            assert elapsed < 2.0 + LATE  # 1 Hz heartbeats: within 2 s on a quiet machine
            assert await system.has_autopilot()

    run(scenario())


def test_telemetry_position_changes_as_the_vehicle_drifts():
    async def scenario():
        async with connected(speedup=10.0, flow_clock="free") as (system, vehicle, _):
            telemetry = TelemetryAsync(system)
            first = await _valid_position(telemetry)
            await asyncio.sleep(1.0)  # 10 s of simulation
            last = await _valid_position(telemetry)
            moved = math.hypot(
                (last.latitude_deg - first.latitude_deg) * 111_000,
                (last.longitude_deg - first.longitude_deg) * 103_000,
            )
            assert moved > 3.0  # metres; the double gyre moves about 1 m/s here
            x, y = FRAME.geodetic_to_domain(last.latitude_deg, last.longitude_deg)
            vx, vy = vehicle.position_domain
            assert math.hypot(x - vx, y - vy) < 0.02  # within 0.1 s of drift of the truth

    run(scenario())


async def _valid_position(telemetry):
    for _ in range(100):
        pos = await telemetry.position()
        if math.isfinite(pos.latitude_deg):
            return pos
        await asyncio.sleep(0.05)
    raise AssertionError("no valid position")


def test_mission_raw_upload_of_100_items_downloads_back_identical():
    async def scenario():
        async with connected(speedup=10.0) as (system, vehicle, _):
            raw = MissionRawAsync(system)
            items = raw_items(100)
            await raw.upload_mission(items)
            assert len(vehicle.mission.plans[0]) == 100
            back = await raw.download_mission()
            assert len(back) == 100
            assert all(same_items(a, b) for a, b in zip(items, back, strict=True))

    run(scenario())


def test_mission_plugin_upload_and_download():
    async def scenario():
        async with connected(speedup=10.0) as (system, vehicle, _):
            mission = MissionAsync(system)
            points = [(0.15, 0.1), (0.15, 0.15), (0.1, 0.15)]
            plan = []
            for x, y in points:
                lat, lon = FRAME.domain_to_geodetic(x, y)
                plan.append(PlanItem(float(lat), float(lon), 0.0, 2.0, False, loiter_time_s=1.0))
            await mission.upload_mission(MissionPlan(plan))
            stored = [i for i in vehicle.mission.plans[0] if i.command == 16]
            assert len(stored) == 3
            for item, (x, y) in zip(stored, points, strict=True):
                lat, lon = FRAME.domain_to_geodetic(x, y)
                assert item.x == round(float(lat) * 1e7) and item.y == round(float(lon) * 1e7)
            back = await mission.download_mission()
            assert [round(i.latitude_deg, 7) for i in back.mission_items] == [
                round(i.latitude_deg, 7) for i in plan
            ]

    run(scenario())


def test_arm_start_mission_and_progress_reaches_the_end():
    async def scenario():
        async with connected(speedup=20.0) as (system, vehicle, _):
            raw = MissionRawAsync(system)
            await raw.upload_mission(raw_items(6, hold=1.0))
            await ActionAsync(system).arm()
            await raw.start_mission()
            assert await TelemetryAsync(system).flight_mode() == FlightMode.MISSION
            seen = []
            async for progress in raw.subscribe_mission_progress():
                seen.append(progress.current)
                if progress.current == progress.total == 6:
                    break
            assert seen == sorted(seen) and seen[-1] == 6
            for _ in range(50):  # MISSION_CURRENT (state COMPLETE) follows the last REACHED
                if await raw.is_mission_finished():
                    break
                await asyncio.sleep(0.02)
            assert await raw.is_mission_finished()
            x, y = vehicle.position_domain
            assert math.hypot(x - 0.15, y - 0.1) < 0.02  # at the last waypoint

    run(scenario(), timeout=60)


def test_offboard_velocity_moves_the_vehicle_and_stop_returns_to_hold():
    async def scenario():
        # MAVSDK streams setpoints at 20 Hz of wall time; the 0.5 s loss timeout is simulation
        # time, so the speed-up must leave a margin (at 2x the timeout is 0.25 s of wall time).
        async with connected(speedup=2.0) as (system, vehicle, _):
            action, offboard = ActionAsync(system), OffboardAsync(system)
            telemetry = TelemetryAsync(system)
            await action.arm()
            await offboard.set_velocity_ned(VelocityNedYaw(0.0, 2.0, 0.0, 90.0))
            await offboard.start()
            assert await offboard.is_active()
            await asyncio.sleep(2.0)  # 4 s of simulation
            assert vehicle.mode.name == "OFFBOARD"
            assert await telemetry.flight_mode() == FlightMode.OFFBOARD
            vn, ve = vehicle.model.ground_velocity[:2]
            assert (vn, ve) == pytest.approx((0.0, 2.0), abs=0.05)  # flow compensated
            t0, p0 = vehicle.sim_time, vehicle.model.position.copy()
            await asyncio.sleep(0.4)
            dt = vehicle.sim_time - t0
            east = (vehicle.model.position[1] - p0[1]) / dt
            assert east == pytest.approx(2.0, abs=0.1)
            await offboard.stop()
            await asyncio.sleep(0.3)
            assert vehicle.mode.name == "HOLD"
            assert await telemetry.flight_mode() == FlightMode.HOLD

    run(scenario())


@pytest.mark.slow  # 35 s; its pymavlink twin and the 30-run checks are slow too
def test_loss_ten_percent_mavsdk_uploads_50_items_ten_times_out_of_ten():
    async def scenario():
        port = free_udp_port()
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            # MAVSDK 4.1 never repeats its final item, so a lost final MISSION_ACK fails its
            # upload (about one in ten at 10 % loss, as against a real PX4): the vehicle sends
            # that ACK in three independently dropped copies. The 50 items and every request
            # still cross the lossy link and rely on MAVSDK's own retries.
            args = ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "10", "--loss", "0.1"]
            args += ["--ack-copies", "3"]
            with SitlProcess(args) as sitl:
                system = await mavsdk.first_autopilot(timeout_s=5.0)
                raw = MissionRawAsync(system)
                for run_index in range(10):
                    items = raw_items(50, hold=float(run_index))
                    await asyncio.wait_for(raw.upload_mission(items), 10.0)
                back = await raw.download_mission()
                assert [i.param1 for i in back] == [9.0] * 50  # the last upload is stored
        return sitl

    sitl = run(scenario(), timeout=90)
    summary = next(line for line in sitl.stderr_tail if "stopped at sim" in line)
    dropped_in, dropped_out = (int(v) for v in re.search(r"in (\d+) out (\d+)", summary).groups())
    assert dropped_in > 10 and dropped_out > 10  # the link really lost packets


def test_ardupilot_variant_with_mavsdk():
    async def scenario():
        async with connected(speedup=4.0, autopilot="ardupilot", vehicle="rover") as (
            system,
            vehicle,
            _,
        ):
            assert int(await system.autopilot_type()) == 2  # MAVSDK's Autopilot.ARDUPILOT
            raw, action = MissionRawAsync(system), ActionAsync(system)
            items = raw_items(4)  # item 0 is ArduPilot's home
            await raw.upload_mission(items)
            await action.arm()
            await raw.start_mission()
            assert vehicle.mode.name == "AUTO"
            async for progress in raw.subscribe_mission_progress():
                if progress.current == progress.total == 4:
                    break
            await action.hold()
            assert vehicle.mode.name == "HOLD" and vehicle.mode.custom_mode == 4
            offboard = OffboardAsync(system)
            await offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            await offboard.start()
            assert vehicle.mode.name == "GUIDED"
            await asyncio.sleep(1.0)
            assert vehicle.model.ground_velocity[:2] == pytest.approx((1.0, 0.0), abs=0.05)
            await offboard.stop()

    run(scenario())
