"""Flow sources: the FlowField interface, the analytic double gyre, gridded data files."""

from dcs_gcs.flow.base import Bounds, FlowField, Grid
from dcs_gcs.flow.double_gyre import DoubleGyre
from dcs_gcs.flow.gridded import MIN_SNAPSHOTS, GriddedFlow
from dcs_gcs.flow.io import BUILTIN_FLOWS, load_flow, load_netcdf, load_npz, save_npz
from dcs_gcs.flow.snapshots import Snapshots, sample

__all__ = [
    "BUILTIN_FLOWS",
    "MIN_SNAPSHOTS",
    "Bounds",
    "DoubleGyre",
    "FlowField",
    "Grid",
    "GriddedFlow",
    "Snapshots",
    "load_flow",
    "load_netcdf",
    "load_npz",
    "sample",
    "save_npz",
]
