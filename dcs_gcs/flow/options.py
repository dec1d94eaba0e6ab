"""What a flow file's loader may be told: the spec's ``[flow]`` keys for files, with their
checks (no heavy imports here: the spec and the CLI read these without loading xarray)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

DEPTH_METHODS = ("nearest", "interpolate")
AXES = ("auto", "east-north", "grid")
STAGGERS = ("auto", "none", "c")
LOADS = ("auto", "eager", "lazy")


@dataclass(frozen=True)
class LoadOptions:
    """What the spec's ``[flow]`` table tells the loader (defaults: the file decides).

    ``*_units`` replace a file's missing or wrong units; ``velocity`` names the two
    velocity variables; ``velocity_axes`` says whether they are east/north or along the
    grid; ``stagger = "c"`` forces C-grid averaging, ``"none"`` forbids it; ``depth``
    metres below the surface with ``depth_method`` ``nearest`` or ``interpolate``; ``time``
    a UTC window ``[start, end]`` (ISO 8601, inclusive); ``bbox`` ``[lon0, lon1, lat0,
    lat1]``; ``resolution`` metres of the grid a non-projected file is interpolated to (0:
    the data's own); ``load`` ``auto``, ``eager`` or ``lazy``.
    """

    length_units: str = ""
    time_units: str = ""
    velocity_units: str = ""
    velocity: tuple[str, ...] = ()
    velocity_axes: str = "auto"
    stagger: str = "auto"
    depth: float | None = None
    depth_method: str = "nearest"
    time: tuple[str, ...] = ()
    bbox: tuple[float, ...] = ()
    resolution: float = 0.0
    load: str = "auto"

    def problems(self) -> list[tuple[str, str, Any]]:
        """``(key, what it must be, value)`` for every option that breaks its check."""
        out = []
        for key, (what, ok) in CHECKS.items():
            value = getattr(self, key)
            if not ok(value):
                out.append((key, what, list(value) if isinstance(value, tuple) else value))
        return out


def _window(v) -> bool:
    if not v:
        return True
    try:
        return len(v) == 2 and parse_utc(v[0]) <= parse_utc(v[1])
    except (ValueError, TypeError):
        return False


def _box(b) -> bool:
    return not b or (len(b) == 4 and bool(np.all(np.isfinite(b))) and -90 <= b[2] < b[3] <= 90)


def _metres(v) -> bool:
    return v is None or bool(np.isfinite(v) and v >= 0)


#: Each checked option: (what it must be, the check); the spec's [flow] rules are these.
CHECKS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "velocity": ("two variable names [east, north]", lambda v: len(v) in (0, 2)),
    "velocity_axes": (f"one of {AXES}", lambda v: v in AXES),
    "stagger": (f"one of {STAGGERS}", lambda v: v in STAGGERS),
    "depth": ("metres below the surface, >= 0", _metres),
    "depth_method": (f"one of {DEPTH_METHODS}", lambda v: v in DEPTH_METHODS),
    "time": ('["START", "END"], ISO 8601 UTC, START <= END', _window),
    "bbox": ("[lon0, lon1, lat0, lat1] with lat0 < lat1", _box),
    "resolution": ("metres >= 0 (0: the data's own)", _metres),
    "load": (f"one of {LOADS}", lambda v: v in LOADS),
}


def parse_utc(text: str) -> np.datetime64:
    """An ISO 8601 time as a naive UTC datetime64 (a time zone, if given, is converted)."""
    import pandas as pd

    stamp = pd.Timestamp(str(text))
    if stamp.tzinfo is not None:
        stamp = stamp.tz_convert("UTC").tz_localize(None)
    return np.datetime64(stamp.to_datetime64(), "ns")
