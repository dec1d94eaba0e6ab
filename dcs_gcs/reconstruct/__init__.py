"""Whole-field reconstruction from measurements: static point sensors (``static``) and moving
sensors (``moving``) through a temporal model of the POD coefficients, chosen by the data
(:func:`fit_temporal_model`: the flow's own frequencies with their spectral mode shapes,
``spectral``; the harmonic model of a known period, ``harmonic``; persistence for records too
short for any frequency). ``diagnostics`` holds the warnings every report carries."""

from dcs_gcs.reconstruct.choose import CrossValidation, fit_temporal_model
from dcs_gcs.reconstruct.diagnostics import ModelWarning
from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import (
    KalmanReconstructor,
    MovingEstimate,
    ReconstructionReport,
    SampleError,
    reconstruct_batch,
)
from dcs_gcs.reconstruct.spectral import PersistenceModel, SpectralModel
from dcs_gcs.reconstruct.static import StaticReconstructor, error_maps, measure, relative_error
from dcs_gcs.reconstruct.temporal import SAMPLE_DT, TemporalModel

__all__ = [
    "SAMPLE_DT",
    "CrossValidation",
    "HarmonicModel",
    "KalmanReconstructor",
    "ModelWarning",
    "MovingEstimate",
    "PersistenceModel",
    "ReconstructionReport",
    "SampleError",
    "SpectralModel",
    "StaticReconstructor",
    "TemporalModel",
    "error_maps",
    "fit_temporal_model",
    "measure",
    "reconstruct_batch",
    "relative_error",
]
