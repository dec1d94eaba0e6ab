"""A quasi-periodic multi-gyre flow: a harder test flow than the double gyre.

Gyre patterns of different shapes wax, wane and wobble at incommensurate frequencies, so
the flow never repeats and needs many more POD modes than the double gyre (whose two leading
modes hold 99.99 % of the fluctuation energy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from dcs_gcs.flow.base import Bounds, Grid

_GOLDEN = (1 + 5**0.5) / 2

#: Default patterns ``(k, l, amplitude, nu, phase)``: ``k x l``-cell gyres (``2k`` across,
#: ``l`` up), relative amplitude, frequency in units of ``omega`` and phase (radians).
DEFAULT_COMPONENTS: tuple[tuple[int, int, float, float, float], ...] = (
    (2, 1, 0.6, 2**0.5, 0.0),
    (1, 2, 0.5, _GOLDEN, 1.0),
    (3, 2, 0.35, 3**0.5, 2.0),
)


@dataclass(frozen=True)
class MultiGyre:
    """Shadden's double gyre plus modulated gyre patterns at incommensurate frequencies.

    Stream function on ``[0, 2] x [0, 1]``::

        psi = A [ sin(pi f_1) sin(pi y)
                  + sum_j a_j cos(nu_j omega t + phi_j) sin(pi k_j f_j) sin(pi l_j y) ]
        f_j = eps sin(nu_j omega t) x^2 + (1 - 2 eps sin(nu_j omega t)) x,   nu_1 = 1

    with ``(k_j, l_j, a_j, nu_j, phi_j)`` from ``components``. Every term vanishes on the
    walls (``f_j(0) = 0``, ``f_j(2) = 2``), so no flow crosses them. The default frequencies
    ``sqrt 2``, golden ratio and ``sqrt 3`` (times ``omega``) make the flow quasi-periodic:
    ``period`` is None. Default grid 50 x 25 with ``t`` in ``[0, 40]``, ``dt = 0.1``.
    """

    A: float = 0.1
    epsilon: float = 0.25
    omega: float = 2 * np.pi / 10
    components: tuple[tuple[int, int, float, float, float], ...] = DEFAULT_COMPONENTS
    nx: int = 50
    ny: int = 25
    t_end: float = 40.0
    dt: float = 0.1
    bounds: Bounds = field(default=Bounds(0.0, 2.0, 0.0, 1.0))

    @property
    def period(self) -> None:
        return None

    @property
    def source(self) -> str:
        return (
            f"multi-gyre(A={self.A:g}, epsilon={self.epsilon:g}, omega={self.omega:g}, "
            f"{len(self.components) + 1} patterns)"
        )

    def velocity(self, x, y, t, xp: ModuleType = np) -> tuple[np.ndarray, np.ndarray]:
        """Velocity ``(u, v)`` at ``(x, y, t)``; ``xp=casadi`` builds a symbolic expression."""
        terms = ((1, 1, 1.0, 1.0, None), *self.components)
        u = 0.0
        v = 0.0
        for kx, ky, amp, nu, phase in terms:
            s = xp.sin(nu * self.omega * t)
            a = self.epsilon * s
            b = 1 - 2 * self.epsilon * s
            f = a * x * x + b * x
            dfdx = 2 * a * x + b
            c = self.A * amp * (1.0 if phase is None else xp.cos(nu * self.omega * t + phase))
            u = u - c * np.pi * ky * xp.sin(np.pi * kx * f) * xp.cos(np.pi * ky * y)
            v = v + c * np.pi * kx * xp.cos(np.pi * kx * f) * xp.sin(np.pi * ky * y) * dfdx
        return u, v

    def grid(self) -> Grid:
        n_t = round(self.t_end / self.dt) + 1
        return Grid(
            x=np.linspace(self.bounds.xmin, self.bounds.xmax, self.nx),
            y=np.linspace(self.bounds.ymin, self.bounds.ymax, self.ny),
            t=np.linspace(0.0, self.t_end, n_t),
        )
