"""Flow fields as the trajectory NLP sees them: always the flow's own velocity.

- A flow whose ``velocity`` takes ``xp=casadi`` (the analytic double gyre and multi-gyre)
  is an SX expression.
- A flow with ``velocity_derivatives`` (a :class:`~dcs_gcs.flow.GriddedFlow`: its interpolant,
  :mod:`dcs_gcs.flow.interpolant`) enters through *local models*. At every IPOPT evaluation
  the flow's value, Jacobian and Hessian at the quadrature points of the current iterate are
  computed by the flow itself (:class:`LocalModels`, numpy), and the NLP's SX functions use
  the second-order Taylor polynomial about each point. At its expansion point that
  polynomial has the flow's value and first and second derivatives, so the values,
  gradients and Hessians IPOPT gets are exact, the NLP's cost per evaluation does not grow
  with the size of the data, and the NLP sees the very interpolant that the dense check,
  the energy ``F`` and the SITL use.
"""

from __future__ import annotations

import inspect

import casadi as ca
import numpy as np

from dcs_gcs.errors import FlowDataError
from dcs_gcs.flow import FlowField

#: Numbers per point of a local model: the point (x, y, t), the velocity (u, v), its
#: Jacobian (du/dx, du/dy, du/dt, dv/dx, dv/dy, dv/dt) and the upper triangles of the
#: Hessians of u and of v (xx, xy, xt, yy, yt, tt).
MODEL_SIZE = 23
_UPPER = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


class SymbolicFlow:
    """The flow for the NLP: ``velocity(x, y, t)`` as CasADi SX (analytic flows), or local
    models (``local``: gridded flows, see the module docstring).

    Raises :class:`FlowDataError` for a flow that offers neither.
    """

    def __init__(self, flow: FlowField):
        self.flow = flow
        if "xp" in inspect.signature(flow.velocity).parameters:
            self.local = False
        elif hasattr(flow, "velocity_derivatives"):
            self.local = True
        else:
            raise FlowDataError(
                f"{flow.source}: flow offers neither a symbolic velocity nor derivatives"
            )

    def velocity(self, x, y, t):
        """``(u, v)`` as SX expressions (analytic flows only)."""
        return self.flow.velocity(x, y, t, xp=ca)

    @staticmethod
    def model_velocity(model, x, y, t):
        """``(u, v)`` at ``(x, y, t)`` by the local model ``model`` ``(MODEL_SIZE,)`` (SX)."""
        d = ca.vertcat(x, y, t) - model[0:3]
        out = []
        for c in range(2):
            jac = model[5 + 3 * c : 8 + 3 * c]
            hess = model[11 + 6 * c : 17 + 6 * c]
            quad = sum(
                (1 if i == j else 2) * hess[k] * d[i] * d[j] for k, (i, j) in enumerate(_UPPER)
            )
            out.append(model[3 + c] + ca.dot(jac, d) + 0.5 * quad)
        return out[0], out[1]

    def models(self, points: np.ndarray) -> np.ndarray:
        """Local models ``(MODEL_SIZE, K)`` about points ``(3, K)`` (rows x, y, t)."""
        x, y, t = points
        uv, jac, hess = self.flow.velocity_derivatives(x, y, t, order=2)
        upper = np.stack([hess[:, :, i, j] for i, j in _UPPER], axis=-1)  # (K, 2, 6)
        return np.concatenate([points, uv.T, jac.reshape(-1, 6).T, upper.reshape(-1, 12).T], axis=0)


class LocalModels(ca.Callback):
    """``(3, K)`` points -> ``(MODEL_SIZE, K)`` local models of ``flow`` (numpy), for the
    NLP's CasADi graph. The last result is reused when IPOPT asks again at the same
    points (the function, gradient, Jacobian and Hessian of one iterate)."""

    def __init__(self, flow: SymbolicFlow, count: int):
        ca.Callback.__init__(self)
        self.flow = flow
        self.count = count
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self.construct("local_models", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(3, self.count)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(MODEL_SIZE, self.count)

    def eval(self, arg):
        points = np.asarray(arg[0], dtype=float)
        if self._last is None or not np.array_equal(self._last[0], points):
            self._last = (points, self.flow.models(points))
        return [self._last[1]]
