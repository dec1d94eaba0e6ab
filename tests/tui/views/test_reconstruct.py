"""The Reconstruct view's messages when there is nothing (usable) to reconstruct from.

(Reconstruction from live samples and from a recorded log is tested end to end in
``tests/tui/test_end_to_end.py``.)
"""

from __future__ import annotations


def test_nothing_to_reconstruct_from(tui, tmp_path):
    tui.hand_made_plan(tmp_path / "plan.json")
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("4", "k")
        assert "no live samples: connect to a vehicle first" in tui.log_text(app)
        view = app.query_one("#reconstruct-view")
        assert not view.live
        await pilot.press("right_square_bracket")
        assert "no reconstruction yet" in tui.log_text(app)
        view.open_log(empty)
        assert "a log is reviewed against its plan" in tui.log_text(app)
        assert app.query_one("#plan-view").load_plan(tmp_path / "plan.json")
        view.open_log(empty)
        await tui.until(pilot, lambda: not view.running, what="the review")
        await tui.notified(pilot, "empty.tlog: no flow samples")
        assert "failed" in str(app.query_one("#recon-summary").render())
        assert view.report is None
        await pilot.press("1", "right_square_bracket")  # still working
        assert app.query_one("#flow-map").caption == "t = 0.50"

    tui.run(tui.app(), scenario)
