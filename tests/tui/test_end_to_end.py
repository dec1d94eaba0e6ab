"""The operator's whole mission through the TUI, driven by keys with Textual's pilot.

Load the built-in double gyre, plan m = 5 (keys handled while the planner runs), export
(with the figures), start the built-in SITL from the app, connect (recording a .tlog),
upload (progress posted a bounded number of times), confirm the start, fly the mission at a
speed-up to its end (then HOLD, no more samples), reconstruct the field from the live
samples and from the log, export the figures, and read the error in the UI. Quitting while
armed asks first; quitting stops the SITL.
"""

from __future__ import annotations

import time

import pytest

from dcs_gcs.plan import Plan
from dcs_gcs.tui.progress import INTERVAL
from dcs_gcs.tui.screens.confirm import ConfirmScreen
from dcs_gcs.tui.views.vehicle import VehicleView
from tests.ports import free_udp_port

#: Small planner settings (m = 5 as required; fewer sets, orderings and nodes), keeping the
#: E term so that planning lasts long enough (seconds) for a key pressed meanwhile to tell.
SMALL = {
    "planner.m": "5",
    "planner.c1": "2",
    "planner.c2": "2",
    "trajectory.nodes": "4",
}
OPTIONAL = {"planner.candidates": "1"}
SPEEDUP = "8"  # about 60 s of vehicle time in under 8 s


@pytest.mark.timeout(600)  # plan (m = 5), fly, live and log reviews: minutes on a busy machine
def test_plan_fly_and_reconstruct_from_the_tui(tui, tmp_path, pid_alive):
    port = free_udp_port()
    seen: dict = {}
    messages: list = []

    async def scenario(app, pilot):
        # ---- Flow: the built-in double gyre
        await tui.flow_loaded(app, pilot)
        assert app.flow_data.source == "double-gyre"

        # ---- Plan m = 5; the UI handles keys while the planner works
        await pilot.press("2")
        view = app.query_one("#plan-view")
        form = view.form
        for name, text in SMALL.items():
            form.field_widget(name).value = text
        for name, text in OPTIONAL.items():
            if form.query(f"#spec-{name.replace('.', '-')}"):
                form.field_widget(name).value = text
        await pilot.press("escape")
        tui.send_keys(app, ("p", "p"))
        await tui.until(pilot, lambda: view.planning, what="the planner to start")
        started = time.monotonic()
        log = app.query_one("#log")
        tui.send_keys(app, ("ctrl+l", None))  # hide the log panel while the planner works
        await tui.until(pilot, lambda: not log.display, what="the log panel to hide")
        answered = time.monotonic() - started
        assert view.planning, f"the plan ended before the key was handled ({answered:.2f} s)"
        tui.send_keys(app, ("ctrl+l", None))
        await tui.until(pilot, lambda: log.display, what="the log panel to show")
        await tui.until(pilot, lambda: not view.planning, timeout=120, what="the plan")
        plan = view.plan
        assert plan is not None, tui.log_text(app)
        await pilot.press("2")
        await pilot.pause()
        fmap = view.fmap
        assert sorted(m.text for m in fmap.markers) == ["1", "2", "3", "4", "5", "G", "S"]
        for k, (x, y) in enumerate(plan.ordered_waypoints):  # numbered in visiting order
            marker = next(m for m in fmap.markers if m.text == str(k + 1))
            assert (marker.x, marker.y) == (x, y)
        text = "".join(fmap.text_lines())
        assert all(ch in text for ch in "12345SG") and text.count("•") >= 10
        table = app.query_one("#plan-table")
        assert table.row_count == len(plan.orderings) >= 2
        starred = [
            table.get_row_at(i)
            for i in range(table.row_count)
            if str(table.get_row_at(i)[0]).startswith("*")
        ]
        assert len(starred) == 1 and starred[0][6] == f"{plan.costs['J']:.4g}"
        assert f"J {plan.costs['J']:.4g}" in str(app.query_one("#plan-status").render())
        await pilot.press("e")
        assert Plan.load(tmp_path / "out" / "plan.json").order == plan.order
        assert (tmp_path / "out" / "mission.plan").exists()
        assert (tmp_path / "out" / "mission.waypoints").exists()
        await tui.until(pilot, lambda: "wrote waypoints.png" in tui.log_text(app), 60, "figures")
        for name in ("waypoints.png", "trajectory.png", "reconstruction.png"):
            assert (tmp_path / "out" / name).read_bytes()[:4] == b"\x89PNG"

        # ---- Vehicle: SITL from the app, connect, upload, fly to the end
        await pilot.press("3")
        vehicle = app.query_one("#vehicle-view")
        app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
        app.query_one("#vehicle-speedup").value = SPEEDUP
        await pilot.press("escape", "t")
        await tui.until(pilot, lambda: vehicle.sitl is not None, what="the SITL")
        seen["pid"] = vehicle.sitl.pid
        await pilot.press("c")
        await tui.until(pilot, lambda: vehicle.monitor is not None, what="the link")
        tlog = vehicle.tlog
        assert tlog.parent == tmp_path / "logs"  # recording is on by default, named in the UI
        assert tlog.name in str(app.query_one("#vehicle-link").render())
        messages.clear()
        await pilot.press("u")
        await tui.until(pilot, lambda: vehicle.uploaded is not None, timeout=30, what="upload")
        n_items = len(vehicle.mission)
        fence = vehicle.fence
        assert fence is not None and len(fence) >= 1  # the fence went first
        # progress reached the UI at the end of each stage (fence and mission, each sent and
        # read back), and otherwise at most every INTERVAL s: not once per item
        posted = {id(m): m for m in messages if isinstance(m, VehicleView.UploadProgress)}
        steps = [(m.done, m.total) for m in posted.values()]  # once each, not as it bubbles
        ends = [done for done, total in steps if done >= total]
        assert ends == [fence.vertex_count, fence.vertex_count, n_items, n_items], steps
        seconds = vehicle.uploaded.seconds + 1.0  # the fence's transfer took far less
        assert len(steps) <= 4 + 2 + seconds / INTERVAL, (len(steps), seconds)
        bar = app.query_one("#vehicle-progress")
        assert bar.total == n_items and bar.progress == n_items
        assert f"uploaded {n_items} items, verified" in str(
            app.query_one("#vehicle-mission").render()
        )
        await pilot.press("g")  # asks first: what it arms and starts
        assert isinstance(app.screen, ConfirmScreen)
        assert "ARM it and start the uploaded mission" in app.screen.consequence
        await pilot.press("y")
        await tui.until(pilot, lambda: "start: accepted" in tui.log_text(app), what="start")
        await tui.until(pilot, lambda: (vehicle.monitor.status().mission_seq or 0) >= 3, 30)
        await pilot.press("h")  # pause ...
        await tui.until(pilot, lambda: vehicle.monitor.status().mode == "LOITER", what="HOLD")
        paused_at = vehicle.monitor.status().mission_seq
        await pilot.press("r")  # ... and resume from the current item
        await tui.until(pilot, lambda: "resume: accepted" in tui.log_text(app), what="resume")
        assert vehicle.monitor.status().mission_seq >= paused_at
        await tui.until(
            pilot, lambda: "mission complete" in tui.log_text(app), timeout=60, what="the end"
        )
        status = vehicle.monitor.status()
        assert status.mission_state == "COMPLETE" and status.alive
        # then HOLD, as the CLI leaves it, and no more flow samples
        log_has = lambda text: lambda: text in tui.log_text(app)  # noqa: E731
        await tui.until(pilot, log_has("hold after the mission: accepted"), what="HOLD")
        await tui.until(pilot, lambda: vehicle.monitor.status().mode == "LOITER", what="HOLD")
        assert "flow sampling stopped (mission complete)" in tui.log_text(app)
        kept, heard = len(vehicle.recorder.samples()), vehicle.monitor.received
        await tui.until(pilot, lambda: vehicle.monitor.received > heard + 200, what="telemetry")
        assert len(vehicle.recorder.samples()) == kept
        # the Vehicle view's operator lines
        shown = str(app.query_one("#vehicle-status").render())
        for text in ("speed", "hdg", "next item", "battery", "GPS 3D", "fence on"):
            assert text in shown, (text, shown)
        # quitting while armed asks first, naming the consequence; n keeps the app
        assert vehicle.monitor.status().armed
        await pilot.press("ctrl+q")
        assert isinstance(app.screen, ConfirmScreen)
        assert "ARMED in LOITER" in app.screen.consequence
        assert "quitting stops the SITL and the link" in app.screen.consequence
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmScreen) and app.is_running
        goal = plan.spec.trajectory.goal
        track = vehicle.recorder.track()
        radius = plan.spec.mission.acceptance_radius / plan.spec.geo.length_scale
        assert abs(track.x[-1] - goal[0]) < 3 * radius and abs(track.y[-1] - goal[1]) < 3 * radius
        assert "complete" in str(app.query_one("#vehicle-status").render())
        assert any(m.text == "◆" for m in vehicle.fmap.markers)
        assert len(vehicle.fmap.paths) == 2  # the plan's trajectory and the live track

        # ---- Reconstruct: live samples (Kalman), then the recorded log
        await pilot.press("4", "k")
        recon = app.query_one("#reconstruct-view")
        await tui.until(pilot, lambda: recon.report is not None, timeout=60, what="a report")
        await pilot.press("k")  # live off
        report = recon.report
        assert report.samples > 100 and report.error < 3 * report.floor
        summary = str(app.query_one("#recon-summary").render())
        assert f"error {report.error:.4g}" in summary and f"floor {report.floor:.4g}" in summary
        assert app.query_one("#recon-map").has_field and app.query_one("#recon-error").has_field
        assert len(app.query_one("#recon-over-time").data) > 10
        await pilot.press("e")  # the live estimate's figures
        live = tmp_path / "out" / "live"
        await tui.until(pilot, lambda: (live / "error.png").exists(), 60, "live figures")
        assert (live / "reconstruction.png").exists()
        await pilot.press("3", "c")  # disconnect from an armed vehicle: asked first
        assert isinstance(app.screen, ConfirmScreen)
        assert "disconnecting closes the link" in app.screen.consequence
        await pilot.press("y")
        assert vehicle.conn is None
        assert tlog.stat().st_size > 10_000
        await pilot.press("4")
        recon.open_log(tlog)  # as `dcs-gcs reconstruct LOG --plan plan.json`
        await tui.until(pilot, lambda: recon.source == str(tlog), timeout=60, what="log review")
        review = recon.review
        assert review.samples >= report.samples and review.error < 3 * review.floor
        assert review.planned_error < 3 * review.floor
        summary = str(app.query_one("#recon-summary").render())
        assert summary.startswith(tlog.name) and f"error {review.error:.4g}" in summary
        assert f"planned path {review.planned_error:.4g}" in summary
        # the offset from the plan in plan-aligned time (large here: the flight was paused)
        assert f"offset {review.offset_mean:.1f} m" in summary
        await pilot.press("e")  # the review's figures, beside (not over) the plan's
        folder = tmp_path / "out" / tlog.stem
        await tui.until(pilot, lambda: (folder / "comparison.png").exists(), 240, "figures")
        assert {p.name for p in folder.iterdir()} >= {"reconstruction.png", "error.png"}

    tui.run(tui.app(), scenario, messages=messages)
    assert not pid_alive(seen["pid"]), "quitting the app stops the SITL"
