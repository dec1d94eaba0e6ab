"""The FlowField interface and the sampling grid."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Bounds:
    """Axis-aligned domain ``[xmin, xmax] x [ymin, ymax]`` in domain units."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def contains(self, x: np.ndarray | float, y: np.ndarray | float, tol: float = 0.0):
        """True where ``(x, y)`` lies in the domain (within ``tol``)."""
        x = np.asarray(x)
        y = np.asarray(y)
        return (
            (x >= self.xmin - tol)
            & (x <= self.xmax + tol)
            & (y >= self.ymin - tol)
            & (y <= self.ymax + tol)
        )

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin


@dataclass(frozen=True)
class Grid:
    """A rectilinear sampling grid: axes ``x`` (nx,), ``y`` (ny,) and times ``t`` (T,)."""

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray


@runtime_checkable
class FlowField(Protocol):
    """A 2-D velocity field u(x, y, t), v(x, y, t) in domain units.

    ``x`` points east, ``y`` north, ``t`` is flow time. ``velocity`` broadcasts its three
    array arguments against each other and returns ``(u, v)`` of the broadcast shape.
    """

    bounds: Bounds
    #: Period in flow time, or None if the flow is not known to be periodic.
    period: float | None
    #: Human-readable description of where the flow came from.
    source: str

    def velocity(
        self, x: np.ndarray | float, y: np.ndarray | float, t: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def grid(self) -> Grid:
        """The flow's natural sampling grid (the data grid for gridded flows)."""
        ...
