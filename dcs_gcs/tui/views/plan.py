"""The Plan view: edit the mission spec, run Algorithm 1 in a worker, inspect and export."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Input, Label, ProgressBar

from dcs_gcs.errors import SpecError
from dcs_gcs.spec import MissionSpec
from dcs_gcs.tui.views.flow import draw_flow
from dcs_gcs.tui.widgets.field_map import FieldMap, Marker
from dcs_gcs.tui.widgets.spec_form import SpecForm

START_STYLE = "bold black on #ffffff"
GOAL_STYLE = "bold black on #ffd000"
WAYPOINT_STYLE = "bold white on #d01010"


class PlanView(Vertical):
    """Mission spec form, planning progress, the plan over the flow, orderings tried."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("l", "load_spec", "Load spec", tooltip="Load a mission spec (TOML)"),
        Binding("s", "save_spec", "Save spec", tooltip="Save the form to the spec file (TOML)"),
    ]

    def compose(self) -> ComposeResult:
        with Horizontal():
            with Vertical(id="plan-left", classes="side"):
                with Horizontal(classes="field"):
                    yield Label("spec file", classes="field-label")
                    yield Input("mission.toml", id="plan-spec-path", compact=True)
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
        self.query_one(DataTable).add_columns("#", "source", "order", "D", "E", "F", "J", "ok")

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

    def action_load_spec(self) -> None:
        from dcs_gcs.tui.screens.pick import FilePicker

        self.app.push_screen(
            FilePicker(self.app.workdir, (".toml",), title="Load a mission spec"),
            lambda path: self.load_spec(path) if path else None,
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
        spec = self.form.spec
        t0 = spec.trajectory.t0
        draw_flow(self.fmap, data, t0)
        (sx, sy), (gx, gy) = spec.trajectory.start, spec.trajectory.goal
        markers = [Marker(sx, sy, "S", START_STYLE), Marker(gx, gy, "G", GOAL_STYLE)]
        self.fmap.set_overlays(markers, [])
        self.fmap.set_caption(f"t0 = {t0:.2f}")
