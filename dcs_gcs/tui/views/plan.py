"""The Plan view: edit the mission spec, run Algorithm 1 in a worker, inspect and export."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import ClassVar

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import DataTable, Input, Label, ProgressBar

from dcs_gcs.errors import Cancelled, DcsError, SpecError
from dcs_gcs.plan import Plan
from dcs_gcs.spec import MissionSpec
from dcs_gcs.tui.views.flow import draw_flow
from dcs_gcs.tui.widgets.field_map import FieldMap, Marker, Polyline
from dcs_gcs.tui.widgets.spec_form import SpecForm

START_STYLE = "bold black on #ffffff"
GOAL_STYLE = "bold black on #ffd000"
WAYPOINT_STYLE = "bold white on #d01010"
TRAJECTORY_STYLE = "bold #ff8040"


def fitted_spec(spec: MissionSpec, flow) -> MissionSpec:
    """``spec`` with the defaults that fit ``flow`` (start, goal, vehicle, a file's geo), as
    a plan on it will have them; ``spec`` itself when they cannot be fitted (the plan's
    error will say why)."""
    from dcs_gcs.errors import DcsError
    from dcs_gcs.flow.defaults import fitted

    try:
        return fitted(spec, flow)
    except DcsError:
        return spec


def plan_overlays(spec: MissionSpec, plan: Plan | None) -> tuple[list[Marker], list[Polyline]]:
    """Start, goal, waypoints numbered in visiting order and the trajectory, for a FieldMap."""
    t = spec.trajectory  # ends left unset (not fitted to a flow yet) are not drawn
    ends = ((t.start, "S", START_STYLE), (t.goal, "G", GOAL_STYLE))
    markers = [Marker(p[0], p[1], label, style) for p, label, style in ends if p is not None]
    paths: list[Polyline] = []
    if plan is not None:
        traj = plan.trajectory
        _, xy, _ = traj.sample(traj.duration / 400)
        paths.append(Polyline(xy, "•", TRAJECTORY_STYLE))
        for k, (x, y) in enumerate(plan.ordered_waypoints):
            markers.append(Marker(float(x), float(y), str(k + 1), WAYPOINT_STYLE))
    return markers, paths


class PlanView(Vertical):
    """Mission spec form, planning progress, the plan over the flow, orderings tried.

    The orderings table has one row per ordering the planner solved: ``*`` marks the one
    chosen (least J), ``!`` one without a feasible trajectory, ``-`` one skipped by a cap
    (``planner.max_seconds_per_order``, ``planner.max_iterations``; the log says why); an
    order is written in the waypoints' numbers on the map (their visiting order in the
    chosen plan), so the chosen one reads ``1-2-3``.
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("p", "plan", "Plan", tooltip="Compute waypoints and trajectory (Algorithm 1)"),
        Binding("x", "cancel", "Cancel", tooltip="Cancel the planning in progress"),
        Binding(
            "e", "export", "Export", tooltip="Export plan.json, .plan, .waypoints and the figures"
        ),
        Binding("l", "load", "Load", tooltip="Load a mission spec (.toml) or a plan (plan.json)"),
        Binding("s", "save_spec", "Save", tooltip="Save the form to the spec file (TOML)"),
    ]

    class Progress(Message):
        def __init__(self, done: int, total: int, label: str) -> None:
            super().__init__()
            self.done, self.total, self.label = done, total, label

    class FiguresDone(Message):
        """The plan's figures were written (``paths``), or failed (``error``)."""

        def __init__(self, paths: list[str], error: str = "") -> None:
            super().__init__()
            self.paths, self.error = paths, error

    class Finished(Message):
        """Planning ended: ``plan`` on success, else ``error`` (``cancelled`` if asked)."""

        def __init__(self, plan: Plan | None, error: str = "", cancelled: bool = False):
            super().__init__()
            self.plan, self.error, self.cancelled = plan, error, cancelled

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.plan: Plan | None = None
        self.planning = False
        self._cancel = threading.Event()

    def compose(self) -> ComposeResult:
        with Horizontal():
            with Vertical(id="plan-left", classes="side"):
                with Horizontal(classes="field"):
                    yield Label("spec file", classes="field-label")
                    yield Input(
                        "mission.toml", id="plan-spec-path", compact=True, select_on_focus=False
                    )
                with Horizontal(classes="field"):
                    yield Label("export to", classes="field-label")
                    yield Input("out", id="plan-out", compact=True, select_on_focus=False)
                yield SpecForm(id="plan-form")
            with Vertical(id="plan-main"):
                with Horizontal(id="plan-status-row"):
                    yield ProgressBar(total=1, id="plan-progress", show_eta=False)
                    yield Label("no plan", id="plan-status")
                yield FieldMap(id="plan-map")
                yield DataTable(id="plan-table", cursor_type="row", zebra_stripes=True)

    @property
    def form(self) -> SpecForm:
        return self.query_one(SpecForm)

    @property
    def fmap(self) -> FieldMap:
        return self.query_one("#plan-map", FieldMap)

    def focus_default(self) -> None:
        self.fmap.focus()

    def on_mount(self) -> None:
        self.query_one(DataTable).add_columns("#", "source", "order", "D", "E", "F", "J")

    # ------------------------------------------------------------------ spec
    def spec_path(self) -> Path:
        text = self.query_one("#plan-spec-path", Input).value.strip() or "mission.toml"
        path = Path(text).expanduser()
        return path if path.is_absolute() else self.app.workdir / path

    def load_spec(self, path: str | Path) -> bool:
        """Load a spec file into the form; errors are shown and the form is kept."""
        path = Path(path)
        try:
            spec = MissionSpec.load(path)
        except SpecError as exc:
            self.app.say(str(exc), severity="error")
            return False
        self.query_one("#plan-spec-path", Input).value = str(path)
        self.form.fill(spec)
        self.app.say(f"spec loaded from {path}")
        self.draw()
        return True

    def load_plan(self, path: str | Path) -> bool:
        """Load a saved plan: its spec goes into the form, the plan is shown."""
        try:
            plan = Plan.load(path)
        except SpecError as exc:
            self.app.say(str(exc), severity="error")
            return False
        self.form.fill(plan.spec)
        self.show_plan(plan)
        self.app.say(f"plan loaded from {path}")
        return True

    def action_load(self) -> None:
        from dcs_gcs.tui.screens.pick import FilePicker

        def load(path: Path | None) -> None:
            if path is not None:
                (self.load_plan if path.suffix == ".json" else self.load_spec)(path)

        self.app.push_screen(
            FilePicker(self.app.workdir, (".toml", ".json"), title="Load a spec or a plan"),
            load,
        )

    def action_save_spec(self) -> None:
        spec = self.form.validate_form()
        if spec is None:
            self.app.say(f"spec not saved: {self.form.error}", severity="error")
            return
        path = self.spec_path()
        try:
            spec.save(path)
        except OSError as exc:
            self.app.say(f"{path}: cannot write ({exc.strerror})", severity="error")
            return
        self.app.say(f"spec saved to {path}")

    def on_spec_form_changed(self, event: SpecForm.Changed) -> None:
        if event.spec is not None:
            self.draw()

    # ------------------------------------------------------------------ drawing
    def flow_changed(self, data) -> None:
        """The Flow view loaded ``data``: plan on it (the spec's flow source follows)."""
        field = self.form.field_widget("flow.source")
        if field.value != data.source:
            field.value = data.source
        self.draw()

    def draw(self) -> None:
        """The flow at the spec's start time, with start, goal (and the plan, once computed)."""
        data = self.app.flow_data
        if data is None:
            return
        spec = fitted_spec(self.form.spec, data.flow)
        t0 = spec.trajectory.t0
        draw_flow(self.fmap, data, t0, spec.geo.length_scale)
        same = self.plan is not None and fitted_spec(self.plan.spec, data.flow) == spec
        shown = self.plan if same else None
        self.fmap.set_overlays(*plan_overlays(spec, shown))
        self.fmap.set_caption(f"t0 = {t0:.2f}" + ("" if shown or not self.plan else " (edited)"))

    # ------------------------------------------------------------------ planning
    def action_plan(self) -> None:
        if self.planning:
            self.app.say("a plan is already being computed (x cancels it)", severity="warning")
            return
        spec = self.form.validate_form()
        if spec is None:
            self.app.say(f"cannot plan: {self.form.error}", severity="error")
            return
        self.planning = True
        self._cancel.clear()
        self.query_one("#plan-progress", ProgressBar).update(
            total=100, progress=0
        )  # not indeterminate: that animates
        self.query_one("#plan-status", Label).update("planning ...")
        p = spec.planner
        self.app.say(
            f"planning m={p.m} method={p.method} c1={p.c1} c2={p.c2} on {spec.flow.source}"
        )
        self._plan_worker(spec)

    def on_unmount(self) -> None:
        self._cancel.set()  # quitting (or SIGTERM) ends a planner child at once

    def action_cancel(self) -> None:
        if not self.planning:
            self.app.say("no planning in progress")
            return
        self._cancel.set()
        self.query_one("#plan-status", Label).update("cancelling ...")

    @work(thread=True, exclusive=True, group="plan")
    def _plan_worker(self, spec: MissionSpec) -> None:
        """Plan in a child process (the UI keeps the interpreter to itself), following it
        from this thread; the cancel key ends the child at once."""
        from dcs_gcs.planner_process import plan_in_process

        def progress(done: int, total: int, label: str) -> None:
            self.post_message(self.Progress(done, total, label))

        try:
            plan = plan_in_process(spec, progress=progress, cancel=self._cancel)
        except Cancelled as exc:
            self.post_message(self.Finished(None, str(exc), cancelled=True))
        except DcsError as exc:
            self.post_message(self.Finished(None, str(exc)))
        except Exception as exc:  # the process machinery itself: never take the UI down
            self.post_message(self.Finished(None, f"planning failed: {type(exc).__name__}: {exc}"))
        else:
            self.post_message(self.Finished(plan))

    def on_plan_view_progress(self, event: Progress) -> None:
        bar = self.query_one("#plan-progress", ProgressBar)
        bar.update(total=max(event.total, 1), progress=event.done)
        self.query_one("#plan-status", Label).update(event.label)

    def on_plan_view_finished(self, event: Finished) -> None:
        self.planning = False
        status = self.query_one("#plan-status", Label)
        bar = self.query_one("#plan-progress", ProgressBar)
        if event.plan is None:
            bar.update(total=1, progress=0)
            status.update("cancelled" if event.cancelled else "failed")
            self.app.say(event.error, severity="warning" if event.cancelled else "error")
            return
        bar.update(total=1, progress=1)
        self.show_plan(event.plan)

    def show_plan(self, plan: Plan) -> None:
        """Show a computed (or loaded) plan: map, orderings table, summary."""
        self.plan = plan
        c = plan.costs
        self.query_one("#plan-status", Label).update(
            f"J {c.text('J')}  D {c.text('D', '.3g')}  E {c.text('E', '.3g')}  "
            f"F {c.text('F', '.3g')}"
        )
        table = self.query_one(DataTable)
        table.clear()
        starred = False
        for i, o in enumerate(plan.orderings):
            chosen = not starred and o.success and list(o.order) == list(plan.order)
            starred = starred or chosen  # an order found by the search and a shuffle: once
            mark = "*" if chosen else ("" if o.success else "-" if o.skipped else "!")
            table.add_row(
                mark + str(i + 1),
                o.source,
                plan.order_text(o.order),
                *(o.costs.text(k, ".3g") for k in "DEF"),
                o.costs.text("J"),
            )
        self.draw()
        order = " ".join(
            f"{k + 1}:({x:.2f},{y:.2f})" for k, (x, y) in enumerate(plan.ordered_waypoints)
        )
        skipped = [o.skipped for o in plan.orderings if o.skipped]
        self.app.say(
            f"plan: {len(plan.waypoints)} waypoints {order}; duration "
            f"{plan.trajectory.duration:.3f}, J {c.text('J')}; {len(plan.orderings)} orderings "
            f"tried in {plan.seconds:.1f} s"
            + (f"; {len(skipped)} skipped (-): {skipped[0]}" if skipped else "")
        )

    # ------------------------------------------------------------------ export
    def out_dir(self) -> Path:
        text = self.query_one("#plan-out", Input).value.strip() or "out"
        path = Path(text).expanduser()
        return path if path.is_absolute() else self.app.workdir / path

    def action_export(self) -> None:
        from dcs_gcs.mission import plan_to_mission, write_plan, write_wpl

        if self.plan is None:
            self.app.say("nothing to export: compute a plan first (p)", severity="warning")
            return
        out = self.out_dir()
        try:
            out.mkdir(parents=True, exist_ok=True)
            self.plan.save(out / "plan.json")
            mission = plan_to_mission(self.plan)
            write_plan(out / "mission.plan", mission)
            write_wpl(out / "mission.waypoints", mission)
        except OSError as exc:
            self.app.say(f"{out}: cannot write ({exc.strerror})", severity="error")
            return
        except DcsError as exc:
            self.app.say(str(exc), severity="error")
            return
        self.app.say(
            f"exported {out / 'plan.json'}, mission.plan, mission.waypoints "
            f"({len(mission)} mission items); drawing the figures ..."
        )
        self._figures(self.plan, out)

    @work(thread=True, group="figures")
    def _figures(self, plan: Plan, out: Path) -> None:
        """waypoints.png, trajectory.png and reconstruction.png, as ``dcs-gcs plan`` does."""
        from dcs_gcs.analysis import plan_figures
        from dcs_gcs.tui.views.flow import load_flow_data

        flow = plan.spec.flow
        try:
            data = load_flow_data(flow.source, flow.load_params())  # cached, shared
            paths, _ = plan_figures(plan, data.reference(plan.spec.planner.noise), out)
        except (DcsError, OSError, ValueError) as exc:
            self.post_message(self.FiguresDone([], f"figures not written: {exc}"))
            return
        self.post_message(self.FiguresDone(paths))

    def on_plan_view_figures_done(self, event: FiguresDone) -> None:
        if event.error:
            self.app.say(event.error, severity="error")
        else:
            self.app.say("wrote " + ", ".join(Path(p).name for p in event.paths))
