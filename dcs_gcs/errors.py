"""Errors an operator sees: one line naming what is wrong and where, and an exit code."""

from __future__ import annotations

import contextlib
import reprlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_SHOWN = reprlib.Repr()
_SHOWN.maxlevel, _SHOWN.maxstring, _SHOWN.maxlong, _SHOWN.maxother = 2, 60, 40, 60
_SHOWN.maxtuple = _SHOWN.maxlist = _SHOWN.maxdict = _SHOWN.maxset = 4


class DcsError(Exception):
    """Base of every error the CLI reports as one line (never a traceback)."""

    exit_code = 2


class FlowDataError(DcsError):
    """Flow data that cannot be used: a malformed file, bad shapes, NaN/inf values."""


class SpecError(DcsError):
    """A mission spec or plan file that is malformed or inconsistent."""


class InfeasibleError(DcsError):
    """A planning request that cannot be met (e.g. an unreachable waypoint)."""

    exit_code = 4


class LinkError(DcsError):
    """A vehicle link failure: no heartbeat, a protocol error, a timeout."""

    exit_code = 3


class Cancelled(DcsError):
    """Raised by a progress callback to abort long work (the TUI's cancel key)."""

    exit_code = 130


def shown(value: Any) -> str:
    """``repr(value)`` for an error message, cut short: at most a few items of a list and two
    levels of nesting (a hostile value of any size or depth shows in one short line)."""
    if isinstance(value, int) and value.bit_length() > 128:
        return f"an integer of about {round(value.bit_length() * 0.30103)} digits"
    try:
        return _SHOWN.repr(value)
    except Exception:  # a value whose own repr fails shows as its type
        return f"a {type(value).__name__}"


def make_directory(path: str | Path) -> Path:
    """Create the output directory ``path`` (and its parents) if needed, or raise
    :class:`DcsError` naming it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DcsError(f"{path}: cannot create the output directory ({exc.strerror})") from None
    return path


@contextlib.contextmanager
def output_directory(path: str | Path) -> Iterator[Path]:
    """:func:`make_directory` for the block's output: should the block fail (an error, an
    interrupt), the directories it created are removed again if they are still empty, so
    that a failed command leaves no empty folder behind (one it wrote into is kept)."""
    path = Path(path)
    created = [p for p in (path, *path.parents) if not p.exists()]  # the deepest first
    out = make_directory(path)
    try:
        yield out
    except BaseException:
        for folder in created:
            try:
                folder.rmdir()  # only an empty one
            except OSError:
                break
        raise
