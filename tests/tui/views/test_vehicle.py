"""The Vehicle view against real UDP links: a silent URL, the built-in SITL, named errors,
the confirmations, the RTL's fence check, MAVSDK."""

from __future__ import annotations

import asyncio
import time

from dcs_gcs.link.commands import is_armed
from dcs_gcs.link.connection import mavlink
from dcs_gcs.tui.screens.confirm import ConfirmScreen
from dcs_gcs.tui.screens.pick import FilePicker
from sitl.launcher import SitlProcess
from tests.ports import free_udp_port


def test_a_vehicle_that_never_answers(tui):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("3")
        view = app.query_one("#vehicle-view")
        app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{free_udp_port()}"
        app.query_one("#vehicle-target").value = "1:x"
        await pilot.press("escape", "c")
        bad_target = "target '1:x': expected SYS[:COMP]"
        await tui.until(pilot, lambda: bad_target in tui.log_text(app), what="bad target")
        app.query_one("#vehicle-target").value = "1:1"
        app.query_one("#vehicle-url").value = "udpin:nowhere"
        await pilot.press("escape", "c")
        await tui.until(pilot, lambda: "udpin:nowhere" in tui.log_text(app), what="bad URL")
        assert view.conn is None and not view.busy
        app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{free_udp_port()}"
        app.query_one("#vehicle-timeout").value = "0.5"
        await pilot.press("escape", "c")
        await tui.until(pilot, lambda: "no heartbeat" in tui.log_text(app), what="no heartbeat")
        await tui.notified(pilot, "no heartbeat from system 1 component 1")
        assert view.conn is None and "failed" in str(app.query_one("#vehicle-link").render())
        await pilot.press("u")  # upload without a link or plan: a message, nothing else
        await tui.until(pilot, lambda: "nothing to upload" in tui.log_text(app), what="refusal")
        await pilot.press("1", "right_square_bracket")  # the app keeps working
        assert app.query_one("#flow-map").caption == "t = 0.50"

    tui.run(tui.app(), scenario)


def test_sitl_from_the_app_status_log_and_stop(tui, tmp_path, pid_alive):
    port = free_udp_port()
    seen = {}

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("3")
        view = app.query_one("#vehicle-view")
        app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
        app.query_one("#vehicle-speedup").value = "20"
        await pilot.press("t")
        await tui.until(pilot, lambda: view.sitl is not None, what="the SITL")
        seen["pid"] = view.sitl.pid
        assert pid_alive(seen["pid"])
        assert f"pid {seen['pid']}" in str(app.query_one("#vehicle-sitl").render())
        await pilot.press("c")
        await tui.until(pilot, lambda: view.conn is not None, what="the link")

        def alive() -> bool:
            text = str(app.query_one("#vehicle-status").render())
            return "alive" in text and "msg/s" in text and "pos x" in text

        await tui.until(pilot, alive, what="live status")
        status = view.monitor.status()
        assert status.alive and status.rate > 10 and status.x is not None
        assert status.mode == "LOITER" and not status.armed
        logs = list((tmp_path / "logs").glob("dcs-*.tlog"))
        assert len(logs) == 1 and logs[0] == view.tlog
        assert logs[0].name in str(app.query_one("#vehicle-link").render())
        # the vehicle drifts with the flow while disarmed: the track is drawn
        await tui.until(pilot, lambda: len(view.recorder.track()) > 5, what="a track")
        await pilot.pause(0.3)
        assert any(m.text == "◆" for m in view.fmap.markers)
        await pilot.press("c")
        assert view.conn is None and "closed" in str(app.query_one("#vehicle-link").render())
        assert logs[0].stat().st_size > 1000
        await pilot.press("t")
        await tui.until(pilot, lambda: view.sitl is None, what="the SITL to stop")
        assert "SITL: stopped" in str(app.query_one("#vehicle-sitl").render())
        assert not pid_alive(seen["pid"])

    tui.run(tui.app(), scenario)


def test_upload_errors_are_named_and_the_app_recovers(tui, tmp_path):
    """Against a vehicle that signs its link (the key is given in the UI) and answers the
    second item's request with an error ACK."""
    tui.hand_made_plan(tmp_path / "plan.json")
    port = free_udp_port()
    key = "42" * 32
    args = ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "5", "--signing-key", key]
    with SitlProcess([*args, "--mission-fault", "write-request1-error-ack"]):

        async def scenario(app, pilot):
            await tui.flow_loaded(app, pilot)
            await pilot.press("2")
            assert app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
            await pilot.press("3")
            view = app.query_one("#vehicle-view")
            app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
            app.query_one("#vehicle-key").value = key
            await pilot.press("escape", "c")
            await tui.until(pilot, lambda: view.conn is not None, what="the link")
            await pilot.press("u")
            await tui.until(pilot, lambda: "upload failed" in tui.log_text(app), what="error")
            assert "MissionRejected" in str(app.query_one("#vehicle-mission").render())
            await tui.notified(pilot, "MissionRejected")
            assert "upload" not in view.busy and view.conn is not None

        tui.run(tui.app(), scenario)


def test_offboard_stream_then_return_to_launch(tui, tmp_path):
    goal = tui.hand_made_plan(tmp_path / "plan.json", short=True).spec.trajectory.goal
    port = free_udp_port()
    args = ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "4"]
    with SitlProcess(args):

        async def scenario(app, pilot):
            await tui.flow_loaded(app, pilot)
            await pilot.press("2")
            assert app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
            await pilot.press("3", "m")
            view = app.query_one("#vehicle-view")
            assert view.way == "offboard"
            assert "offboard" in str(app.query_one("#vehicle-way").render())
            app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
            await pilot.press("escape", "c")
            await tui.until(pilot, lambda: view.monitor is not None, what="the link")
            await pilot.press("u")  # offboard: the geofence only
            await tui.until(pilot, lambda: view.fence is not None, what="the fence upload")
            assert view.uploaded is None and "uploaded the fence" in tui.log_text(app)
            await pilot.press("g", "y")
            await tui.until(pilot, lambda: "offboard stream done" in tui.log_text(app), 40)
            result = view.stream_result
            assert result.setpoints > 20 and result.aborted is None
            await tui.until(pilot, lambda: view.monitor.status().mode == "LOITER", what="HOLD")

            def at_goal() -> bool:  # within 8 m (a vehicle held back by a busy machine lags)
                track = view.recorder.track()
                return abs(track.x[-1] - goal[0]) < 0.08 and abs(track.y[-1] - goal[1]) < 0.08

            # it followed the stream from the start to the goal, and holds there
            await tui.until(pilot, at_goal, timeout=30, what="the vehicle at the goal")
            await pilot.press("r")
            assert "resume continues a mission" in tui.log_text(app)
            await pilot.press("R")
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("y")
            await tui.until(pilot, lambda: "return: accepted" in tui.log_text(app), what="RTL")
            await tui.until(pilot, lambda: view.monitor.status().mode == "RTL", what="RTL mode")

        tui.run(tui.app(), scenario)


def _settled(app, view):
    """A condition: no command is in flight and a heartbeat came after both (so the state it
    reports follows every key pressed before)."""
    since = time.monotonic()

    def condition() -> bool:
        if any(w.group == "command" and not w.is_finished for w in app.workers):
            return False
        return time.monotonic() - view.monitor.status().heartbeat_age > since

    return condition


def test_nothing_arms_without_a_confirmation_and_rtl_is_checked_against_the_fence(tui, tmp_path):
    """Connected to a SITL with the mission uploaded: every other key of the view leaves the
    vehicle disarmed; g asks (n: nothing happens; y: armed and started); with confirmations
    off (--yes) g starts at once. An RTL whose straight line home crosses a keep-out box asks
    with the box named (and is refused without a question when confirmations are off); a
    clear way home asks plainly and returns."""
    plan = tui.hand_made_plan(tmp_path / "plan.json")
    plan.spec.planner.keep_out = [[0.6, 0.8, 0.0, 0.2]]  # clear of the plan's path
    plan.save(tmp_path / "plan.json")
    geo = plan.spec.geo
    port = free_udp_port()
    args = ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "2"]
    with SitlProcess(args):

        async def scenario(app, pilot):
            await tui.flow_loaded(app, pilot)
            view = app.query_one("#vehicle-view")
            await pilot.press("3", "l")  # a plan loaded from the Vehicle view
            assert isinstance(app.screen, FilePicker)
            assert app.focused is app.screen.query_one("#picker-path")
            await pilot.press(*"plan.json", "enter")
            assert app.current_plan() is not None and "plan loaded" in tui.log_text(app)
            app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
            await pilot.press("escape", "c")
            await tui.until(pilot, lambda: view.monitor is not None, what="the link")
            await pilot.press("u")
            await tui.until(pilot, lambda: view.uploaded is not None, 30, what="the upload")
            assert view.fence is not None and "keep-out 1" in [p.name for p in view.fence.polygons]

            # home moved across the keep-out box: the straight way back (from where the
            # vehicle has drifted) runs through the box's centre
            s = view.monitor.status()
            y_home = s.y + (0.1 - s.y) * (1.0 - s.x) / (0.7 - s.x)
            lat, lon = (float(v) for v in geo.domain_to_geodetic(1.0, y_home))
            home = mavlink.MAV_CMD_DO_SET_HOME
            await asyncio.to_thread(view.control.command, home, 0, 0, 0, 0, lat, lon, 0)

            def home_moved() -> bool:
                h = view.monitor.status().home
                return h is not None and abs(h[1] - lon) < 5e-5  # COMMAND_LONG: float32

            await tui.until(pilot, home_moved, what="the new home")
            await pilot.press("R")
            assert isinstance(app.screen, ConfirmScreen)
            assert app.screen.question == "Return to launch across the fence?"
            assert any("keep-out 1" in w for w in app.screen.warnings)
            await pilot.press("n")
            assert "Return to launch across the fence: cancelled" in tui.log_text(app)
            app.confirm = False  # --yes: refused, not asked
            await pilot.press("R")
            assert not isinstance(app.screen, ConfirmScreen)
            assert "RTL refused: the straight line home crosses the geofence" in tui.log_text(app)
            app.confirm = True

            # no other key arms: each view key, the log toggles, help, escape
            for key in ("u", "m", "m", "v", "h", "r", "L", "L", "ctrl+l", "ctrl+l"):
                await pilot.press(key)
            await pilot.press("f1", "escape", "escape")
            await tui.until(pilot, lambda: "upload" not in view.busy, what="the upload")
            await tui.until(pilot, _settled(app, view), what="a heartbeat")
            assert not view.monitor.status().armed and not is_armed(view.conn.last_heartbeat)
            await pilot.press("g")
            assert isinstance(app.screen, ConfirmScreen)
            assert app.focused is app.screen.query_one("#confirm-no")  # enter cancels
            await pilot.press("enter")
            await tui.until(pilot, _settled(app, view), what="a heartbeat")
            assert not view.monitor.status().armed
            assert "Arm and start: cancelled" in tui.log_text(app)
            app.confirm = False  # --yes: g starts at once
            await pilot.press("g")
            assert not isinstance(app.screen, ConfirmScreen)
            await tui.until(pilot, lambda: "start: accepted" in tui.log_text(app), what="start")
            await tui.until(pilot, lambda: view.monitor.status().armed, what="armed")
            app.confirm = True

            # home back under the vehicle: a plain question, then RTL
            await asyncio.to_thread(view.control.command, home, 1)
            await tui.until(pilot, lambda: not home_moved(), what="home back")
            await pilot.press("R")
            assert app.screen.question == "Return to launch?"
            await pilot.press("y")
            await tui.until(pilot, lambda: view.monitor.status().mode == "RTL", what="RTL")

        tui.run(tui.app(), scenario)


def test_mavsdk_backend_uploads_and_commands(tui, tmp_path):
    """``via="mavsdk"`` (``dcs-gcs tui --via mavsdk``): MAVSDK bridged on the view's link
    uploads the fence and the mission (verified) and holds the vehicle; the log records its
    traffic."""
    tui.hand_made_plan(tmp_path / "plan.json")
    port = free_udp_port()
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "5"]):

        async def scenario(app, pilot):
            await tui.flow_loaded(app, pilot)
            assert app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
            await pilot.press("3")
            view = app.query_one("#vehicle-view")
            assert "via mavsdk" in str(app.query_one("#vehicle-way").render())
            app.query_one("#vehicle-url").value = f"udpin:127.0.0.1:{port}"
            await pilot.press("escape", "c")
            await tui.until(pilot, lambda: view.control is not None, 30, what="the link")
            assert view.control.name == "mavsdk"
            assert "(mavsdk)" in str(app.query_one("#vehicle-link").render())
            await pilot.press("v")  # no change of backend while connected
            assert view.via == "mavsdk" and "disconnect first" in tui.log_text(app)
            await pilot.press("u")
            await tui.until(pilot, lambda: view.uploaded is not None, 60, what="the upload")
            assert view.uploaded.verified and view.fence is not None
            await pilot.press("h")
            await tui.until(pilot, lambda: "hold: accepted" in tui.log_text(app), what="hold")
            # another plan loaded since the upload: g refuses, nothing asked
            assert app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
            await pilot.press("g")
            assert not isinstance(app.screen, ConfirmScreen)
            assert "the uploaded mission is another plan's" in tui.log_text(app)
            await pilot.press("c")
            assert view.conn is None
            assert view.tlog.stat().st_size > 1000

        tui.run(tui.app(via="mavsdk"), scenario)
