"""Lattices and random points (Fig. 6a)."""

from __future__ import annotations

import logging

import numpy as np
import shapely.vectorized

from ...errors import InputError
from ...scene.geometry import Domain
from .base import _make_set, register_generator
from .particleset import H_FACTOR, ParticleSet

logger = logging.getLogger(__name__)


# ============================================================================================
# lattice and random
# ============================================================================================
@register_generator("lattice")
def lattice(
    domain: Domain,
    *,
    spacing: float,
    arrangement: str = "square",
    origin: tuple[float, float] | None = None,
    h_factor: float = H_FACTOR,
    tag_width: float = 0.75,
) -> ParticleSet:
    """A regular lattice clipped to the domain (Fig. 6a).

    Parameters
    ----------
    spacing : float
        Lattice spacing dx. A square lattice from the box's corner (no ``origin``) fits the
        bounding box: the spacings in x and y are its width and height over the nearest
        whole number of cells, so a rectangle is tiled exactly and its faces are where the
        cells end, for any spacing.
    arrangement : {"square", "hex"}
        Square lattice (cell centres ``origin + (i + 1/2, j + 1/2) dx``, volume dx²) or a
        hexagonal lattice (rows dx·√3/2 apart, alternate rows shifted by dx/2, volume
        √3/2·dx²).
    origin : (x0, y0), optional
        Lattice origin; the lower-left corner of the domain's bounding box by default.
    h_factor : float
        :math:`h = 1.3\\,dx` as in Section 3.
    tag_width : float
        Particles closer than ``tag_width·sqrt(V)`` to a boundary segment are tagged with it
        (0.75 selects the first row of a square lattice).
    """
    if not spacing > 0:
        raise InputError(f"lattice spacing must be positive, got {spacing!r}")
    if arrangement not in ("square", "hex"):
        raise InputError(f"lattice arrangement must be 'square' or 'hex', got {arrangement!r}")
    xmin, ymin, xmax, ymax = domain.bounds
    x0, y0 = (xmin, ymin) if origin is None else origin
    dy = spacing if arrangement == "square" else spacing * np.sqrt(3.0) / 2.0
    sx = spacing
    if arrangement == "square" and origin is None:
        # the cells tile the bounding box for any spacing (as the per-rank lattice of a
        # DomainScene, sphpetsc.sph.generators.parallel.lattice_local): spacing in x and in y
        # the box's width and height over round(width / spacing), round(height / spacing)
        sx = (xmax - xmin) / max(int(round((xmax - xmin) / spacing)), 1)
        dy = (ymax - ymin) / max(int(round((ymax - ymin) / spacing)), 1)
    i0, i1 = np.floor((xmin - x0) / sx) - 1, np.ceil((xmax - x0) / sx) + 1
    j0, j1 = np.floor((ymin - y0) / dy) - 1, np.ceil((ymax - y0) / dy) + 1
    ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="xy")
    shift = 0.5 if arrangement == "square" else np.where(jj.astype(int) % 2 == 0, 0.25, 0.75)
    pts = np.column_stack([(x0 + (ii + shift) * sx).ravel(),
                           (y0 + (jj + 0.5) * dy).ravel()])
    x, y = pts.T
    pts = pts[shapely.vectorized.contains(domain.shape, x, y)]
    if len(pts) == 0:
        raise InputError(f"lattice spacing {spacing} leaves no particle inside the domain")
    volumes = np.full(len(pts), sx * dy)
    h = np.full(len(pts), h_factor * max(sx, dy) if arrangement == "square" else
                h_factor * spacing)
    params = {"spacing": spacing, "arrangement": arrangement, "origin": [x0, y0],
              "h_factor": h_factor}
    logger.info("lattice: %d particles, dx = %g (%s)", len(pts), spacing, arrangement)
    return _make_set(domain, pts, volumes, h, "lattice", params, tag_width=tag_width)
