"""Waypoint selection: where ``m`` sensing locations should go, by one of four methods.

A waypoint is a *location*: a vehicle there measures u and v, so every method selects
locations whose two rows of the stacked POD modes go together. ``select_waypoints`` (or
``WaypointSelector(...).fit``) returns a :class:`Selection` with the error definition of
:mod:`dcs_gcs.sensing.problem`.
"""

from dcs_gcs.sensing.mask import KeepOut, allowed_candidates
from dcs_gcs.sensing.problem import SensingProblem
from dcs_gcs.sensing.selection import (
    DEFAULT_METHOD,
    METHODS,
    Selection,
    WaypointSelector,
    select_waypoints,
)

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "KeepOut",
    "Selection",
    "SensingProblem",
    "WaypointSelector",
    "allowed_candidates",
    "select_waypoints",
]
