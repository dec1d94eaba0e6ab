"""Plans as MAVLink missions: items, the Plan -> mission conversion, QGC file formats.

- :mod:`.items`: :class:`MissionItem` (a MISSION_ITEM_INT), :class:`Mission`,
  :func:`plan_to_mission`, :func:`items_to_geodetic`, :func:`items_to_domain`,
  :func:`first_difference`.
- :mod:`.wire`: :func:`~.wire.to_wire` / :func:`~.wire.from_wire` (MISSION_ITEM_INT and
  MAVSDK's raw item), :func:`~.wire.to_legacy` / :func:`~.wire.from_message` (MISSION_ITEM).
- :mod:`.qgc_plan`: :func:`write_plan` / :func:`read_plan` (QGC ``.plan`` JSON).
- :mod:`.wpl`: :func:`write_wpl` / :func:`read_wpl` ("QGC WPL 110"), :func:`write_fence_wpl`.
- :mod:`.fence`: :class:`Fence` (the geofence: domain, keep-outs, land), :func:`build_fence`,
  :func:`check_mission` (:class:`FenceViolation` for a mission that crosses it).
- :class:`MissionFileError` (a :class:`~dcs_gcs.errors.SpecError`) for malformed files.

No network code here: the link lives in :mod:`dcs_gcs.link`.
"""

from dcs_gcs.mission.errors import MissionFileError
from dcs_gcs.mission.fence import Fence, FenceViolation, build_fence, check_mission
from dcs_gcs.mission.items import (
    MISSION_TYPES,
    Mission,
    MissionItem,
    first_difference,
    items_to_domain,
    items_to_geodetic,
    plan_to_mission,
)
from dcs_gcs.mission.qgc_plan import read_plan, write_plan
from dcs_gcs.mission.wpl import read_wpl, write_fence_wpl, write_wpl

__all__ = [
    "MISSION_TYPES",
    "Fence",
    "FenceViolation",
    "Mission",
    "MissionFileError",
    "MissionItem",
    "build_fence",
    "check_mission",
    "first_difference",
    "items_to_domain",
    "items_to_geodetic",
    "plan_to_mission",
    "read_plan",
    "read_wpl",
    "write_fence_wpl",
    "write_plan",
    "write_wpl",
]
