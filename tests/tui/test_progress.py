"""PostedProgress: a worker's progress posted at a rate the UI can draw, the last step always."""

from __future__ import annotations

from dcs_gcs.tui.progress import PostedProgress


class _Target:
    def __init__(self) -> None:
        self.posted: list[tuple] = []

    def post_message(self, message) -> None:
        self.posted.append(message)


def test_a_fast_loop_posts_its_first_and_last_steps_only():
    target, now = _Target(), [0.0]
    progress = PostedProgress(target, lambda *step: step, interval=0.1, clock=lambda: now[0])
    for k in range(1, 93):  # 92 items in no time: the first and the stage's end
        progress(k, 92, f"upload item {k - 1}")
    for k in range(1, 93):  # the download check, a new stage
        progress(k, 92, f"download item {k - 1}")
    assert target.posted == [
        (1, 92, "upload item 0"),
        (92, 92, "upload item 91"),
        (92, 92, "download item 91"),
    ]
    assert progress.posted == 3


def test_a_slow_loop_posts_at_most_once_per_interval():
    target, now = _Target(), [0.0]
    progress = PostedProgress(target, lambda *step: step, interval=0.125, clock=lambda: now[0])
    for k in range(1, 101):
        now[0] += 1 / 32  # 3.125 s in all
        progress(k, 100, "")
    assert 3.125 / 0.125 - 1 <= len(target.posted) <= 3.125 / 0.125 + 2
    assert target.posted[-1] == (100, 100, "")
