"""Errors an operator sees: one line naming what is wrong and where, and an exit code."""

from __future__ import annotations

from pathlib import Path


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


def make_directory(path: str | Path) -> Path:
    """Create the output directory ``path`` (and its parents) if needed, or raise
    :class:`DcsError` naming it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DcsError(f"{path}: cannot create the output directory ({exc.strerror})") from None
    return path
