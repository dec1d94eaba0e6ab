"""The go key's question when the start is off the plan's flow time: wait for the scheduled
start, re-time the plan to the flow time at the start, go anyway, or cancel
(:class:`~dcs_gcs.link.flow_clock.StartCheck` says by how much and what can be done)."""

from __future__ import annotations

from typing import Any, ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Label, Static


class ScheduleScreen(ModalScreen[str | None]):
    """Ask what to do with an off-schedule start; dismisses with ``"wait"``, ``"retime"``,
    ``"go"`` or None (cancel)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("w", "choose('wait')", "Wait", tooltip="Wait for the scheduled start"),
        Binding("t", "choose('retime')", "Re-time", tooltip="Re-time the plan to now, then go"),
        Binding("g", "choose('go')", "Go anyway", tooltip="Fly off schedule (flagged)"),
        Binding("escape,n", "choose(None)", "Cancel"),
    ]

    def __init__(self, check: Any) -> None:
        super().__init__()
        self.check = check

    def compose(self) -> ComposeResult:
        c = self.check
        keys = ["[b]t[/] re-time the plan to t0 = " + f"{c.at_start:.6g}, then go"]
        if c.can_wait:
            keys.insert(0, f"[b]w[/] wait {c.wait_seconds:.1f} s (vehicle time) for the start")
        keys += ["[b]g[/] go anyway (flagged)", "[b]Esc[/] cancel"]
        with Vertical(id="schedule"):
            yield Label("Off schedule", classes="heading")
            yield Static(c.describe(), id="schedule-check")
            yield Static("\n".join(keys), id="schedule-keys")

    def action_choose(self, choice: str | None) -> None:
        if choice == "wait" and not self.check.can_wait:
            self.app.bell()
            return
        self.dismiss(choice)
