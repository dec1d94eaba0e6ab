"""Whole-field reconstruction from measurements: static point sensors (``static``) and moving
sensors (``moving``, through the harmonic model of ``harmonic``)."""

from dcs_gcs.reconstruct.static import StaticReconstructor, error_maps, measure, relative_error

__all__ = ["StaticReconstructor", "error_maps", "measure", "relative_error"]
