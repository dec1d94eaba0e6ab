"""Trajectory optimisation through ordered waypoints in a time-varying flow."""

from dcs_gcs.trajectory.evaluate import (
    accelerations,
    energy,
    quadrature_samples,
    speed_excess,
)
from dcs_gcs.trajectory.monitor import Budget, SolveLimitReached
from dcs_gcs.trajectory.nlp import ErrorModel
from dcs_gcs.trajectory.optimizer import TrajectoryOptimizer, TrajectoryResult
from dcs_gcs.trajectory.regions import clearance, grown, masked_boxes

__all__ = [
    "Budget",
    "ErrorModel",
    "SolveLimitReached",
    "TrajectoryOptimizer",
    "TrajectoryResult",
    "accelerations",
    "clearance",
    "energy",
    "grown",
    "masked_boxes",
    "quadrature_samples",
    "speed_excess",
]
