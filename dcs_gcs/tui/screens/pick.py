"""A modal file picker: a path input (focused: type a path and press enter) above a
directory tree filtered by suffix (tab to it; enter opens a file or a folder)."""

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
    """Pick a file with one of ``suffixes`` under ``root``; dismisses with the path or None.

    The path input has the focus, so that typing a path works at once; a relative path is
    taken from ``root``, and a folder's path shows that folder in the tree. The tree shows
    no root node (enter there folded the whole tree away).
    """

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, root: Path, suffixes: tuple[str, ...], title: str = "Open") -> None:
        super().__init__()
        self.root = Path(root)
        self.suffixes = suffixes
        self.title_text = title

    def compose(self) -> ComposeResult:
        with Vertical(id="picker"):
            yield Label(f"{self.title_text} ({', '.join(self.suffixes)})", classes="heading")
            yield Input(
                placeholder="type a path and press enter",
                id="picker-path",
                compact=True,
                select_on_focus=False,
            )
            tree = _FilteredTree(self.root, self.suffixes, id="picker-tree")
            tree.show_root = False
            yield tree
            yield Label(
                "type a path + enter, or tab to the tree: arrows, enter opens  ·  esc cancels",
                classes="hint",
            )

    def on_mount(self) -> None:
        self.query_one("#picker-path", Input).focus()

    def on_directory_tree_file_selected(self, event: DirectoryTree.FileSelected) -> None:
        self.dismiss(Path(event.path))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        text = event.value.strip()
        if not text:
            return
        path = Path(text).expanduser()
        path = path if path.is_absolute() else self.root / path
        if path.is_dir():  # browse there
            self.query_one("#picker-tree", DirectoryTree).path = path
            event.input.value = ""
            return
        self.dismiss(path)

    def action_cancel(self) -> None:
        self.dismiss(None)
