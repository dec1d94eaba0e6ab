"""The cubic Hermite basis on a node interval: one definition for the saved trajectory
(:class:`dcs_gcs.plan.Trajectory`, numpy), its checks (:mod:`dcs_gcs.trajectory.evaluate`)
and the trajectory NLP (CasADi).

On an interval of length ``h`` with end positions ``p0``, ``p1`` and end velocities ``v0``,
``v1``, the tangents are ``m0 = h v0`` and ``m1 = h v1`` and the position at the fraction
``s`` in ``[0, 1]`` is::

    c(s) = (2 s^3 - 3 s^2 + 1) p0 + (s^3 - 2 s^2 + s) m0 + (-2 s^3 + 3 s^2) p1 + (s^3 - s^2) m1

Its time derivatives are ``c'(s) / h`` (velocity) and ``c''(s) / h^2`` (acceleration). The
same cubic in Bezier form has the control points ``p0, p0 + m0 / 3, p1 - m1 / 3, p1``.

Every function is plain arithmetic, so ``s`` and the end values may be numpy arrays
(broadcast against each other) or, with a float ``s``, CasADi expressions.
"""

from __future__ import annotations

from typing import Any


def hermite(s: Any, p0: Any, m0: Any, p1: Any, m1: Any, order: int = 0) -> Any:
    """``d^order c / ds^order`` at ``s`` (``order`` 0, 1 or 2) from end values and tangents."""
    if order == 0:
        s2 = s * s
        s3 = s2 * s
        return (
            (2 * s3 - 3 * s2 + 1) * p0
            + (s3 - 2 * s2 + s) * m0
            + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * m1
        )
    if order == 1:
        s2 = s * s
        return (
            (6 * s2 - 6 * s) * p0
            + (3 * s2 - 4 * s + 1) * m0
            + (-6 * s2 + 6 * s) * p1
            + (3 * s2 - 2 * s) * m1
        )
    if order == 2:
        return (12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1
    raise ValueError(f"order must be 0, 1 or 2, got {order}")


def bezier(p0: Any, m0: Any, p1: Any, m1: Any) -> tuple[Any, Any, Any, Any]:
    """The Bezier control points of the cubic: it lies in their convex hull."""
    return p0, p0 + m0 / 3, p1 - m1 / 3, p1
