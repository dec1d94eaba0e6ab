"""Flows given on a rectilinear grid of snapshots, with validation and interpolation."""

from __future__ import annotations

import numpy as np

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow.base import Bounds, Grid

#: Fewest snapshots a flow must have for POD and reconstruction to mean anything.
MIN_SNAPSHOTS = 3


def check_axis(name: str, values: np.ndarray, where: str) -> np.ndarray:
    """A finite, strictly monotonic 1-D axis of at least 2 values (decreasing is allowed)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1:
        raise FlowDataError(f"{where}: axis '{name}' must be 1-D, got shape {values.shape}")
    if values.size < 2:
        raise FlowDataError(f"{where}: axis '{name}' needs at least 2 values, got {values.size}")
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise FlowDataError(f"{where}: axis '{name}' has a non-finite value at index {bad}")
    steps = np.diff(values)
    if not (np.all(steps > 0) or np.all(steps < 0)):
        bad = int(np.flatnonzero(steps * np.sign(steps[0]) <= 0)[0])
        raise FlowDataError(
            f"{where}: axis '{name}' is not monotonic (at index {bad + 1}: "
            f"{values[bad]:g} then {values[bad + 1]:g})"
        )
    return values


class GriddedFlow:
    """Velocity snapshots ``u, v`` shaped ``(t, y, x)`` on 1-D axes ``x``, ``y``, ``t``.

    Axes that decrease are flipped. Cells that are NaN in any snapshot (land, missing data)
    are marked invalid in :attr:`valid` and read as zero velocity when interpolating.
    Interpolation is trilinear in ``(t, y, x)``; points outside the domain take the value
    at the nearest boundary, and times outside the data are wrapped when ``period`` is
    given and clamped otherwise.

    Raises :class:`FlowDataError` naming the problem: mismatched shapes, fewer than
    ``MIN_SNAPSHOTS`` snapshots, a non-monotonic axis, infinite values, all-NaN data.
    """

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        t: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        *,
        period: float | None = None,
        source: str = "gridded flow",
        origin: tuple[float, float] | None = None,
        units: str = "domain",
    ):
        where = source
        x = check_axis("x", x, where)
        y = check_axis("y", y, where)
        t = check_axis("t", t, where)
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        expected = (t.size, y.size, x.size)
        for name, arr in (("u", u), ("v", v)):
            if arr.shape != expected:
                raise FlowDataError(
                    f"{where}: '{name}' has shape {arr.shape}, expected (t, y, x) = {expected}"
                )
            if np.isinf(arr).any():
                it, iy, ix = (int(i[0]) for i in np.nonzero(np.isinf(arr)))
                raise FlowDataError(
                    f"{where}: '{name}' has an infinite value at (t, y, x) index ({it}, {iy}, {ix})"
                )
        if t.size < MIN_SNAPSHOTS:
            raise FlowDataError(f"{where}: {t.size} snapshots, at least {MIN_SNAPSHOTS} are needed")
        # Flip decreasing axes so that every axis increases.
        if x[0] > x[-1]:
            x, u, v = x[::-1], u[:, :, ::-1], v[:, :, ::-1]
        if y[0] > y[-1]:
            y, u, v = y[::-1], u[:, ::-1, :], v[:, ::-1, :]
        if t[0] > t[-1]:
            t, u, v = t[::-1], u[::-1], v[::-1]
        valid = ~(np.isnan(u) | np.isnan(v)).any(axis=0)
        if not valid.any():
            raise FlowDataError(f"{where}: every cell is NaN in some snapshot; no usable data")
        if period is not None and not period > 0:
            raise FlowDataError(f"{where}: period must be positive, got {period}")
        self.x, self.y, self.t = x, y, t
        self.u = np.where(valid, u, np.nan)
        self.v = np.where(valid, v, np.nan)
        self.valid = valid
        self.period = period
        self.source = source
        self.origin = origin
        self.units = units
        self.bounds = Bounds(float(x[0]), float(x[-1]), float(y[0]), float(y[-1]))
        filled_u = np.nan_to_num(self.u, nan=0.0)
        filled_v = np.nan_to_num(self.v, nan=0.0)
        from scipy.interpolate import RegularGridInterpolator  # slow import (~1 s): only when used

        self._interp_u = RegularGridInterpolator((t, y, x), filled_u)
        self._interp_v = RegularGridInterpolator((t, y, x), filled_v)
        self._interp_valid = RegularGridInterpolator((y, x), valid.astype(float))

    def grid(self) -> Grid:
        return Grid(self.x, self.y, self.t)

    def valid_at(self, x, y) -> np.ndarray:
        """True where ``(x, y)`` is interpolated from valid cells only (inside the domain)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        inside = self.bounds.contains(x, y)
        pts = np.stack(
            [np.clip(y, self.y[0], self.y[-1]), np.clip(x, self.x[0], self.x[-1])], axis=-1
        )
        return inside & (self._interp_valid(pts) > 1 - 1e-9)

    def velocity(self, x, y, t) -> tuple[np.ndarray, np.ndarray]:
        x, y, t = np.broadcast_arrays(
            np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(t, dtype=float)
        )
        if self.period is not None:
            t = self.t[0] + np.mod(t - self.t[0], self.period)
        pts = np.stack(
            [
                np.clip(t, self.t[0], self.t[-1]),
                np.clip(y, self.y[0], self.y[-1]),
                np.clip(x, self.x[0], self.x[-1]),
            ],
            axis=-1,
        )
        return self._interp_u(pts).reshape(x.shape), self._interp_v(pts).reshape(x.shape)

    def __repr__(self) -> str:
        return (
            f"GriddedFlow({self.source!r}, nx={self.x.size}, ny={self.y.size}, "
            f"nt={self.t.size}, valid={int(self.valid.sum())})"
        )
