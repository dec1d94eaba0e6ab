"""The Sweep view: the paper's performance evaluation (Fig. 7) on the Plan form's spec.

:func:`dcs_gcs.sweep.run_sweep` runs in a worker with the counts, sets, shuffles and worker
processes of the form here (more than one worker: a local dask cluster, so that the UI's
process stays free; one: in the UI's process, which then answers more slowly). Progress
comes per finished waypoint set; a cancel takes effect when the next set finishes. The
result is the per-``m`` table of E, F and D (mean and 1-sigma over the distinct
trajectories), their curves, and ``sweep.csv``, ``sweep.json`` and ``sweep.png`` written
into ``sweep/`` of the Plan view's export folder (a cut-short sweep resumes from there).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any, ClassVar

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import DataTable, Input, Label, ProgressBar, Sparkline, Static

from dcs_gcs.errors import Cancelled, DcsError
from dcs_gcs.tui.progress import PostedProgress

#: (field id, label, default) of the sweep's settings.
SETTINGS = (
    ("sweep-m-min", "m from", "1"),
    ("sweep-m-max", "m to", "5"),
    ("sweep-sets", "sets", "3"),
    ("sweep-shuffles", "shuffles", "3"),
    ("sweep-jobs", "workers", str(min(2, os.cpu_count() or 1))),
)


def _cell(row: dict[str, Any], key: str) -> str:
    mean, std = row[f"{key}_mean"], row[f"{key}_std"]
    return "-" if mean is None else f"{mean:.4g} ± {std:.2g}"


class SweepView(Vertical):
    """Sweep settings, progress, the Fig. 7 table and curves."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("s", "sweep", "Sweep", tooltip="Run the E/F/D-against-m sweep (Fig. 7)"),
        Binding("x", "cancel", "Cancel", tooltip="Cancel the sweep (after the running set)"),
    ]

    class Progress(Message):
        def __init__(self, done: float, total: int, label: str) -> None:
            super().__init__()
            self.done, self.total, self.label = done, total, label

    class Finished(Message):
        """The sweep ended: ``result`` and the ``files`` written, else ``error``."""

        def __init__(self, result: Any, files: dict | None = None, error: str = "") -> None:
            super().__init__()
            self.result, self.files, self.error = result, files or {}, error

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.result = None
        self.running = False
        self._cancel = threading.Event()

    def compose(self) -> ComposeResult:
        with Horizontal():
            with Vertical(id="sweep-side", classes="side"):
                yield Label("Sweep (Fig. 7)", classes="heading")
                for wid, label, default in SETTINGS:
                    with Horizontal(classes="field"):
                        yield Label(label, classes="field-label")
                        yield Input(default, id=wid, compact=True, select_on_focus=False)
                yield Static(
                    "on the Plan form's spec; s runs, x cancels; results in the export "
                    "folder's sweep/",
                    classes="hint",
                    id="sweep-hint",
                )
            with Vertical(id="sweep-main"):
                with Horizontal(id="sweep-status-row"):
                    yield ProgressBar(total=1, id="sweep-progress", show_eta=False)
                    yield Label("no sweep", id="sweep-status")
                yield DataTable(id="sweep-table", cursor_type="row", zebra_stripes=True)
                for key, title in (
                    ("E", "E  expected error"),
                    ("F", "F  energy"),
                    ("D", "D  duration"),
                ):
                    yield Label(title, classes="sweep-curve-label")
                    yield Sparkline([], id=f"sweep-{key}", classes="sweep-curve")

    def on_mount(self) -> None:
        self.query_one(DataTable).add_columns("m", "n", "failed", "E", "F", "D")

    def focus_default(self) -> None:
        self.query_one(DataTable).focus()

    def _settings(self) -> dict[str, int] | None:
        values = {}
        for wid, label, _ in SETTINGS:
            text = self.query_one(f"#{wid}", Input).value.strip()
            try:
                values[wid] = int(text)
                if values[wid] < 1:
                    raise ValueError
            except ValueError:
                self.app.say(f"sweep: {label} must be an integer >= 1, got {text!r}", "error")
                return None
        if values["sweep-m-min"] > values["sweep-m-max"]:
            self.app.say("sweep: need m from <= m to", severity="error")
            return None
        return values

    def action_sweep(self) -> None:
        if self.running:
            self.app.say("a sweep is running (x cancels it)", severity="warning")
            return
        values = self._settings()
        if values is None:
            return
        plan_view = self.app.query_one("#plan-view")
        spec = plan_view.form.validate_form()
        if spec is None:
            self.app.say(f"cannot sweep: {plan_view.form.error}", severity="error")
            return
        out = plan_view.out_dir() / "sweep"
        counts = range(values["sweep-m-min"], values["sweep-m-max"] + 1)
        self.running = True
        self._cancel.clear()
        self.query_one("#sweep-progress", ProgressBar).update(total=100, progress=0)
        self.query_one("#sweep-status", Label).update("starting ...")
        self.app.say(
            f"sweep m = {counts.start}..{counts.stop - 1}, {values['sweep-sets']} sets x "
            f"{values['sweep-shuffles']} shuffles on {values['sweep-jobs']} worker(s), "
            f"method {spec.planner.method}, into {out}"
        )
        self._worker(spec, counts, values, out)

    def action_cancel(self) -> None:
        if not self.running:
            self.app.say("no sweep running")
            return
        self._cancel.set()
        self.query_one("#sweep-status", Label).update("cancelling after the running set ...")

    @work(thread=True, exclusive=True, group="sweep")
    def _worker(self, spec: Any, counts: range, values: dict[str, int], out: Path) -> None:
        from dcs_gcs.sweep import run_sweep

        posted = PostedProgress(self, self.Progress)

        def progress(done: float, total: int, label: str) -> None:
            if self._cancel.is_set():
                raise Cancelled("sweep cancelled by the operator; finished sets kept")
            posted(done, total, label)

        try:
            result = run_sweep(
                spec,
                counts,
                sets=values["sweep-sets"],
                shuffles=values["sweep-shuffles"],
                jobs=values["sweep-jobs"],
                progress=progress,
                directory=out,
            )
            files = result.save(out)
        except Cancelled as exc:
            self.post_message(self.Finished(None, error=str(exc)))
        except (DcsError, OSError) as exc:
            self.post_message(self.Finished(None, error=f"sweep failed: {exc}"))
        except Exception as exc:  # the cluster machinery itself: never take the UI down
            self.post_message(
                self.Finished(None, error=f"sweep failed: {type(exc).__name__}: {exc}")
            )
        else:
            self.post_message(self.Finished(result, files))

    def on_sweep_view_progress(self, event: Progress) -> None:
        self.query_one("#sweep-progress", ProgressBar).update(
            total=max(event.total, 1), progress=event.done
        )
        self.query_one("#sweep-status", Label).update(
            f"{event.done:g}/{event.total} sets: {event.label}"
        )

    def on_sweep_view_finished(self, event: Finished) -> None:
        self.running = False
        if event.result is None:
            self.query_one("#sweep-status", Label).update("stopped")
            self.app.say(event.error, severity="warning" if "cancelled" in event.error else "error")
            return
        self.show(event.result)
        self.app.say(
            f"sweep done in {event.result.seconds:.1f} s: wrote "
            + ", ".join(str(p) for p in event.files.values())
        )

    def show(self, result: Any) -> None:
        """The per-``m`` table and the E, F, D curves of a sweep result."""
        self.result = result
        table = self.query_one(DataTable)
        table.clear()
        for row in result.summary:
            table.add_row(
                str(row["m"]),
                str(row["n"]),
                str(row["failed"]),
                *(_cell(row, k) for k in "EFD"),
            )
        for key in "EFD":
            means = [row[f"{key}_mean"] for row in result.summary]
            self.query_one(f"#sweep-{key}", Sparkline).data = [m for m in means if m is not None]
        failed = sum(row["failed"] for row in result.summary)
        rows = len(result.rows)
        self.query_one("#sweep-status", Label).update(
            f"{rows} trajectories, {failed} failed, {result.seconds:.1f} s"
        )
        self.query_one("#sweep-progress", ProgressBar).update(total=1, progress=1)
