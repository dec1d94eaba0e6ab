"""The Plan view: bad forms, cancelling Algorithm 1 in its worker, infeasible requests.

(Planning m = 5 on the built-in double gyre, the results and export are tested end to end
in ``tests/tui/test_end_to_end.py``.) These use the double gyre sampled every 0.1 time
units, so that the planner's POD step, after which a cancel takes effect, is short.
"""

from __future__ import annotations

from dcs_gcs.flow import DoubleGyre, save_npz

SMALL = {"planner.m": "5", "planner.c1": "2", "planner.c2": "2", "trajectory.nodes": "4"}


def test_bad_form_cancel_and_infeasible_plan(tui, tmp_path):
    coarse = tmp_path / "gyre.npz"
    save_npz(coarse, DoubleGyre(dt=0.1))

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("2")
        view = app.query_one("#plan-view")
        form = view.form
        for name, text in SMALL.items():
            form.field_widget(name).value = text
        form.field_widget("planner.m").value = "0"
        await pilot.press("escape", "p")
        assert not view.planning and "cannot plan: planner.m must be" in tui.log_text(app)
        form.field_widget("planner.m").value = "5"
        await pilot.press("escape")
        assert form.field_widget("flow.source").value == str(coarse)

        # cancel: the key is handled while the planner runs; its child process is ended
        tui.send_keys(app, ("p", "p"))
        await tui.until(pilot, lambda: view.planning, what="the planner to start")
        tui.send_keys(app, ("x", "x"))
        await tui.until(pilot, lambda: not view.planning, timeout=60, what="the cancel")
        assert "cancelled" in str(app.query_one("#plan-status").render())
        assert "planning cancelled by the operator" in tui.log_text(app)
        assert view.plan is None
        await pilot.press("x")
        assert "no planning in progress" in tui.log_text(app)

        # an unreachable start: the planner's error, named, in the UI
        form.field_widget("trajectory.start").value = "5.0, 5.0"
        await pilot.press("escape", "p")
        await tui.until(pilot, lambda: not view.planning, timeout=60, what="the error")
        assert "failed" in str(app.query_one("#plan-status").render())
        await tui.notified(pilot, "start")
        assert view.plan is None
        await pilot.press("e")
        assert "nothing to export" in tui.log_text(app)

    tui.run(tui.app(flow=str(coarse)), scenario)
