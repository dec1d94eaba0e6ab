"""Fixtures to drive the TUI with Textual's pilot from plain (synchronous) tests."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from textual import events

from dcs_gcs.plan import OrderingResult, Plan, Trajectory
from dcs_gcs.spec import MissionSpec
from dcs_gcs.tui.app import DcsApp


def hand_made_plan(path: Path, short: bool = False) -> Plan:
    """A small deterministic plan (start, three waypoints, goal; two orderings), saved.

    ``short``: a plan of one flow-time unit near the start (for quick flights).
    """
    spec = MissionSpec()
    xy = np.array([[0.1, 0.1], [0.5, 0.3], [0.9, 0.6], [1.4, 0.4], [1.9, 0.9]])
    t = np.linspace(0.0, 4.0, len(xy))
    if short:
        xy, t = 0.1 + (xy - 0.1) / 5, t / 4
        spec.trajectory.goal = xy[-1].tolist()
    traj = Trajectory(t, xy, np.gradient(xy, t, axis=0), np.arange(len(xy)))
    orderings = [
        OrderingResult([0, 1, 2], "search", 4.0, 0.002, 1.5, 4.152, True, 12, 0.2),
        OrderingResult([1, 0, 2], "shuffle", 4.6, 0.003, 1.9, 4.793, True, 15, 0.3),
    ]
    costs = {"D": 4.0, "E": 0.002, "F": 1.5, "J": 4.152}
    plan = Plan(spec, xy[1:4], [0, 1, 2], [0, 1, 2], traj, costs, orderings, seconds=1.0)
    plan.save(path)
    return plan


class Driver:
    """Starts apps in ``workdir`` and drives them; helpers for waiting and reading the UI."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir

    hand_made_plan = staticmethod(hand_made_plan)

    def app(self, **kwargs) -> DcsApp:
        kwargs.setdefault("workdir", self.workdir)
        kwargs.setdefault("timestamps", False)
        return DcsApp(**kwargs)

    @staticmethod
    def run(
        app: DcsApp,
        scenario: Callable,
        size: tuple[int, int] = (80, 24),
        messages: list | None = None,
    ) -> None:
        """Run ``await scenario(app, pilot)`` inside ``app.run_test`` at terminal ``size``;
        every message the app's widgets receive is appended to ``messages`` if given."""

        async def main() -> None:
            hook = messages.append if messages is not None else None
            async with app.run_test(size=size, message_hook=hook) as pilot:
                await scenario(app, pilot)

        asyncio.run(main())

    @staticmethod
    async def until(pilot, condition: Callable[[], bool], timeout: float = 20.0, what: str = ""):
        """Let the app run until ``condition()`` holds; fail after ``timeout`` seconds."""
        await pilot.pause()
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                log = Driver.log_text(pilot.app)[-1500:]
                raise AssertionError(f"timed out after {timeout} s waiting for {what}; log: {log}")
            await asyncio.sleep(0.05)  # not pilot.pause: it forces a screen update each time

    @staticmethod
    def send_keys(app: DcsApp, *keys: tuple[str, str]) -> None:
        """Queue ``(key, character)`` presses as the terminal would, without the pilot's wait
        for the process to go idle (which, while a worker thread computes, waits until it
        is done and so cannot show that the UI answers meanwhile)."""
        for key, char in keys:
            event = events.Key(key, char)
            event.set_sender(app)
            app._driver.send_message(event)

    async def flow_loaded(self, app: DcsApp, pilot) -> None:
        await self.until(pilot, lambda: app.flow_data is not None, what="the flow to load")
        await pilot.pause()

    @staticmethod
    def log_text(app: DcsApp) -> str:
        """Everything the log panel shows, wrapped lines joined by single spaces."""
        return " ".join(" ".join(s.text.split()) for s in app.query_one("#log").lines)

    @staticmethod
    def notifications(app: DcsApp) -> list[str]:
        return [n.message for n in app._notifications]

    @staticmethod
    async def notified(pilot, text: str, timeout: float = 10.0) -> None:
        """Wait for a notification containing ``text`` (``App.notify`` posts a message, so
        it lands after the handler that raised it has returned)."""
        await Driver.until(
            pilot,
            lambda: any(text in n for n in Driver.notifications(pilot.app)),
            timeout,
            what=f"a notification containing {text!r}",
        )


@pytest.fixture
def tui(tmp_path) -> Driver:
    return Driver(tmp_path)
