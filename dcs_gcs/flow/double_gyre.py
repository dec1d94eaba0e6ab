"""The analytic double gyre of Shadden et al. (2005), the paper's test flow."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from dcs_gcs.flow.base import Bounds, Grid


@dataclass(frozen=True)
class DoubleGyre:
    """Periodic double gyre on ``[0, 2] x [0, 1]``.

    Stream function ``psi = A sin(pi f(x, t)) sin(pi y)`` with
    ``f = a(t) x^2 + b(t) x``, ``a = eps sin(omega t)``, ``b = 1 - 2 eps sin(omega t)``.
    Defaults are Shadden's: ``A = 0.1``, ``eps = 0.25``, ``omega = 2 pi / 10``; the default
    grid is 50 x 25 points including the boundaries, ``t`` in ``[0, 20]`` with ``dt = 0.01``
    (2001 snapshots).
    """

    A: float = 0.1
    epsilon: float = 0.25
    omega: float = 2 * np.pi / 10
    nx: int = 50
    ny: int = 25
    t_end: float = 20.0
    dt: float = 0.01
    bounds: Bounds = field(default=Bounds(0.0, 2.0, 0.0, 1.0))

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    @property
    def source(self) -> str:
        return f"double-gyre(A={self.A:g}, epsilon={self.epsilon:g}, omega={self.omega:g})"

    def velocity(self, x, y, t, xp: ModuleType = np) -> tuple[np.ndarray, np.ndarray]:
        """Velocity ``(u, v)`` at ``(x, y, t)``.

        ``xp`` is the math module providing ``sin``/``cos`` (``numpy`` by default;
        pass ``casadi`` to build a symbolic expression).
        """
        s = xp.sin(self.omega * t)
        a = self.epsilon * s
        b = 1 - 2 * self.epsilon * s
        f = a * x * x + b * x
        dfdx = 2 * a * x + b
        u = -np.pi * self.A * xp.sin(np.pi * f) * xp.cos(np.pi * y)
        v = np.pi * self.A * xp.cos(np.pi * f) * xp.sin(np.pi * y) * dfdx
        return u, v

    def grid(self) -> Grid:
        n_t = round(self.t_end / self.dt) + 1
        return Grid(
            x=np.linspace(self.bounds.xmin, self.bounds.xmax, self.nx),
            y=np.linspace(self.bounds.ymin, self.bounds.ymax, self.ny),
            t=np.linspace(0.0, self.t_end, n_t),
        )
