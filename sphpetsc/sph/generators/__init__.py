"""Particle generators: lattices, random points, (weighted) Voronoi/Lloyd and boundary layers.

Implements the spatial discretisation of Section 3.4 of Lian et al. (2021): regular lattices
(Fig. 6a), the Voronoi particle system relaxed by Lloyd's algorithm (Table 2, Fig. 7, the
convergence error of eq. (61)) and its multi-resolution extension with points free to cross
sub-region borders (Fig. 8, Example 5 of Section 5.5); plus the layers of boundary particles
outside chosen boundary segments used by eq. (74) and prescribed-head boundaries.

Generators are chosen by name through a registry::

    pset = generate("voronoi", domain, n=10_000, seed=1)
    pset = generate("multires", domain, counts={"low": 2411, "mid": 3165, "top": 2246})
    pset = add_boundary_layers(pset, domain, ["bottom"])

Every generator returns a :class:`ParticleSet` (coordinates, volumes, smoothing lengths,
region ids, boundary tags), which saves to / loads from HDF5, exports to VTU/XDMF through
meshio and plots itself with matplotlib. :func:`quality` computes the figures of merit of a set
(neighbour counts, neighbouring-volume ratio, nearest-neighbour distance and the eq. (52)
operator error on :math:`f = x^2 + y^2`).
"""


from .base import (
    GENERATORS,
    H_RULES,
    UnknownGeneratorError,
    generate,
    register_generator,
    smoothing_lengths,
)
from .lattice import lattice
from .layers import add_boundary_layers
from .multires import multires
from .particleset import GhostParticles, ParticleSet
from .quality import ParticleQuality, quality, voronoi_neighbours
from .voronoi import VoronoiCells, clipped_voronoi, lloyd, lloyd_error, random_points, voronoi
from .voronoi3d import box_cells, lloyd_box

__all__ = [
    "GENERATORS",
    "H_RULES",
    "ParticleSet",
    "GhostParticles",
    "VoronoiCells",
    "ParticleQuality",
    "UnknownGeneratorError",
    "register_generator",
    "generate",
    "lattice",
    "random_points",
    "voronoi",
    "multires",
    "clipped_voronoi",
    "lloyd",
    "lloyd_error",
    "lloyd_box",
    "box_cells",
    "smoothing_lengths",
    "add_boundary_layers",
    "quality",
    "voronoi_neighbours",
]
