"""A modal question before anything that arms, moves or abandons a vehicle.

It states what is about to happen and its consequence, lists warnings, and answers True
only for the confirm button or ``y``; ``n``, escape and the cancel button (focused first,
so that a stray enter cancels) answer False.
"""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Label, Static


class ConfirmScreen(ModalScreen[bool]):
    """Ask ``question`` (a title), explain ``consequence``, list ``warnings``.

    ``yes`` labels the confirm button (e.g. ``Arm and start``).
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y", "answer(True)", "Yes", show=False),
        Binding("n,escape", "answer(False)", "No", show=False),
    ]

    def __init__(
        self, question: str, consequence: str, warnings: list[str] | None = None, yes: str = "Yes"
    ) -> None:
        super().__init__()
        self.question = question
        self.consequence = consequence
        self.warnings = list(warnings or [])
        self.yes = yes

    def compose(self) -> ComposeResult:
        with Vertical(id="confirm"):
            yield Label(self.question, classes="heading", id="confirm-question")
            yield Static(self.consequence, id="confirm-text", markup=False)
            for warning in self.warnings:
                yield Static(Text(f"! {warning}", style="bold yellow"), classes="confirm-warning")
            with Horizontal(id="confirm-buttons"):
                yield Button(f"{self.yes} (y)", variant="error", id="confirm-yes", compact=True)
                yield Button("Cancel (n / Esc)", id="confirm-no", compact=True)

    def on_mount(self) -> None:
        self.query_one("#confirm-no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id == "confirm-yes")

    def action_answer(self, answer: bool) -> None:
        self.dismiss(answer)
