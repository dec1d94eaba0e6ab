"""Flows given on a rectilinear grid of snapshots, with validation and interpolation."""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow.base import Bounds, Grid
from dcs_gcs.flow.interpolant import GridSpline, fill_invalid
from dcs_gcs.flow.snapshots import is_lazy as _is_dask

if TYPE_CHECKING:
    from dcs_gcs.geo import GeoFrame

#: Fewest snapshots a flow must have for POD and reconstruction to mean anything.
MIN_SNAPSHOTS = 3
#: Bytes of snapshots a lazily loaded flow keeps in memory for interpolation.
FRAME_CACHE_BYTES = 256 << 20


#: Largest magnitude of a coordinate or a velocity (the spec's bound on numbers): beyond it
#: squares and sums of the data overflow, and no flow is that large or that fast.
MAX_VALUE = 1e12
#: Smallest step of an axis, as a share of the axis's span (and the smallest span): finer
#: steps make the interpolant's divided differences overflow.
MIN_STEP = 1e-6


def check_axis(name: str, values: np.ndarray, where: str) -> np.ndarray:
    """A finite, strictly monotonic 1-D axis of at least 2 values (decreasing is allowed),
    of magnitude at most :data:`MAX_VALUE`, spanning at least :data:`MIN_STEP` with steps of
    at least ``MIN_STEP`` of its span."""
    try:
        values = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        kind = getattr(np.asarray(values), "dtype", "?")
        raise FlowDataError(f"{where}: axis '{name}' is not numbers ({kind})") from None
    if values.ndim != 1:
        raise FlowDataError(f"{where}: axis '{name}' must be 1-D, got shape {values.shape}")
    if values.size < 2:
        raise FlowDataError(f"{where}: axis '{name}' needs at least 2 values, got {values.size}")
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise FlowDataError(f"{where}: axis '{name}' has a non-finite value at index {bad}")
    if np.abs(values).max() > MAX_VALUE:
        bad = int(np.argmax(np.abs(values)))
        raise FlowDataError(
            f"{where}: axis '{name}' has {values[bad]:g} at index {bad}, beyond +-{MAX_VALUE:g}"
        )
    steps = np.diff(values)
    if not (np.all(steps > 0) or np.all(steps < 0)):
        bad = int(np.flatnonzero(steps * np.sign(steps[0]) <= 0)[0])
        raise FlowDataError(
            f"{where}: axis '{name}' is not monotonic (at index {bad + 1}: "
            f"{values[bad]:g} then {values[bad + 1]:g})"
        )
    span = abs(values[-1] - values[0])
    smallest = float(np.abs(steps).min())
    if span < MIN_STEP or smallest < MIN_STEP * span:
        raise FlowDataError(
            f"{where}: axis '{name}' spans {span:.3g} with steps down to {smallest:.3g}; it needs "
            f"a span of at least {MIN_STEP:g} and steps of at least {MIN_STEP:g} of it"
        )
    return values


class GriddedFlow:
    """Velocity snapshots ``u, v`` shaped ``(t, y, x)`` on 1-D axes ``x``, ``y``, ``t``.

    ``u`` and ``v`` are numpy arrays, or dask arrays for a flow loaded lazily (larger than
    memory): then nothing is read until asked for, :attr:`valid` costs one pass over the
    data at construction, and :meth:`velocity` reads the snapshots it needs (keeping the
    last ``FRAME_CACHE_BYTES`` of them; times needing more are evaluated in groups that
    each fit, so a query over the whole record reads it a part at a time).

    Axes that decrease are flipped. Cells that are NaN in any snapshot (land, missing data)
    are marked invalid in :attr:`valid`. Interpolation is the cubic interpolant of
    :mod:`dcs_gcs.flow.interpolant` in ``(t, y, x)`` (invalid cells extended harmonically
    from the valid ones, not read as zero); a lazy flow reads and fits the snapshots around
    the times asked for and gives the same values. Points outside the domain take the value
    at the nearest boundary, and times outside the data are wrapped when ``period`` is given
    and clamped otherwise.

    ``frame`` is the geography of a file with coordinates (its domain is then in metres and
    seconds, ``units = "m"``); ``origin`` (lat, lon) instead gives a tangent-plane frame in
    metres about that point, for small metric grids; ``epoch`` the UTC time of ``t = 0``
    (ISO 8601) when the file has absolute times; ``info`` what the loader did (units, depth,
    subsets, projection), JSON-ready, with :meth:`describe` as readable lines.

    Raises :class:`FlowDataError` naming the problem: mismatched shapes, fewer than
    ``MIN_SNAPSHOTS`` snapshots, a non-monotonic axis, infinite values, all-NaN data.
    """

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        t: np.ndarray,
        u,
        v,
        *,
        period: float | None = None,
        source: str = "gridded flow",
        frame: GeoFrame | None = None,
        origin: tuple[float, float] | None = None,
        units: str = "domain",
        epoch: str | None = None,
        info: dict[str, Any] | None = None,
    ):
        where = source
        x = check_axis("x", x, where)
        y = check_axis("y", y, where)
        t = check_axis("t", t, where)
        lazy = _is_dask(u) or _is_dask(v)
        if not lazy:
            u = np.asarray(u, dtype=float)
            v = np.asarray(v, dtype=float)
        expected = (t.size, y.size, x.size)
        for name, arr in (("u", u), ("v", v)):
            if tuple(arr.shape) != expected:
                raise FlowDataError(
                    f"{where}: '{name}' has shape {tuple(arr.shape)}, expected (t, y, x) = "
                    f"{expected}"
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
        scan = _scan(u, v)
        if scan.bad is not None:  # an infinity, or a number no flow has
            name, (it, iy, ix), value = scan.bad
            what = "an infinite value"
            if np.isfinite(value):
                what = f"{value:g}, beyond +-{MAX_VALUE:g},"
            raise FlowDataError(
                f"{where}: '{name}' has {what} at (t, y, x) index ({it}, {iy}, {ix})"
            )
        valid = scan.valid
        if not valid.any():
            if scan.empty is not None:
                k = scan.empty
                what = f"snapshot {k}, t = {t[k]:g}, is NaN everywhere"
            else:
                what = "cells NaN in any snapshot are land"
            raise FlowDataError(
                f"{where}: every cell is NaN in some snapshot ({what}); no usable data"
            )
        if period is not None and not 0 < period < np.inf:
            raise FlowDataError(f"{where}: period must be positive and finite, got {period}")
        self.x, self.y, self.t = x, y, t
        if lazy:
            import dask.array as da

            u, v = da.where(valid, u, np.nan), da.where(valid, v, np.nan)
        elif not valid.all():
            u, v = np.where(valid, u, np.nan), np.where(valid, v, np.nan)
        self.u, self.v = u, v
        self.valid = valid
        self.lazy = lazy
        self.period = period
        self.source = source
        if frame is None and origin is not None:
            from dcs_gcs.geo import GeoFrame

            frame = GeoFrame(lat=origin[0], lon=origin[1], length_scale=1.0, time_scale=1.0)
        self.frame = frame
        self.units = units
        self.epoch = epoch
        self.info: dict[str, Any] = dict(info or {})
        self.bounds = Bounds(float(x[0]), float(x[-1]), float(y[0]), float(y[-1]))
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lock = threading.Lock()

    @property
    def origin(self) -> tuple[float, float] | None:
        """(lat, lon) of the domain point (0, 0) for a flow with geography, else None."""
        return None if self.frame is None else (self.frame.lat, self.frame.lon)

    @property
    def n_snapshots(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Length of the record in flow time (seconds for files with units)."""
        return float(self.t[-1] - self.t[0])

    def describe(self) -> list[str]:
        """What the loader did, as readable lines (empty for flows built directly)."""
        return list(self.info.get("summary", []))

    @cached_property
    def spline(self) -> GridSpline:
        """The interpolant of ``u, v``, fitted on first use (:mod:`dcs_gcs.flow.interpolant`)."""
        data = np.stack([fill_invalid(c, self.valid) for c in (self.u, self.v)], axis=-1)
        return GridSpline.fit((self.t, self.y, self.x), data)

    def grid(self) -> Grid:
        return Grid(self.x, self.y, self.t)

    def valid_at(self, x, y) -> np.ndarray:
        """True where ``(x, y)`` is interpolated from valid cells only (inside the domain)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        inside = self.bounds.contains(x, y)
        iy, wy = _cell(self.y, y)
        ix, wx = _cell(self.x, x)
        ok = self.valid.astype(float)
        total = np.zeros(x.shape)
        for dy, fy in ((0, 1 - wy), (1, wy)):
            for dx, fx in ((0, 1 - wx), (1, wx)):
                total += fy * fx * ok[iy + dy, ix + dx]
        return inside & (total > 1 - 1e-9)

    def velocity(self, x, y, t) -> tuple[np.ndarray, np.ndarray]:
        x, y, t = np.broadcast_arrays(
            np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(t, dtype=float)
        )
        (uv,) = self._evaluate(x.ravel(), y.ravel(), t.ravel(), 0)
        return uv[:, 0].reshape(x.shape), uv[:, 1].reshape(x.shape)

    def velocity_derivatives(self, x, y, t, order: int = 2) -> list[np.ndarray]:
        """The velocity at points ``x, y, t`` ``(P,)`` and its derivatives with respect to
        ``(x, y, t)`` (zero across a clamped boundary): ``[uv (P, 2)]``, with ``order >= 1``
        the Jacobian ``(P, 2, 3)``, with ``order == 2`` the Hessians ``(P, 2, 3, 3)``."""
        x, y, t = (np.asarray(a, dtype=float).ravel() for a in (x, y, t))
        out = self._evaluate(x, y, t, order)
        flip = [2, 1, 0]  # (t, y, x) -> (x, y, t)
        if order >= 1:
            out[1] = out[1][:, :, flip]
        if order >= 2:
            out[2] = out[2][:, :, flip][:, :, :, flip]
        return out

    def _evaluate(self, x: np.ndarray, y: np.ndarray, t: np.ndarray, order: int) -> list:
        """The interpolant at points ``(P,)``, times wrapped by the period (derivatives in
        ``(t, y, x)`` order); a lazy flow reads the snapshots these times need."""
        if self.period is not None:
            t = self.t[0] + np.mod(t - self.t[0], self.period)
        points = np.stack([t, y, x], axis=-1)
        if not self.lazy:
            return self.spline(points, order)
        basis = self._basis
        groups = basis.time_groups(t, self._cached_snapshots)
        if len(groups) == 1:
            need = basis.snapshots_for(t)
            return basis(points, order, self._coefficients(need), need)
        out: list[np.ndarray] = []
        for pick in groups:  # times spanning more of the record than the cache holds
            need = basis.snapshots_for(t[pick])
            part = basis(points[pick], order, self._coefficients(need), need)
            out = out or [np.empty((t.size, *p.shape[1:])) for p in part]
            for whole, p in zip(out, part, strict=True):
                whole[pick] = p
        return out

    @property
    def _cached_snapshots(self) -> int:
        """Snapshots (spatial spline coefficients of u and v) ``FRAME_CACHE_BYTES`` holds."""
        return max(FRAME_CACHE_BYTES // (16 * self.x.size * self.y.size), 1)

    @cached_property
    def _basis(self) -> GridSpline:
        return GridSpline.basis(self.t, self.y, self.x)

    def _coefficients(self, need: np.ndarray) -> np.ndarray:
        """A lazy flow's snapshots ``need`` as spatial spline coefficients ``(K, cy, cx, 2)``
        (invalid cells filled first), read and fitted once, the last ``FRAME_CACHE_BYTES``
        of them kept."""
        import dask

        with self._lock:
            missing = [int(k) for k in need if int(k) not in self._frames]
            if missing:
                us, vs = dask.compute(self.u[missing], self.v[missing])
                filled = np.stack(
                    [fill_invalid(np.asarray(c), self.valid) for c in (us, vs)], axis=-1
                )
                for j, k in enumerate(missing):
                    self._frames[k] = self._basis.spatial(filled[j : j + 1])[0]
            frames = [self._frames[int(k)] for k in need]
            for k in need:
                self._frames.move_to_end(int(k))
            per_frame = frames[0].nbytes
            while len(self._frames) > max(need.size, FRAME_CACHE_BYTES // per_frame):
                self._frames.popitem(last=False)
        return np.stack(frames)

    def __repr__(self) -> str:
        return (
            f"GriddedFlow({self.source!r}, nx={self.x.size}, ny={self.y.size}, "
            f"nt={self.t.size}, valid={int(self.valid.sum())})"
        )


@dataclass
class _Scan:
    """What one pass over a flow's snapshots found (see :func:`_scan`)."""

    valid: np.ndarray  #: (ny, nx) cells valid in every snapshot read
    bad: tuple[str, tuple[int, int, int], float] | None = None  #: beyond MAX_VALUE
    empty: int | None = None  #: the first snapshot NaN everywhere


#: Time chunks of a lazy flow :func:`_scan` reads at once.
SCAN_CHUNKS = 4


def _scan(u, v) -> _Scan:
    """One pass over the snapshots ``(t, y, x)``: the cells valid (not NaN) in every one, the
    first value beyond :data:`MAX_VALUE` (``(component, (t, y, x) index, value)``) and the
    first snapshot NaN everywhere. A lazy flow is read :data:`SCAN_CHUNKS` time chunks at a
    time, and the pass stops at the first such value or when no cell is left valid: a
    damaged record, or one of a million unwritten snapshots, is refused after reading its
    first chunks instead of all of it."""
    lazy = _is_dask(u) or _is_dask(v)
    if lazy:
        import dask

        bounds = np.cumsum((0, *u.chunks[0]))
        stops = [*bounds[SCAN_CHUNKS::SCAN_CHUNKS], bounds[-1]]
    else:
        stops = [u.shape[0]]
    valid, start = np.ones(u.shape[1:], dtype=bool), 0
    for stop in dict.fromkeys(int(s) for s in stops):  # in order, each once
        parts = _reductions(u[start:stop], v[start:stop])
        if lazy:
            parts = dask.compute(*parts)
        block_valid, empty, tops, args = parts
        valid &= np.asarray(block_valid, dtype=bool)
        for name, top, arg in zip(("u", "v"), tops, args, strict=True):
            if top > MAX_VALUE:
                it, iy, ix = np.unravel_index(int(arg), (stop - start, *u.shape[1:]))
                index = (start + int(it), int(iy), int(ix))
                value = float(np.asarray((u if name == "u" else v)[index]))
                return _Scan(valid, (name, index, value))
        empty = np.flatnonzero(np.asarray(empty))
        if not valid.any():
            return _Scan(valid, empty=start + int(empty[0]) if empty.size else None)
        start = stop
    return _Scan(valid)


def _reductions(u, v) -> tuple:
    """Per block of snapshots: cells valid in all, snapshots NaN everywhere, the largest
    magnitude in u and v (NaN left out) and its flat index (numpy, or dask to compute)."""
    nan_u, nan_v = np.isnan(u), np.isnan(v)
    nan = nan_u | nan_v
    size_u, size_v = np.where(nan_u, 0.0, np.abs(u)), np.where(nan_v, 0.0, np.abs(v))
    return (
        ~nan.any(axis=0),
        nan.all(axis=(1, 2)),
        (size_u.max(), size_v.max()),
        (size_u.argmax(), size_v.argmax()),
    )


def _cell(axis: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell index ``i`` (so that ``axis[i] <= q <= axis[i + 1]``) and the weight of
    ``axis[i + 1]``, for ``q`` clamped to the axis."""
    q = np.clip(q, axis[0], axis[-1])
    i = np.clip(np.searchsorted(axis, q, side="right") - 1, 0, axis.size - 2)
    return i, (q - axis[i]) / (axis[i + 1] - axis[i])
