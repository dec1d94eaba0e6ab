"""Warnings about a reconstruction or its expected error, as data every front end can show.

A :class:`ModelWarning` has a stable ``code`` (for programs), a one-line ``message`` (for
people) and the figures behind it (``data``). The checks:

``short-record``     too few snapshots for the modes asked for or for any frequency estimate;
``few-cycles``       fewer than two cycles of the model's slowest frequency in the record;
``floor-dominates``  the model's own floor exceeds the noise part of the expected error;
``outside-record``   samples at times outside the reference record (the model extrapolates
                     there and nothing checks it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: A frequency needs this many cycles in the record to be told apart from a trend.
MIN_CYCLES = 2.0


@dataclass(frozen=True)
class ModelWarning:
    """One warning: ``code`` (see the module docstring), ``message``, supporting ``data``."""

    code: str
    message: str
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message, "data": dict(self.data)}

    def __str__(self) -> str:
        return f"warning: {self.message}"


def cycles_warning(frequencies: np.ndarray, record: tuple[float, float]) -> ModelWarning | None:
    """``few-cycles`` when the slowest of ``frequencies`` (angular) turns fewer than
    :data:`MIN_CYCLES` times in ``record``."""
    freqs = np.asarray(frequencies, dtype=float)
    freqs = freqs[freqs > 0]
    if freqs.size == 0:
        return None
    span = float(record[1] - record[0])
    slowest = float(freqs.min())
    cycles = slowest * span / (2 * np.pi)
    if cycles >= MIN_CYCLES:
        return None
    period = 2 * np.pi / slowest
    return ModelWarning(
        "few-cycles",
        f"the slowest frequency (period {period:.4g}) turns only {cycles:.2g} times in the "
        f"reference record ({span:.4g} long): its estimate and shape are uncertain",
        {"period": period, "cycles": cycles, "record": list(record)},
    )


def floor_warning(floor: float, noise_part: float, window: str) -> ModelWarning | None:
    """``floor-dominates`` when the model floor exceeds the noise part of the error."""
    if not floor > noise_part:
        return None
    return ModelWarning(
        "floor-dominates",
        f"the model cannot represent the flow: its floor {floor:.3g} over the {window} exceeds "
        f"the part the samples and the noise decide ({noise_part:.3g})",
        {"floor": float(floor), "estimation": float(noise_part), "window": window},
    )


def outside_warning(times: np.ndarray, record: tuple[float, float]) -> ModelWarning | None:
    """``outside-record`` when some of ``times`` lie outside ``record`` (beyond 1e-9 of it)."""
    t = np.asarray(times, dtype=float)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return None
    span = max(record[1] - record[0], 1.0)
    tol = 1e-9 * span
    out = (t < record[0] - tol) | (t > record[1] + tol)
    if not out.any():
        return None
    return ModelWarning(
        "outside-record",
        f"{int(out.sum())} of {t.size} samples lie outside the reference record "
        f"[{record[0]:.6g}, {record[1]:.6g}] (from {t.min():.6g} to {t.max():.6g}): the model "
        "extrapolates there and no reference checks it",
        {"outside": int(out.sum()), "samples": int(t.size), "record": list(record)},
    )


def error_warnings(parts: dict, times: np.ndarray, record: tuple[float, float]) -> list:
    """The warnings of an expected error ``parts`` (:meth:`expected_error_parts` layout)."""
    out = []
    for window, name in (("record", "reference record"), ("window", "sampled window")):
        part = parts.get(window)
        if part is not None:
            w = floor_warning(part["floor"], part["estimation"], name)
            if w is not None:
                out.append(w)
    w = outside_warning(times, record)
    if w is not None:
        out.append(w)
    return out
