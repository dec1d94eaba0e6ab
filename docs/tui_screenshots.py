"""Drive ``dcs-gcs tui`` through a whole mission and save an SVG screenshot of each screen.

    python docs/tui_screenshots.py [OUTDIR]      # default: docs/

Plans m = 5 on the built-in double gyre with the default spec, starts the built-in SITL,
connects, uploads, confirms the start, flies the mission at a speed-up, reconstructs from
the live samples, runs a small sweep, and saves ``tui-flow.svg``, ``tui-plan.svg``,
``tui-confirm.svg``, ``tui-vehicle.svg``, ``tui-reconstruct.svg``, ``tui-sweep.svg`` and
``tui-help.svg`` (100 x 30 cells). Takes a few minutes.
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
import time
from pathlib import Path

from dcs_gcs.tui.app import DcsApp
from sitl.launcher import free_udp_port

SIZE = (100, 30)


async def _until(pilot, condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        await pilot.pause(0.1)


async def main(outdir: Path) -> None:
    outdir.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="dcs-tui-"))
    app = DcsApp(workdir=workdir, timestamps=False)

    def shot(name: str) -> None:
        app.save_screenshot(f"tui-{name}.svg", path=str(outdir))
        print(f"wrote {outdir / f'tui-{name}.svg'}")

    async with app.run_test(size=SIZE) as pilot:
        await _until(pilot, lambda: app.flow_data is not None, 60, "the flow")
        await pilot.press("right_square_bracket", "right_square_bracket")
        shot("flow")
        await pilot.press("2", "p")
        plan_view = app.query_one("#plan-view")
        await _until(pilot, lambda: plan_view.plan is not None, 300, "the plan")
        await pilot.pause(0.5)
        shot("plan")
        await pilot.press("3")
        vehicle = app.query_one("#vehicle-view")
        app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{free_udp_port()}"
        await pilot.press("escape", "t")
        await _until(pilot, lambda: vehicle.sitl is not None, 30, "the SITL")
        await pilot.press("c")
        await _until(pilot, lambda: vehicle.monitor is not None, 30, "the link")
        await pilot.press("u")
        await _until(pilot, lambda: vehicle.uploaded is not None, 60, "the upload")
        await pilot.press("g")  # asks first
        await pilot.pause(0.3)
        shot("confirm")
        await pilot.press("y")
        await _until(pilot, lambda: vehicle.mission_state == "COMPLETE", 300, "the flight")
        await pilot.pause(1.0)
        shot("vehicle")
        await pilot.press("4", "k")
        recon = app.query_one("#reconstruct-view")
        await _until(pilot, lambda: recon.report is not None, 120, "the reconstruction")
        await pilot.press("k", "right_square_bracket")
        await pilot.pause(0.5)
        shot("reconstruct")
        await pilot.press("5")
        sweep = app.query_one("#sweep-view")
        for wid, text in {"sweep-m-max": "4", "sweep-sets": "2", "sweep-shuffles": "2"}.items():
            app.query_one(f"#{wid}").value = text
        await pilot.press("escape", "s")
        await _until(pilot, lambda: not sweep.running, 600, "the sweep")
        await pilot.pause(0.5)
        shot("sweep")
        await pilot.press("f1")
        await pilot.pause()
        shot("help")


if __name__ == "__main__":
    asyncio.run(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent))
