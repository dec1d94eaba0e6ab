"""The Vehicle view against real UDP links: a silent URL, the built-in SITL, named errors."""

from __future__ import annotations

from sitl.launcher import SitlProcess, free_udp_port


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
            await pilot.press("u")
            assert "nothing to upload in offboard mode" in tui.log_text(app)
            await pilot.press("g")
            await tui.until(pilot, lambda: "offboard stream done" in tui.log_text(app), 40)
            result = view.stream_result
            assert result.setpoints > 20 and result.aborted is None
            track = view.recorder.track()
            # it followed the stream from the start to near the goal (within 8 m) and holds
            assert abs(track.x[-1] - goal[0]) < 0.08 and abs(track.y[-1] - goal[1]) < 0.08
            await tui.until(pilot, lambda: view.monitor.status().mode == "LOITER", what="HOLD")
            await pilot.press("r")
            assert "resume continues a mission" in tui.log_text(app)
            await pilot.press("R")
            await tui.until(pilot, lambda: "return: accepted" in tui.log_text(app), what="RTL")
            await tui.until(pilot, lambda: view.monitor.status().mode == "RTL", what="RTL mode")

        tui.run(tui.app(), scenario)
