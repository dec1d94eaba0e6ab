"""Whole-field reconstruction from measurements: static point sensors (``static``) and moving
sensors (``moving``, through the harmonic model of ``harmonic``)."""

from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import (
    KalmanReconstructor,
    MovingEstimate,
    ReconstructionReport,
    SampleError,
    reconstruct_batch,
)
from dcs_gcs.reconstruct.static import StaticReconstructor, error_maps, measure, relative_error

__all__ = [
    "HarmonicModel",
    "KalmanReconstructor",
    "MovingEstimate",
    "ReconstructionReport",
    "SampleError",
    "StaticReconstructor",
    "error_maps",
    "measure",
    "reconstruct_batch",
    "relative_error",
]
