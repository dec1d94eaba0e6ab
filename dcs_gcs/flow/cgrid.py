"""Arakawa C-grid velocities (ROMS, NEMO) averaged to the cell centres (rho / T points).

On a C grid, ``u`` lives on the cells' east and west faces and ``v`` on their north and
south faces. A centre's velocity is the mean of its two faces; a centre with a face
missing (the grid's edge) is NaN, and a face on land (face mask 0: ROMS ``mask_u`` /
``mask_v``, or either neighbour of a centre mask ``mask_rho`` / ``tmask`` on land) counts as
a wall with zero normal flow, as ROMS and NEMO treat it. The averages are xarray
operations, so they stay lazy on dask-backed data.

Face alignment (:func:`face_offset`): with ``offset = 0`` face ``i`` is the east (north)
face of centre ``i`` (ROMS' full grids, where faces are one fewer than centres, NEMO, and
ROMS subsets cut with the same index ranges); with ``offset = 1`` face ``i`` is the west
(south) face of centre ``i``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from dcs_gcs.errors import FlowDataError


def face_offset(
    centre_lon: np.ndarray,
    centre_lat: np.ndarray,
    face_lon: np.ndarray | None,
    face_lat: np.ndarray | None,
    axis: int,
    where: str,
) -> int:
    """0 or 1 (see the module's docstring) from the first face's position, or 0 (the usual
    layouts) when the file has no face coordinates.

    ``axis`` is the centre arrays' axis the faces are staggered along (1: xi, 0: eta).
    """
    if face_lon is None or face_lat is None:
        return 0
    c0 = np.array([np.take(centre_lon, 0, axis)[0], np.take(centre_lat, 0, axis)[0]])
    c1 = np.array([np.take(centre_lon, 1, axis)[0], np.take(centre_lat, 1, axis)[0]])
    f0 = np.array([np.take(face_lon, 0, axis)[0], np.take(face_lat, 0, axis)[0]])
    step = np.linalg.norm(c1 - c0)
    candidates = {0: (c0 + c1) / 2, 1: c0 - (c1 - c0) / 2}
    dist = {k: np.linalg.norm(f0 - p) for k, p in candidates.items()}
    best = min(dist, key=dist.get)
    if not dist[best] <= 0.25 * step:
        raise FlowDataError(
            f"{where}: the first velocity face does not lie halfway between two centres "
            f"(nearest by {dist[best] / step:.2f} of a cell); not a C grid this loader reads"
        )
    return best


def face_mask_from_centres(centre_mask: np.ndarray, axis: int, n_faces: int, offset: int):
    """Face water mask ``(..., n_faces, ...)`` from a 2-D centre mask: water where both
    centres beside the face are (face ``i`` lies between centres ``i - offset`` and
    ``i - offset + 1``)."""
    m = np.asarray(centre_mask, dtype=bool)
    n = m.shape[axis]
    west = np.arange(n_faces) - offset
    inside = (west >= 0) & (west + 1 <= n - 1)
    lo = np.clip(west, 0, n - 1)
    hi = np.clip(west + 1, 0, n - 1)
    both = np.take(m, lo, axis) & np.take(m, hi, axis)
    shape = [1, 1]
    shape[axis] = n_faces
    return both & inside.reshape(shape)


def to_centres(
    faces: xr.DataArray,
    face_dim: str,
    centre_dim: str,
    n_centres: int,
    offset: int,
    face_mask: xr.DataArray | np.ndarray | None = None,
) -> xr.DataArray:
    """Mean of each centre's two faces along ``face_dim`` -> a variable along ``centre_dim``.

    ``faces`` may hold zeros or NaN on land faces: where ``face_mask`` is 0 they read as
    zero (a wall). Centres with a face beyond the data are NaN.
    """
    if face_mask is not None:
        mask = face_mask
        if not isinstance(mask, xr.DataArray):
            mask = xr.DataArray(np.asarray(mask), dims=faces.dims[-2:])
        faces = faces.where(mask.astype(bool), 0.0)
    n_faces = faces.sizes[face_dim]
    east = np.arange(n_centres) + offset
    west = east - 1
    ok = (west >= 0) & (east < n_faces)
    take = {
        side: xr.DataArray(np.clip(index, 0, n_faces - 1), dims=centre_dim)
        for side, index in (("east", east), ("west", west))
    }
    mean = 0.5 * (faces.isel({face_dim: take["east"]}) + faces.isel({face_dim: take["west"]}))
    return mean.where(xr.DataArray(ok, dims=centre_dim))
