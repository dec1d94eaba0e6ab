"""Flow sources: the FlowField interface, analytic flows (double gyre, multi-gyre), gridded
data files (.npz, NetCDF) and snapshot matrices."""

from dcs_gcs.flow.base import Bounds, FlowField, Grid
from dcs_gcs.flow.double_gyre import DoubleGyre
from dcs_gcs.flow.gridded import MIN_SNAPSHOTS, GriddedFlow
from dcs_gcs.flow.io import BUILTIN_FLOWS, load_flow, load_netcdf, load_npz, save_npz
from dcs_gcs.flow.multi_gyre import MultiGyre
from dcs_gcs.flow.snapshots import Snapshots, sample

__all__ = [
    "BUILTIN_FLOWS",
    "MIN_SNAPSHOTS",
    "Bounds",
    "DoubleGyre",
    "FlowField",
    "Grid",
    "GriddedFlow",
    "MultiGyre",
    "Snapshots",
    "load_flow",
    "load_netcdf",
    "load_npz",
    "sample",
    "save_npz",
]
