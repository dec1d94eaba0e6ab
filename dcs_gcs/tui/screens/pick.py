"""A modal file picker: a directory tree filtered by suffix, and a path input."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import DirectoryTree, Input, Label


class _FilteredTree(DirectoryTree):
    def __init__(self, path: Path, suffixes: tuple[str, ...], **kwargs) -> None:
        super().__init__(path, **kwargs)
        self.suffixes = suffixes

    def filter_paths(self, paths: Iterable[Path]) -> Iterable[Path]:
        return [
            p
            for p in paths
            if not p.name.startswith(".") and (p.is_dir() or p.suffix.lower() in self.suffixes)
        ]


class FilePicker(ModalScreen[Path | None]):
    """Pick a file with one of ``suffixes`` under ``root``; dismisses with the path or None."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, root: Path, suffixes: tuple[str, ...], title: str = "Open") -> None:
        super().__init__()
        self.root = Path(root)
        self.suffixes = suffixes
        self.title_text = title

    def compose(self) -> ComposeResult:
        with Vertical(id="picker"):
            yield Label(f"{self.title_text} ({', '.join(self.suffixes)})", classes="heading")
            yield Input(placeholder="path (enter to open)", id="picker-path", compact=True)
            yield _FilteredTree(self.root, self.suffixes, id="picker-tree")
            yield Label("enter: open  escape: cancel", classes="hint")

    def on_mount(self) -> None:
        self.query_one("#picker-tree").focus()

    def on_directory_tree_file_selected(self, event: DirectoryTree.FileSelected) -> None:
        self.dismiss(Path(event.path))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        text = event.value.strip()
        if text:
            path = Path(text).expanduser()
            self.dismiss(path if path.is_absolute() else self.root / path)

    def action_cancel(self) -> None:
        self.dismiss(None)
