"""Flow sources: the FlowField interface, analytic flows (double gyre, multi-gyre,
quasi-periodic), gridded data files (.npz, NetCDF), snapshot matrices, measurements along a
path (FlowSamples, Track) and flow statistics (:mod:`dcs_gcs.flow.statistics`)."""

from dcs_gcs.flow.base import Bounds, FlowField, Grid
from dcs_gcs.flow.double_gyre import DoubleGyre
from dcs_gcs.flow.gridded import MIN_SNAPSHOTS, GriddedFlow
from dcs_gcs.flow.io import BUILTIN_FLOWS, load_flow, load_netcdf, load_npz, save_npz
from dcs_gcs.flow.masks import masked_boxes
from dcs_gcs.flow.measurements import FlowSamples, Track
from dcs_gcs.flow.multi_gyre import MultiGyre
from dcs_gcs.flow.quasi_periodic import QuasiPeriodicFlow
from dcs_gcs.flow.snapshots import Snapshots, sample

__all__ = [
    "BUILTIN_FLOWS",
    "MIN_SNAPSHOTS",
    "Bounds",
    "DoubleGyre",
    "FlowField",
    "FlowSamples",
    "Grid",
    "GriddedFlow",
    "MultiGyre",
    "QuasiPeriodicFlow",
    "Snapshots",
    "Track",
    "load_flow",
    "load_netcdf",
    "load_npz",
    "masked_boxes",
    "sample",
    "save_npz",
]
