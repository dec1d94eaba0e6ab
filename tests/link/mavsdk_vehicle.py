"""MAVSDK 4 acting as a vehicle (system 1, component 1) with its MissionRawServer.

Run as ``python mavsdk_vehicle.py URL [TIMEOUT]`` (a MAVSDK URL such as
``udpin://127.0.0.1:PORT``; TIMEOUT sets MAVSDK's timeout in seconds, after which the server
asks again for an item: 0.5 by default). Prints ``ready`` once the server plugin is up, then
one JSON line per mission it receives:
``{"result": "SUCCESS", "items": [{seq, frame, command, ...}, ...]}``. It is an independent
implementation of the mission protocol for the ground station's tests.
"""

from __future__ import annotations

import asyncio
import ctypes
import json
import math
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync

FIELDS = (
    *("seq", "frame", "command", "current", "autocontinue"),
    *("param1", "param2", "param3", "param4", "x", "y", "z", "mission_type"),
)


def _jsonable(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def _set_timeout(mavsdk: Mavsdk, seconds: float) -> None:
    """The C library's ``mavsdk_set_timeout_s`` (the Python binding has no wrapper)."""
    core = mavsdk._mavsdk
    setter = core._lib.mavsdk_set_timeout_s
    setter.argtypes = [ctypes.c_void_p, ctypes.c_double]
    setter.restype = None
    setter(core._handle, seconds)


async def main(url: str, timeout: float | None) -> None:
    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    async with Mavsdk(config) as mavsdk:
        if timeout is not None:
            _set_timeout(mavsdk, timeout)
        await mavsdk.add_any_connection(url)
        server = MissionRawServerAsync(await mavsdk.server_component())
        print("ready", flush=True)
        async for result, plan in server.subscribe_incoming_mission():
            items = [{f: _jsonable(getattr(it, f)) for f in FIELDS} for it in plan.mission_items]
            print(json.dumps({"result": result.name, "items": items}), flush=True)


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], float(sys.argv[2]) if len(sys.argv) > 2 else None))
