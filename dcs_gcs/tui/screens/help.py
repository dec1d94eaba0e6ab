"""The help screen: every key of the app, by view, read from the bindings themselves."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Label, Static

#: Key names shown the way an operator types them.
_KEY_NAMES = {
    "left_square_bracket": "[",
    "right_square_bracket": "]",
    "question_mark": "?",
    "escape": "Esc",
}


def key_label(keys: str) -> str:
    """``"ctrl+q,f1"`` -> ``"ctrl+q / f1"`` with symbols for named keys."""
    return " / ".join(_KEY_NAMES.get(k.strip(), k.strip()) for k in keys.split(","))


def binding_rows(groups: list[tuple[str, list[Binding]]]) -> list[tuple[str, str, str]]:
    """(group, keys, description) for every described binding."""
    rows = []
    for group, bindings in groups:
        for b in bindings:
            if isinstance(b, Binding) and b.description:
                rows.append((group, key_label(b.key), b.tooltip or b.description))
    return rows


class HelpScreen(ModalScreen[None]):
    """A scrollable list of every key (focused: the arrow keys, page up/down, home and end
    scroll it); any of escape, q, F1 or ? closes it."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,q,f1,question_mark", "close", "Close")]

    def __init__(self, groups: list[tuple[str, list[Binding]]]) -> None:
        super().__init__()
        self.rows = binding_rows(groups)

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help"):
            yield Label("dcs-gcs keys", classes="heading")
            yield Label("↑ ↓ PgUp PgDn scroll  ·  Esc closes", classes="hint", id="help-hint")
            group = None
            lines: list[Text] = []
            for g, keys, text in self.rows:
                if g != group:
                    if lines:
                        yield Static(Text("\n").join(lines), classes="help-group")
                        lines = []
                    yield Label(g, classes="heading")
                    group = g
                lines.append(Text.assemble((f"{keys:<14}", "bold"), "  ", text))
            if lines:
                yield Static(Text("\n").join(lines), classes="help-group")

    def on_mount(self) -> None:
        self.query_one("#help", VerticalScroll).focus()

    def action_close(self) -> None:
        self.dismiss(None)
