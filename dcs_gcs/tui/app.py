"""The operator's terminal UI: Flow, Plan, Vehicle, Reconstruct and Sweep views over the
library.

Every view is a thin layer over the same library calls as the CLI. Long work (loading a
flow, planning, the SITL, the vehicle link, commands, uploads, streams, reconstruction)
runs in thread workers, which talk to the UI only by posting messages (``post_message`` is
thread-safe), never by touching widgets; live vehicle state is read by UI timers from the
library's thread-safe monitor and sample recorder.

Whatever arms, moves or abandons a vehicle asks first (:meth:`DcsApp.ask`), unless the app
was started with ``confirm=False`` (``dcs-gcs tui --yes``) or the spec says
``mission.confirm = false``.
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.widgets import Footer, RichLog, TabbedContent, TabPane, Tabs

from dcs_gcs.tui.views.flow import FlowView
from dcs_gcs.tui.views.plan import PlanView, fitted_spec
from dcs_gcs.tui.views.reconstruct import ReconstructView
from dcs_gcs.tui.views.sweep import SweepView
from dcs_gcs.tui.views.vehicle import VehicleView

#: (tab id, title, view class), in tab order; the digit keys 1.. select them.
VIEWS = (
    ("flow", "Flow", FlowView),
    ("plan", "Plan", PlanView),
    ("vehicle", "Vehicle", VehicleView),
    ("reconstruct", "Reconstruct", ReconstructView),
    ("sweep", "Sweep", SweepView),
)

_SEVERITY_STYLE = {"information": "", "warning": "yellow", "error": "bold red"}


class DcsApp(App[None]):
    """The dcs-gcs operator console.

    Parameters
    ----------
    spec_path
        Mission spec (TOML) to load at start; errors are shown and the defaults kept.
    flow
        Flow to load at start (``double-gyre`` or a path); default: the spec's flow source.
    workdir
        Directory of the file pickers and of relative output paths (default: the cwd).
    timestamps
        Prefix log lines with the wall-clock time (off for reproducible screenshots).
    confirm
        Ask before arming, RTL, and disconnecting or quitting while armed (False:
        ``--yes``, for scripted use; the spec's ``mission.confirm = false`` does the same).
    via
        Backend of the Vehicle view's commands and uploads: ``pymavlink`` or ``mavsdk``.
    """

    CSS_PATH = "app.tcss"
    TITLE = "dcs-gcs"
    #: Below 30 rows the log panel shrinks and the Plan view's table too (80 x 24 fits).
    VERTICAL_BREAKPOINTS: ClassVar[list[tuple[int, str]]] = [(0, "-short"), (30, "-tall")]
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f1,question_mark", "help", "Help", tooltip="Show every key"),
        *[
            Binding(str(i + 1), f"tab('{tab}')", title, show=False, tooltip=f"{title} view")
            for i, (tab, title, _) in enumerate(VIEWS)
        ],
        Binding("ctrl+l", "toggle_log", "Log", show=False, tooltip="Show or hide the log panel"),
        Binding("escape", "leave_input", "Leave field", show=False),
        Binding(
            "ctrl+q", "quit", "Quit", tooltip="Quit (stops the SITL and the link; asks if armed)"
        ),
    ]

    def __init__(
        self,
        spec_path: str | Path | None = None,
        flow: str | None = None,
        *,
        flow_options: dict | None = None,
        workdir: str | Path | None = None,
        timestamps: bool = True,
        confirm: bool = True,
        via: str = "pymavlink",
    ) -> None:
        super().__init__()
        self.confirm = confirm
        self.via = via
        self.spec_path = Path(spec_path) if spec_path else None
        self.initial_flow = flow
        self.initial_flow_options = dict(flow_options or {})
        self.workdir = Path(workdir) if workdir else Path.cwd()
        self.timestamps = timestamps
        self.flow_data = None  # the FlowData of the Flow view, once loaded

    def compose(self) -> ComposeResult:
        with TabbedContent(id="tabs"):
            for i, (tab, title, view) in enumerate(VIEWS):
                with TabPane(f"{i + 1} {title}", id=tab):
                    yield view(id=f"{tab}-view")
        yield RichLog(id="log", markup=False, wrap=True, max_lines=500)
        yield Footer(show_command_palette=False, compact=True)

    def on_mount(self) -> None:
        self.query_one(Tabs).can_focus = False
        plan = self.query_one(PlanView)
        if self.spec_path is not None:
            plan.load_spec(self.spec_path)
        if self.initial_flow_options:
            spec = copy.deepcopy(plan.form.spec)
            for key, value in self.initial_flow_options.items():
                setattr(spec.flow, key, list(value) if isinstance(value, tuple) else value)
            plan.form.fill(spec)
        source = self.initial_flow or plan.form.spec.flow.source
        self.query_one(FlowView).load(source)
        self.query_one(FlowView).focus_default()

    # ------------------------------------------------------------------ messages
    def say(self, text: str, severity: str = "information") -> None:
        """Log ``text`` in the log panel; warnings and errors also pop up a notification.

        Paths under the working directory are shown relative to it.
        """
        text = text.replace(f"{self.workdir}{os.sep}", "")
        log = self.query_one("#log", RichLog)
        line = Text()
        if self.timestamps:
            line.append(time.strftime("%H:%M:%S "), "dim")
        line.append(text, _SEVERITY_STYLE.get(severity, ""))
        log.write(line)
        if severity != "information":
            self.notify(text, severity=severity, timeout=6)

    def on_flow_view_loaded(self, event: FlowView.Loaded) -> None:
        self.flow_data = event.data
        self.query_one(PlanView).flow_changed(event.data)

    def current_plan(self):
        """The plan computed (or loaded) in the Plan view, or None."""
        return self.query_one(PlanView).plan

    def flow_options(self) -> dict:
        """The flow file keys (depth, time window, bbox, ...) of the Plan form's spec."""
        return self.query_one(PlanView).form.spec.flow.file_options()

    def current_spec(self, flow=None):
        """The spec of the current plan, else the Plan form's last valid spec (with the
        defaults that fit ``flow``, default the loaded flow, as a plan on it will have them)."""
        plan = self.current_plan()
        spec = plan.spec if plan is not None else self.query_one(PlanView).form.spec
        flow = flow if flow is not None else getattr(self.flow_data, "flow", None)
        return spec if flow is None else fitted_spec(spec, flow)

    # ------------------------------------------------------------------ confirmations
    def confirmations(self) -> bool:
        """Whether to ask before arming and the like (``confirm`` and ``mission.confirm``)."""
        return self.confirm and self.current_spec().mission.confirm

    def ask(
        self,
        question: str,
        consequence: str,
        then: Callable[[], None],
        *,
        warnings: list[str] | None = None,
        yes: str = "Yes",
        always: bool = False,
    ) -> None:
        """Run ``then()`` once the operator confirms ``question``; at once when
        confirmations are off (unless ``always``). A cancel is logged."""
        from dcs_gcs.tui.screens.confirm import ConfirmScreen

        if not always and not self.confirmations():
            then()
            return
        if isinstance(self.screen, ConfirmScreen):
            return  # one question at a time

        def answered(ok: bool | None) -> None:
            if ok:
                then()
            else:
                self.say(f"{question.rstrip('?')}: cancelled")

        self.push_screen(ConfirmScreen(question, consequence, warnings, yes), answered)

    async def action_quit(self) -> None:
        """Quit; while the vehicle is armed, after the operator confirms."""
        consequence = self.query_one(VehicleView).leaving_consequence("quit")
        if consequence is None:
            self.exit()
        else:
            self.ask("Quit while the vehicle is armed?", consequence, self.exit, yes="Quit")

    # ------------------------------------------------------------------ actions
    def active_view(self):
        tab = self.query_one(TabbedContent).active
        return self.query_one(f"#{tab}-view")

    def action_tab(self, tab: str) -> None:
        self.query_one(TabbedContent).active = tab

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        self.active_view().focus_default()

    def action_leave_input(self) -> None:
        self.active_view().focus_default()

    def action_toggle_log(self) -> None:
        log = self.query_one("#log")
        log.display = not log.display

    def action_help(self) -> None:
        from dcs_gcs.tui.screens.help import HelpScreen

        groups = [("Global", list(self.BINDINGS))]
        groups += [(title, list(view.BINDINGS)) for _, title, view in VIEWS]
        self.push_screen(HelpScreen(groups))
