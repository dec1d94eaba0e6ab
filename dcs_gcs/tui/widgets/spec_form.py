"""A form over every key of a :class:`~dcs_gcs.spec.MissionSpec`, validated by the spec itself.

Each field's text is read as a TOML value (``5``, ``0.7``, ``[0.1, 0.1]``; a bare
``0.1, 0.1`` is taken as a list), so the form accepts exactly what a spec file accepts and
:meth:`MissionSpec.from_dict` reports the errors, which the form shows next to the field
that caused them. Tabbing into a field puts the cursor at its end without selecting its
text (a key typed next edits the value, it does not replace it); the focused field's
label and box are highlighted.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from dataclasses import dataclass
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.message import Message
from textual.widgets import Input, Label, Select, Static

from dcs_gcs.errors import SpecError
from dcs_gcs.flow.options import AXES, DEPTH_METHODS, LOADS, STAGGERS
from dcs_gcs.spec import AUTOPILOTS, METHODS, ORDERINGS, SPEED_LIMITS, VEHICLES, MissionSpec


@dataclass(frozen=True)
class Field:
    section: str  # "" for top-level keys
    key: str
    label: str
    choices: tuple[str, ...] = ()
    text: bool = False  # a plain string, not parsed as TOML

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}" if self.section else self.key

    @property
    def widget_id(self) -> str:
        return "spec-" + self.name.replace(".", "-")


_ALL_FIELDS: tuple[Field, ...] = (
    Field("", "name", "name", text=True),
    Field("flow", "source", "flow", text=True),
    Field("planner", "m", "m"),
    Field("planner", "method", "method", METHODS),
    Field("planner", "c1", "c1 sets"),
    Field("planner", "c2", "c2 orders"),
    Field("planner", "ordering", "ordering", ORDERINGS),
    Field("planner", "candidates", "search n"),
    Field("planner", "modes", "modes"),
    Field("planner", "noise", "noise"),
    Field("planner", "seed", "seed"),
    Field("planner", "keep_out", "keep-out"),
    Field("planner", "max_seconds_per_order", "cap s/ord"),
    Field("planner", "max_iterations", "cap iter"),
    Field("planner", "keep_out_margin", "margin m"),
    Field("trajectory", "start", "start"),
    Field("trajectory", "goal", "goal"),
    Field("trajectory", "v_max", "v_max"),
    Field("trajectory", "a_max", "a_max"),
    Field("trajectory", "rest_at_ends", "rest ends"),
    Field("trajectory", "weights", "a1,a2,a3"),
    Field("trajectory", "t0", "t0"),
    Field("trajectory", "speed_limit", "limit", SPEED_LIMITS),
    Field("trajectory", "nodes", "nodes"),
    Field("geo", "lat", "lat"),
    Field("geo", "lon", "lon"),
    Field("geo", "alt", "alt"),
    Field("geo", "length_scale", "m/unit"),
    Field("geo", "time_scale", "s/unit"),
    Field("mission", "altitude", "altitude"),
    Field("mission", "acceptance_radius", "accept r"),
    Field("mission", "hold_time", "hold s"),
    Field("mission", "spacing", "spacing"),
    Field("mission", "autopilot", "autopilot", AUTOPILOTS),
    Field("mission", "vehicle", "vehicle", VEHICLES),
    Field("mission", "confirm", "confirm"),
    Field("mission", "fence", "fence"),
    Field("mission", "fence_margin", "fence m"),
    Field("mission", "fence_vertices", "fence vtx"),
    Field("mission", "start_tolerance", "start tol s"),
    Field("flow", "A", "gyre A"),
    Field("flow", "epsilon", "gyre eps"),
    Field("flow", "omega", "gyre omega"),
    Field("flow", "depth", "depth m"),
    Field("flow", "depth_method", "depth by", DEPTH_METHODS),
    Field("flow", "time", "time window"),
    Field("flow", "bbox", "lon/lat box"),
    Field("flow", "velocity", "u, v names"),
    Field("flow", "velocity_axes", "u, v along", AXES),
    Field("flow", "stagger", "C grid", STAGGERS),
    Field("flow", "length_units", "x/y units", text=True),
    Field("flow", "time_units", "t units", text=True),
    Field("flow", "velocity_units", "u/v units", text=True),
    Field("flow", "resolution", "regrid m"),
    Field("flow", "load", "load", LOADS),
    Field("geo", "crs", "projection", text=True),
)


def _spec_keys() -> set[str]:
    spec = MissionSpec()
    keys = {"name"}
    for section in ("flow", "planner", "trajectory", "geo", "mission"):
        keys |= {f"{section}.{f.name}" for f in dataclasses.fields(getattr(spec, section))}
    return keys


#: The fields of the keys the spec has (in form order).
FIELDS: tuple[Field, ...] = tuple(f for f in _ALL_FIELDS if f.name in _spec_keys())
_BY_ID = {f.widget_id: f for f in FIELDS}


def parse_value(text: str) -> Any:
    """A field's text as a TOML value; empty is None (key omitted); unparsable stays a string."""
    text = text.strip()
    if not text:
        return None
    candidates = [text] if text.startswith("[") or "," not in text else [f"[{text}]", text]
    for candidate in candidates:
        try:
            return tomllib.loads(f"v = {candidate}")["v"]
        except tomllib.TOMLDecodeError:
            continue
    return text


def format_value(value: Any, top: bool = True) -> str:
    """A spec value as the text a field shows (the inverse of :func:`parse_value`)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        inner = ", ".join(format_value(v, top=False) for v in value)
        flat = not any(isinstance(v, list) for v in value)
        return inner if top and flat else f"[{inner}]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def field_of_error(message: str) -> Field | None:
    """The form field a :class:`SpecError` message names (e.g. ``planner.m``), if any."""
    for f in sorted(FIELDS, key=lambda f: -len(f.name)):
        if f.section and re.search(rf"\b{re.escape(f.name)}\b", message):
            return f
    return None


class SpecForm(VerticalScroll):
    """Edit a mission spec; :attr:`spec` is the last valid one, :attr:`error` the current error."""

    class Changed(Message):
        """The form's content changed; ``spec`` is None when it does not validate."""

        def __init__(self, form: SpecForm, spec: MissionSpec | None, error: str) -> None:
            super().__init__()
            self.form = form
            self.spec = spec
            self.error = error

    def __init__(self, spec: MissionSpec | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.spec: MissionSpec = spec or MissionSpec()
        self.error = ""

    def compose(self) -> ComposeResult:
        yield Static("", id="spec-error")
        section = None
        values = self.spec.to_dict()
        for f in FIELDS:
            if f.section != section and f.section:
                section = f.section
                yield Label(Text(f"[{section}]"), classes="heading")
            value = values.get(f.section, {}).get(f.key) if f.section else values.get(f.key)
            with Horizontal(classes="field"):
                yield Label(f.label, classes="field-label")
                if f.choices:
                    yield Select(
                        [(c, c) for c in f.choices],
                        value=value,
                        allow_blank=False,
                        id=f.widget_id,
                        compact=True,
                    )
                else:
                    yield Input(
                        format_value(value),
                        placeholder="auto",
                        id=f.widget_id,
                        compact=True,
                        select_on_focus=False,  # tabbing in must not let a key replace it
                    )

    # ------------------------------------------------------------------ data
    def data(self) -> dict[str, Any]:
        """The form as a spec table (what a TOML file would hold)."""
        out: dict[str, Any] = {}
        for f in FIELDS:
            widget = self.query_one(f"#{f.widget_id}")
            if isinstance(widget, Select):
                value = widget.value
            else:
                value = widget.value.strip() if f.text else parse_value(widget.value)
                if f.text and not value:
                    value = None
            if value is None:
                continue
            if f.section:
                out.setdefault(f.section, {})[f.key] = value
            else:
                out[f.key] = value
        return out

    def validate_form(self) -> MissionSpec | None:
        """Validate the fields through MissionSpec; mark the bad field; return the spec or None."""
        for widget in self.query(".field > Input, .field > Select"):
            widget.remove_class("invalid")
        try:
            spec = MissionSpec.from_dict(self.data(), where="spec")
        except SpecError as exc:
            self.error = str(exc).removeprefix("spec: ")
            bad = field_of_error(self.error)
            if bad is not None:
                self.query_one(f"#{bad.widget_id}").add_class("invalid")
            self.query_one("#spec-error", Static).update(f"[b red]{self.error}[/]")
            self.query_one("#spec-error").display = True
            return None
        self.error = ""
        self.spec = spec
        self.query_one("#spec-error").display = False
        return spec

    def fill(self, spec: MissionSpec) -> None:
        """Show ``spec`` in the fields."""
        values = spec.to_dict()
        for f in FIELDS:
            value = values.get(f.section, {}).get(f.key) if f.section else values.get(f.key)
            widget = self.query_one(f"#{f.widget_id}")
            if isinstance(widget, Select):
                widget.value = value
            else:
                widget.value = format_value(value)
        self.validate_form()

    def set_value(self, name: str, text: str) -> None:
        """Set field ``name`` (``section.key``) to ``text``."""
        widget = self.query_one("#spec-" + name.replace(".", "-"))
        widget.value = text

    def field_widget(self, name: str):
        return self.query_one("#spec-" + name.replace(".", "-"))

    def on_mount(self) -> None:
        self.query_one("#spec-error").display = False

    def on_input_changed(self, event: Input.Changed) -> None:
        self._changed(event)

    def on_select_changed(self, event: Select.Changed) -> None:
        self._changed(event)

    def _changed(self, event) -> None:
        if event.control.id not in _BY_ID:
            return
        event.stop()
        spec = self.validate_form()
        self.post_message(self.Changed(self, spec, self.error))
