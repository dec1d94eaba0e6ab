"""The Reconstruct view: the whole field from the vehicle's flow samples, and its error.

Two sources: the live link (the Vehicle view's sample recorder, fused by a causal Kalman
filter as samples arrive, :class:`dcs_gcs.analysis.LiveReconstruction`, compared with the
flow loaded in the Flow view), or a recorded ``.tlog`` reviewed against the current plan by
:func:`dcs_gcs.analysis.review_flight`, exactly as ``dcs-gcs reconstruct LOG --plan
plan.json`` does (flown and planned-path errors, the track's offset). Both use the flow's
reference of the Flow view's cache and the analysis's noise rule (the sensor's reported
noise, else the spec's, else 1 %). Shown: the reconstructed field at a chosen time, the error
map (RMS over time), and the relative full-field error over time beside the model's floor.
The export key writes the figures as PNG into the Plan view's export folder: a log's
review as ``dcs-gcs reconstruct`` draws them (in a folder named after the log, so that the
plan's own ``reconstruction.png`` stays), the live estimate's field and error in ``live/``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import Label, Sparkline, Static

from dcs_gcs.errors import DcsError
from dcs_gcs.tui.views.plan import plan_overlays
from dcs_gcs.tui.widgets.field_map import FieldMap, Polyline

SAMPLE_STYLE = "bold #40e0ff"
#: Seconds between live updates.
LIVE_INTERVAL = 2.0


class ReconstructView(Vertical):
    """Reconstructed field, error map and error over time."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("k", "live", "Live", tooltip="Reconstruct from the live samples (Kalman), on/off"),
        Binding("o", "open", "Open log", tooltip="Review a recorded .tlog against the plan"),
        Binding("e", "export", "Export", tooltip="Write the figures (PNG) to the export folder"),
        Binding("left_square_bracket", "step(-1)", "t-", tooltip="Earlier time"),
        Binding("right_square_bracket", "step(1)", "t+", tooltip="Later time"),
    ]

    class Done(Message):
        """A reconstruction; ``review`` is the FlightReview of a log (None when live)."""

        def __init__(
            self,
            source: str,
            estimate: Any,
            report: Any,
            samples: Any,
            review: Any = None,
            flight: Any = None,
        ) -> None:
            super().__init__()
            self.source, self.estimate, self.report = source, estimate, report
            self.samples, self.review, self.flight = samples, review, flight

    class Exported(Message):
        """Figures written (``paths``), or ``error``."""

        def __init__(self, paths: list[str], error: str = "") -> None:
            super().__init__()
            self.paths, self.error = paths, error

    class Failed(Message):
        def __init__(self, error: str) -> None:
            super().__init__()
            self.error = error

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.live = False
        self.running = False
        self.time = 0.0
        self.estimate = None
        self.report = None
        self.samples = None
        self.source = ""
        self.review = None  # the FlightReview of a log
        self.flight = None  # the FlightLog it reviewed
        self._live: Any = None  # (FlowData, LiveReconstruction) of the live samples

    def compose(self) -> ComposeResult:
        with Horizontal():
            with Vertical(id="recon-maps"):
                yield FieldMap(id="recon-map")
                yield FieldMap(id="recon-error")
            with Vertical(id="recon-side", classes="side"):
                yield Static("no reconstruction", id="recon-summary")
                yield Label("error over time", classes="heading")
                yield Sparkline([], id="recon-over-time")
                yield Static("", id="recon-times")

    def focus_default(self) -> None:
        self.query_one("#recon-map").focus()

    def on_mount(self) -> None:
        self.set_interval(LIVE_INTERVAL, self._live_tick)

    # ------------------------------------------------------------------ actions
    def action_live(self) -> None:
        self.live = not self.live
        self.app.say(f"live reconstruction {'on' if self.live else 'off'}")
        if self.live:
            self._live_tick()

    def _live_tick(self) -> None:
        if not self.live or self.running:
            return
        recorder = self.app.query_one("#vehicle-view").recorder
        if recorder is None:
            self.live = False
            self.app.say("no live samples: connect to a vehicle first", severity="warning")
            return
        samples = recorder.samples()
        if len(samples) == 0 or (self._live and len(samples) == self._live[1].fused):
            return
        self._start("live samples", samples, recorder.sensor_noise())

    def action_open(self) -> None:
        from dcs_gcs.tui.screens.pick import FilePicker

        self.app.push_screen(
            FilePicker(self.app.workdir, (".tlog",), title="Open a telemetry log"),
            lambda path: self.open_log(path) if path else None,
        )

    def open_log(self, path: str | Path) -> None:
        """Review a recorded flight against the current plan, as ``dcs-gcs reconstruct``
        does: the field from the flown samples, and the error from the planned path."""
        plan = self.app.current_plan()
        if plan is None:
            self.app.say(
                "a log is reviewed against its plan: compute or load the plan first (Plan view)",
                severity="warning",
            )
            return
        if self.running:
            self.app.say("a reconstruction is running", severity="warning")
            return
        self.live = False
        self.running = True
        if self.report is None:
            self.query_one("#recon-summary", Static).update(f"reviewing {Path(path).name} ...")
        self.app.say(f"reviewing the flight in {path}")
        self._review(Path(path), plan)

    @work(thread=True, exclusive=True, group="reconstruct")
    def _review(self, path: Path, plan: Any) -> None:
        from dcs_gcs.analysis import review_flight
        from dcs_gcs.link.flight_log import flown_plan, read_flight
        from dcs_gcs.tui.views.flow import load_flow_data

        flow = plan.spec.flow
        try:
            plan = flown_plan(path) or plan  # a flight re-timed at its start flew that one
            flight = read_flight(path, plan)
            data = load_flow_data(flow.source, flow.load_params())  # cached, shared
            review = review_flight(plan, flight, reference=data.reference(plan.spec.planner.noise))
        except (DcsError, OSError, ValueError) as exc:
            self.post_message(self.Failed(f"review of {path} failed: {exc}"))
            return
        self.post_message(
            self.Done(str(path), review.estimate, review.report, flight.samples, review, flight)
        )

    def _start(self, source: str, samples: Any, noise: float) -> None:
        data = self.app.flow_data
        if data is None:
            self.app.say("load the reference flow first (Flow view)", severity="warning")
            return
        self.running = True
        if self.report is None:
            self.query_one("#recon-summary", Static).update(f"reconstructing from {source} ...")
        self._worker(source, samples, noise, data, self.app.current_spec())

    @work(thread=True, exclusive=True, group="reconstruct")
    def _worker(self, source: str, samples: Any, noise: float, data: Any, spec: Any) -> None:
        from dcs_gcs.analysis import LiveReconstruction, noise_sigma

        try:
            if self._live is None or self._live[0] is not data:
                reference = data.reference(spec.planner.noise)
                sigma, _ = noise_sigma(reference.model, spec.planner.noise, noise)
                self._live = (data, LiveReconstruction(reference, sigma))
            estimate, report = self._live[1].update(samples)
        except (DcsError, OSError, ValueError) as exc:
            self.post_message(self.Failed(f"reconstruction from {source} failed: {exc}"))
            return
        self.post_message(self.Done(source, estimate, report, samples))

    def on_reconstruct_view_failed(self, event: Failed) -> None:
        self.running = False
        self.live = False
        self.query_one("#recon-summary", Static).update("reconstruction failed")
        self.app.say(event.error, severity="error")

    def on_reconstruct_view_done(self, event: Done) -> None:
        self.running = False
        self.estimate, self.report, self.samples = event.estimate, event.report, event.samples
        self.source, self.review, self.flight = event.source, event.review, event.flight
        r, review = event.report, event.review
        lines = [
            Path(event.source).name,
            f"{r.samples} samples"
            + (f" ({sum(r.dropped.values())} dropped)" if sum(r.dropped.values()) else ""),
            f"error {r.error:.4g}",
            f"floor {r.floor:.4g}",
            f"ratio {r.ratio:.2f}",
        ]
        if review is not None:
            lines.append(f"planned path {review.planned_error:.4g}")
            if review.offset_mean is not None:
                lines.append(f"offset {review.offset_mean:.1f} m (max {review.offset_max:.1f})")
            sc = review.screen  # the flow clock: the flight's flow window beside the plan's
            if sc is not None and sc.flow_window is not None:
                lines.append(f"flow t {sc.flow_window[0]:.4g}-{sc.flow_window[1]:.4g}")
                lines.append(f"plan t {sc.plan_window[0]:.4g}-{sc.plan_window[1]:.4g}")
            for text in review.warnings:
                self.app.say(f"{Path(event.source).name}: {text}", severity="warning")
        self.query_one("#recon-summary", Static).update("\n".join(lines))
        series = np.asarray(r.error_over_time)
        step = max(1, series.size // 60)
        self.query_one("#recon-over-time", Sparkline).data = list(series[::step])
        self.query_one("#recon-times", Static).update(
            f"t {r.times[0]:g}..{r.times[-1]:g}  max {series.max():.3g}"
        )
        planned = f"; planned path {review.planned_error:.4g}" if review is not None else ""
        self.app.say(
            f"reconstruction from {event.source}: {r.samples} samples, error {r.error:.4g} "
            f"(floor {r.floor:.4g}, ratio {r.ratio:.2f}){planned}"
        )
        for w in review.warnings if review is not None else []:
            self.app.say(f"warning: {w.message}", severity="warning")
        if self.time == 0.0:
            self.time = float(r.times[0])
        self.draw()

    def action_export(self) -> None:
        if self.report is None:
            self.app.say("nothing to export: k for live samples, o for a log", severity="warning")
            return
        out = self.app.query_one("#plan-view").out_dir()
        if self.review is not None:
            plan = self.app.current_plan()
            if plan is None:
                self.app.say("the review's plan is gone: load it again", severity="warning")
                return
            folder = out / Path(self.source).stem
            self._export_review(plan, self.flight, folder)
        else:
            folder = out / "live"
            self._export_live(folder, self.time, self.app.current_plan(), self.app.current_spec())
        self.app.say(f"writing the figures to {folder} ...")

    @work(thread=True, group="export")
    def _export_review(self, plan: Any, flight: Any, folder: Path) -> None:
        from dcs_gcs.analysis import review_flight
        from dcs_gcs.tui.views.flow import load_flow_data

        flow = plan.spec.flow
        try:
            data = load_flow_data(flow.source, flow.load_params())
            reference = data.reference(plan.spec.planner.noise)
            review = review_flight(plan, flight, reference=reference, outdir=folder)
        except (DcsError, OSError, ValueError) as exc:
            self.post_message(self.Exported([], f"figures not written: {exc}"))
            return
        self.post_message(self.Exported(review.figures))

    @work(thread=True, group="export")
    def _export_live(self, folder: Path, time: float, plan: Any, spec: Any) -> None:
        from dcs_gcs.errors import make_directory
        from dcs_gcs.viz.axes import Units
        from dcs_gcs.viz.reconstruction import error_figure, reconstruction_figure

        data, s = self.app.flow_data, self.samples
        paths = [folder / "reconstruction.png", folder / "error.png"]
        units = Units.of(spec.geo)
        try:
            make_directory(folder)
            track = (s.t, s.x, s.y)
            reconstruction_figure(
                data.snapshots,
                self.estimate,
                time,
                track,
                path=paths[0],
                report=self.report,
                plan=plan,
                units=units,
            )
            error_figure({"live samples": self.report}, path=paths[1], units=units)
        except (DcsError, OSError, ValueError) as exc:
            self.post_message(self.Exported([], f"figures not written: {exc}"))
            return
        self.post_message(self.Exported([str(p) for p in paths]))

    def on_reconstruct_view_exported(self, event: Exported) -> None:
        if event.error:
            self.app.say(event.error, severity="error")
        else:
            self.app.say("wrote " + ", ".join(event.paths))

    def action_step(self, direction: int) -> None:
        if self.report is None:
            self.app.say("no reconstruction yet: k for live samples, o for a log")
            return
        times = self.report.times
        step = (times[-1] - times[0]) / 40
        if self.app.flow_data is not None:
            step = self.app.flow_data.time_step
        self.time = float(np.clip(self.time + direction * step, times[0], times[-1]))
        self.draw()

    # ------------------------------------------------------------------ drawing
    def draw(self) -> None:
        """The estimate's field at :attr:`time` and the error map, on the model's own grid."""
        if self.estimate is None:
            return
        model = self.estimate.model
        x, y, bounds = model.grid_x, model.grid_y, model.bounds_
        u, v = self.estimate.grids(self.time)
        u, v = u[0], v[0]
        data = self.app.flow_data
        vmax = data.speed_max if data is not None else None
        spec = self.app.current_spec()
        scale = spec.geo.length_scale
        fmap = self.query_one("#recon-map", FieldMap)
        fmap.set_field(
            x,
            y,
            np.hypot(u, v),
            u,
            v,
            label="|u|",
            vmin=0.0,
            vmax=vmax,
            bounds=bounds,
            length_scale=scale,
        )
        fmap.set_caption(f"t = {self.time:.2f}")
        emap = self.query_one("#recon-error", FieldMap)
        emap.set_field(
            x, y, self.report.error_map, label="err", vmin=0.0, bounds=bounds, length_scale=scale
        )
        emap.set_caption("RMS")
        markers, _ = plan_overlays(spec, self.app.current_plan())
        pts = np.column_stack([self.samples.x, self.samples.y]) if len(self.samples) else None
        paths = [Polyline(pts, "·", SAMPLE_STYLE)] if pts is not None else []
        fmap.set_overlays(markers, paths)
