"""The Flow view: load a flow, look at it over time, see its POD energy spectrum."""

from __future__ import annotations

import threading
from typing import ClassVar

import numpy as np
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import Input, Label, Sparkline, Static

from dcs_gcs.tui.widgets.field_map import FieldMap

#: Smallest energy fraction a spectrum bar shows; below it the SVD resolves nothing.
SPECTRUM_FLOOR = 1e-12
#: POD modes shown in the spectrum (the CLI's `modes` command reports the same energies).
SPECTRUM_MODES = 10


class FlowData:
    """A loaded flow with its snapshots and reference POD (what the other views draw and plan
    on); :meth:`reference` completes the analysis reference of the flow."""

    def __init__(self, source: str, flow, snapshots, pod):
        self.source = source
        self.flow = flow
        self.snapshots = snapshots
        self.pod = pod
        t = snapshots.t
        self.t_min, self.t_max = float(t[0]), float(t[-1])
        speed = np.hypot(snapshots.u, snapshots.v)
        self.speed_max = float(np.nanmax(speed)) if np.isfinite(speed).any() else 1.0
        self._model = None
        self._lock = threading.Lock()

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Grid axes and velocity ``u``, ``v`` (ny, nx) at time ``t`` (NaN off the valid cells)."""
        s = self.snapshots
        u, v = self.flow.velocity(s.x[None, :], s.y[:, None], t)
        shape = (s.y.size, s.x.size)
        u = np.broadcast_to(u, shape).astype(float)
        v = np.broadcast_to(v, shape).astype(float)
        u[~s.valid] = np.nan
        v[~s.valid] = np.nan
        return s.x, s.y, u, v

    def reference(self, noise: float = 0.0):
        """The :class:`~dcs_gcs.analysis.Reference` of this flow with spec noise ``noise``
        (its temporal model fitted on first use and kept)."""
        from dcs_gcs.analysis import Reference, noise_sigma, temporal_model

        with self._lock:
            if self._model is None:
                self._model = temporal_model(self.pod, self.snapshots, self.flow)
        sigma, _ = noise_sigma(self._model, noise)
        return Reference(self.flow, self.snapshots, self.pod, self._model, sigma)

    @property
    def time_step(self) -> float:
        """Step of the time keys: a twentieth of the period, or a fortieth of the span."""
        period = self.flow.period
        return period / 20 if period else (self.t_max - self.t_min) / 40


def load_flow_data(source: str, params: dict[str, float] | None = None) -> FlowData:
    """Load, sample and decompose a flow (``params``: the spec's flow parameters, the double
    gyre's or a file's options (:meth:`dcs_gcs.spec.FlowSpec.load_params`); runs in a worker
    thread).

    The last few results are kept, keyed by :func:`dcs_gcs.analysis.reference_key` (the
    source, the parameters and, for files, their size and modification time), so loading
    the same flow again is instant, and a log's review shares the Flow view's reference.
    """
    from dcs_gcs.analysis import fit_pod, reference_key
    from dcs_gcs.flow import load_flow, sample

    params = params or {}
    key = reference_key(source, params)
    with _CACHE_LOCK:
        if key in _CACHE:
            return _CACHE[key]
    flow = load_flow(source, **params)
    snapshots = sample(flow)
    data = FlowData(source, flow, snapshots, fit_pod(snapshots))
    with _CACHE_LOCK:
        _CACHE[key] = data
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
    return data


_CACHE: dict[tuple, FlowData] = {}
_CACHE_SIZE = 3
_CACHE_LOCK = threading.Lock()


def draw_flow(view_map: FieldMap, data: FlowData, t: float, length_scale: float) -> None:
    """Speed as colour and flow arrows at time ``t`` on ``view_map`` (``length_scale``
    metres per domain unit, for the axes)."""
    x, y, u, v = data.at(t)
    view_map.set_field(
        x,
        y,
        np.hypot(u, v),
        u,
        v,
        label="|u|",
        vmin=0.0,
        vmax=data.speed_max,
        bounds=data.flow.bounds,
        length_scale=length_scale,
    )


class FlowView(Vertical):
    """Flow source, the field at a chosen time, and the POD energy spectrum."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("d", "load('double-gyre')", "Double gyre", tooltip="Load the built-in double gyre"),
        Binding("o", "open", "Open", tooltip="Open a .npz / .nc flow file"),
        Binding("left_square_bracket", "step(-1)", "t-", tooltip="Earlier time"),
        Binding("right_square_bracket", "step(1)", "t+", tooltip="Later time"),
    ]

    class Loaded(Message):
        """A flow finished loading."""

        def __init__(self, data: FlowData) -> None:
            super().__init__()
            self.data = data

    class Failed(Message):
        """A flow could not be loaded."""

        def __init__(self, source: str, error: str) -> None:
            super().__init__()
            self.source = source
            self.error = error

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.data: FlowData | None = None
        self.time = 0.0

    def compose(self) -> ComposeResult:
        with Horizontal():
            yield FieldMap(id="flow-map")
            with Vertical(id="flow-side", classes="side"):
                yield Label("Flow source", classes="heading")
                yield Input(
                    placeholder="double-gyre or a .npz / .nc path",
                    id="flow-path",
                    compact=True,
                    select_on_focus=False,
                )
                yield Static("no flow", id="flow-info")
                yield Label("POD energy per mode (log)", classes="heading")
                yield Sparkline([], id="flow-spectrum")
                yield Static("", id="flow-energy")

    def focus_default(self) -> None:
        self.query_one("#flow-map").focus()

    # ------------------------------------------------------------------ actions
    def action_load(self, source: str) -> None:
        self.load(source)

    def action_open(self) -> None:
        from dcs_gcs.tui.screens.pick import FilePicker

        self.app.push_screen(
            FilePicker(self.app.workdir, (".npz", ".nc"), title="Open a flow file"),
            lambda path: self.load(str(path)) if path else None,
        )

    def action_step(self, direction: int) -> None:
        if self.data is None:
            self.app.say("no flow loaded: press d for the double gyre or o to open a file")
            return
        t = self.time + direction * self.data.time_step
        self.show_time(min(max(t, self.data.t_min), self.data.t_max))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id == "flow-path" and event.value.strip():
            self.load(event.value.strip())

    # ------------------------------------------------------------------ loading
    def load(self, source: str) -> None:
        self.query_one("#flow-path", Input).value = source
        self.query_one("#flow-info", Static).update(f"loading {source} ...")
        self.app.say(f"loading flow {source}")
        self._load_worker(source)

    @work(thread=True, exclusive=True, group="flow")
    def _load_worker(self, source: str) -> None:
        from dcs_gcs.errors import DcsError

        try:
            from dcs_gcs.flow import BUILTIN_FLOWS

            options = {} if source in BUILTIN_FLOWS else self.app.flow_options()
            data = load_flow_data(source, options)
        except DcsError as exc:
            self.post_message(self.Failed(source, str(exc)))
            return
        except Exception as exc:  # any unreadable input stays in the UI
            self.post_message(self.Failed(source, f"{source}: {type(exc).__name__}: {exc}"))
            return
        self.post_message(self.Loaded(data))

    def on_flow_view_failed(self, event: Failed) -> None:
        keep = f"(keeping {self.data.source})" if self.data else "(no flow loaded)"
        self.query_one("#flow-info", Static).update(f"[red]load failed[/] {keep}")
        self.app.say(event.error, severity="error")

    def on_flow_view_loaded(self, event: Loaded) -> None:
        self.data = data = event.data
        pod, snaps = data.pod, data.snapshots
        per_mode = np.diff(np.concatenate([[0.0], pod.energy_[:SPECTRUM_MODES]]))
        # Energies below SPECTRUM_FLOOR are rounding (differences of the cumulative energy
        # in double precision): drawn as empty, so that rounding does not shade the bars.
        logs = np.log10(np.clip(per_mode, SPECTRUM_FLOOR, None) / SPECTRUM_FLOOR)
        self.query_one("#flow-spectrum", Sparkline).data = list(logs)
        lines = [f"{k + 1:>2}: {100 * e:.4f} %" for k, e in enumerate(pod.energy_[:4])]
        lines.append(f"99 %: {pod.modes_for(0.99)} modes")
        self.query_one("#flow-energy", Static).update("\n".join(lines))
        b = data.flow.bounds
        self.query_one("#flow-info", Static).update(
            f"{snaps.n_locations} locations\n{snaps.n_snapshots} snapshots\n"
            f"x {b.xmin:g}..{b.xmax:g}  y {b.ymin:g}..{b.ymax:g}\n"
            f"t {data.t_min:g}..{data.t_max:g}"
        )
        self.app.say(
            f"flow loaded: {data.flow.source}: {snaps.n_locations} locations, "
            f"{snaps.n_snapshots} snapshots; 99 % energy in {pod.modes_for(0.99)} modes"
        )
        self.show_time(data.t_min)

    def show_time(self, t: float) -> None:
        self.time = t
        fmap = self.query_one("#flow-map", FieldMap)
        draw_flow(fmap, self.data, t, self.app.current_spec(self.data.flow).geo.length_scale)
        fmap.set_caption(f"t = {t:.2f}")
