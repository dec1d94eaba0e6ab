"""A quasi-periodic basin flow with land: two incommensurate frequencies and a travelling wave.

A test flow for temporal models that must not assume a period: no two of its frequencies have
a rational ratio, a wave travels across the basin (its phase moves in space, which no single
spatial pattern with a time coefficient holds), and an island of land is masked out of the data
(NaN there), as a coastline is in ocean-model output.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from types import ModuleType

import numpy as np

from dcs_gcs.flow.base import Bounds, Grid

_GOLDEN = (1 + 5**0.5) / 2


@dataclass(frozen=True)
class QuasiPeriodicFlow:
    """Stream function on ``[0, 2] x [0, 1]`` (every term vanishes on the walls)::

        psi = A [ sin(pi f_a) sin(pi y)                                    double gyre at w_a
                  + b cos(w_b t) sin(3 pi f_b / 2) sin(2 pi y)             gyres at w_b
                  + c sin(pi x / 2) sin(pi y) sin(k pi x - w_c t) ]        travelling wave
        f_j = eps sin(w_j t) x^2 + (1 - 2 eps sin(w_j t)) x

    ``w_a = omega``, ``w_b = sqrt(2) omega`` (incommensurate), the wave's ``w_c = golden ratio
    * omega``: quasi-periodic, ``period`` is None. Each pattern is deformed at its own
    frequency (``f_j``), which adds that frequency's harmonics and spreads the POD spectrum
    over many modes.

    ``island`` ``[xmin, xmax, ymin, ymax]`` is land: ``psi`` is multiplied by
    ``1 - exp(-d^2 / coast^2)``, ``d`` the distance to the island, so its edge is a streamline
    and the water is still on it; :meth:`valid_at` is False there, so sampled snapshots hold
    NaN and the planner keeps out. Default grid 50 x 25 with ``t`` in ``[0, 40]``,
    ``dt = 0.1``.
    """

    A: float = 0.1
    epsilon: float = 0.3
    omega: float = 2 * np.pi / 10
    b: float = 0.7
    c: float = 0.4
    k: float = 2.0
    island: tuple[float, float, float, float] = (0.85, 1.15, 0.3, 0.55)
    coast: float = 0.3
    nx: int = 50
    ny: int = 25
    t_end: float = 40.0
    dt: float = 0.1
    bounds: Bounds = field(default=Bounds(0.0, 2.0, 0.0, 1.0))

    @property
    def period(self) -> None:
        return None

    @property
    def frequencies(self) -> tuple[float, float, float]:
        """The three angular frequencies ``(w_a, w_b, w_c)``."""
        return self.omega, 2**0.5 * self.omega, _GOLDEN * self.omega

    @property
    def source(self) -> str:
        return (
            f"quasi-periodic(A={self.A:g}, epsilon={self.epsilon:g}, omega={self.omega:g}, "
            f"wave k={self.k:g}, island {list(self.island)})"
        )

    def velocity(self, x, y, t, xp: ModuleType = np) -> tuple[np.ndarray, np.ndarray]:
        """Velocity ``(u, v) = (-d psi / dy, d psi / dx)`` at ``(x, y, t)`` (also over land);
        ``xp=casadi`` builds a symbolic expression."""
        wa, wb, wc = self.frequencies
        pi = np.pi

        def deformed(w, cells):
            s = self.epsilon * xp.sin(w * t)
            f = s * x * x + (1 - 2 * s) * x
            return xp.sin(cells * pi * f), cells * pi * xp.cos(cells * pi * f) * (
                2 * s * x + 1 - 2 * s
            )

        ga, dga = deformed(wa, 1.0)
        gb, dgb = deformed(wb, 1.5)
        cb = self.b * xp.cos(wb * t)
        env, denv = xp.sin(pi * x / 2), pi / 2 * xp.cos(pi * x / 2)
        wave = xp.sin(self.k * pi * x - wc * t)
        dwave = self.k * pi * xp.cos(self.k * pi * x - wc * t)
        sy, cy = xp.sin(pi * y), xp.cos(pi * y)
        s2y, c2y = xp.sin(2 * pi * y), xp.cos(2 * pi * y)
        psi = ga * sy + cb * gb * s2y + self.c * env * wave * sy
        dpsi_dy = ga * pi * cy + cb * gb * 2 * pi * c2y + self.c * env * wave * pi * cy
        dpsi_dx = dga * sy + cb * dgb * s2y + self.c * (denv * wave + env * dwave) * sy
        # the coast: psi * m, m = 1 - exp(-d^2 / coast^2), d the distance to the island
        x0, x1, y0, y1 = self.island
        dx = xp.fmax(0.0, x0 - x) + xp.fmax(0.0, x - x1)
        dy = xp.fmax(0.0, y0 - y) + xp.fmax(0.0, y - y1)
        e = xp.exp(-(dx * dx + dy * dy) / self.coast**2)
        m = 1 - e
        m_x = e * 2 * (xp.fmax(0.0, x - x1) - xp.fmax(0.0, x0 - x)) / self.coast**2
        m_y = e * 2 * (xp.fmax(0.0, y - y1) - xp.fmax(0.0, y0 - y)) / self.coast**2
        u = -self.A * (dpsi_dy * m + psi * m_y)
        v = self.A * (dpsi_dx * m + psi * m_x)
        return u, v

    def valid_at(self, x, y) -> np.ndarray:
        """False on the island (land) and outside the domain."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        x0, x1, y0, y1 = self.island
        land = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return self.bounds.contains(x, y) & ~land

    def grid(self) -> Grid:
        n_t = round(self.t_end / self.dt) + 1
        return Grid(
            x=np.linspace(self.bounds.xmin, self.bounds.xmax, self.nx),
            y=np.linspace(self.bounds.ymin, self.bounds.ymax, self.ny),
            t=np.linspace(0.0, self.t_end, n_t),
        )

    # the grid and its land mask, as gridded flows have them (the planner keeps out of land)
    @cached_property
    def x(self) -> np.ndarray:
        return self.grid().x

    @cached_property
    def y(self) -> np.ndarray:
        return self.grid().y

    @cached_property
    def valid(self) -> np.ndarray:
        return self.valid_at(self.x[None, :], self.y[:, None])
