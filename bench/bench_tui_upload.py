"""Benchmark: a mission upload (with its download check) from the TUI against the CLI's path.

Run ``python bench/bench_tui_upload.py [--runs N] [--spacing M]``. Against the built-in
SITL on loopback, for one plan's mission (``--spacing`` metres between its path items; the
default gives about 90 items) it prints the median / min / max of the upload's own time
(``UploadResult.seconds``) over ``--runs`` runs for:

- ``cli``: :class:`~dcs_gcs.link.mission_client.MissionClient` on a link that records a
  ``.tlog`` and feeds a monitor and a sample recorder, as the TUI's link does (the
  baseline, measured in this process);
- ``tui``: the ``u`` key of a headless TUI on the Vehicle view (progress posted at most
  every :data:`dcs_gcs.tui.progress.INTERVAL` seconds);
- ``tui-per-item``: the same with a progress message for every item (the former way),

and each one's ratio to the baseline. The mission's fence is not uploaded here.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_plan(workdir: Path, spacing: float):
    """A hand-made plan (start, three waypoints, goal) with ``mission.fence`` off."""
    import numpy as np

    from dcs_gcs.plan import OrderingResult, Plan, Trajectory
    from dcs_gcs.spec import MissionSpec

    spec = MissionSpec()
    spec.mission.spacing = spacing
    spec.mission.fence = False
    xy = np.array([[0.1, 0.1], [0.5, 0.3], [0.9, 0.6], [1.4, 0.4], [1.9, 0.9]])
    spec.trajectory.goal = xy[-1].tolist()
    t = np.linspace(0.0, 4.0, len(xy))
    traj = Trajectory(t, xy, np.gradient(xy, t, axis=0), np.arange(len(xy)))
    ordering = OrderingResult([0, 1, 2], "search", 4.0, 0.002, 1.5, 4.152, True, 12, 0.2)
    costs = {"D": 4.0, "E": 0.002, "F": 1.5, "J": 4.152}
    plan = Plan(spec, xy[1:4], [0, 1, 2], [0, 1, 2], traj, costs, [ordering], seconds=1.0)
    plan.save(workdir / "plan.json")
    return plan


def cli_uploads(url: str, plan, runs: int, workdir: Path) -> list[float]:
    from dcs_gcs.link.connection import MavConnection
    from dcs_gcs.link.mission_client import MissionClient
    from dcs_gcs.link.monitor import LinkMonitor, MonitorThread
    from dcs_gcs.link.samples import SampleExtractor, SampleRecorder
    from dcs_gcs.mission.fence import prepare_mission

    mission, _ = prepare_mission(plan)
    geo = plan.spec.geo
    with MavConnection(url, tlog=workdir / "cli.tlog") as conn:
        conn.wait_heartbeat(10)
        with (
            MonitorThread(conn, LinkMonitor(geo)),
            SampleRecorder(conn, SampleExtractor(geo, t0=0.0, source=conn.target)),
        ):
            return [
                MissionClient(conn)
                .upload(mission.items, home_item=mission.has_home_item, progress=lambda *a: None)
                .seconds
                for _ in range(runs)
            ]


def tui_uploads(url: str, runs: int, workdir: Path, per_item: bool) -> tuple[list[float], int]:
    """Upload times and the mission's item count."""
    from dcs_gcs.tui import progress as tui_progress
    from dcs_gcs.tui.app import DcsApp

    saved = tui_progress.INTERVAL
    if per_item:  # every step posted, as before the throttle
        tui_progress.INTERVAL = 0.0
    times: list[float] = []
    items = [0]

    async def main() -> None:
        app = DcsApp(workdir=workdir, timestamps=False)
        async with app.run_test(size=(100, 30)) as pilot:
            while app.flow_data is None:
                await pilot.pause(0.05)
            assert app.query_one("#plan-view").load_plan(workdir / "plan.json")
            await pilot.press("3")
            view = app.query_one("#vehicle-view")
            app.query_one("#vehicle-url").value = url
            await pilot.press("escape", "c")
            while view.monitor is None:
                await asyncio.sleep(0.05)
            for _ in range(runs):
                view.uploaded = None
                await pilot.press("u")
                while view.uploaded is None and "upload" in view.busy:
                    await asyncio.sleep(0.02)
                if view.uploaded is None:
                    raise SystemExit("the upload failed: " + str(app.query_one("#log").lines))
                times.append(view.uploaded.seconds)
                items[0] = view.uploaded.items

    try:
        asyncio.run(main())
    finally:
        tui_progress.INTERVAL = saved
    return times, items[0]


def main() -> None:
    from sitl.launcher import SitlProcess, free_udp_port

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--spacing", type=float, default=3.2, help="metres between path items")
    args = ap.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="bench-tui-upload-"))
    plan = make_plan(workdir, args.spacing)
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "5"]):
        results = {"cli": cli_uploads(url, plan, args.runs, workdir)}
        results["tui"], n = tui_uploads(url, args.runs, workdir, per_item=False)
        results["tui-per-item"], _ = tui_uploads(url, args.runs, workdir, per_item=True)
    base = statistics.median(results["cli"])
    print(f"{n} mission items, {args.runs} runs each (upload + download check)")
    print(f"{'path':<14} {'median s':>9} {'min':>7} {'max':>7} {'x cli':>7}")
    for name, times in results.items():
        med = statistics.median(times)
        print(f"{name:<14} {med:9.3f} {min(times):7.3f} {max(times):7.3f} {med / base:7.2f}")


if __name__ == "__main__":
    main()
