"""Measurements of a flow along a path: the samples a moving sensor took, and its track.

Both are in flow time and domain units; :mod:`dcs_gcs.link.samples` makes them from a
vehicle's messages, :mod:`dcs_gcs.analysis` from a planned path, and the reconstruction
(:mod:`dcs_gcs.reconstruct`) takes them as its input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class FlowSamples:
    """Flow measurements along the path, each (N,): flow time ``t``, domain position ``x``,
    ``y`` and domain flow velocity ``u``, ``v`` (domain units per flow-time unit)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def points(self) -> np.ndarray:
        """(N, 2) sample positions."""
        return np.column_stack([self.x, self.y])

    def where(self, keep: np.ndarray) -> FlowSamples:
        """The samples where the boolean (N,) ``keep`` is true."""
        keep = np.asarray(keep, dtype=bool)
        return FlowSamples(self.t[keep], self.x[keep], self.y[keep], self.u[keep], self.v[keep])


@dataclass
class Track:
    """The vehicle's position fixes, each (N,): flow time ``t``, domain ``x``, ``y``."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)
