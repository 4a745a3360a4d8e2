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

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import shapely.vectorized
from scipy.ndimage import distance_transform_edt, gaussian_filter
from scipy.interpolate import RegularGridInterpolator
from scipy.spatial import Delaunay, cKDTree
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from .errors import InputError
from .geometry import Domain, GeometryError, _lines, _polygons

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
    "smoothing_lengths",
    "add_boundary_layers",
    "quality",
    "voronoi_neighbours",
]

logger = logging.getLogger(__name__)

#: Paper's smoothing-length factor, :math:`h = 1.3 \sqrt{V}` (Section 3.4) and :math:`h = 1.3 dx`.
H_FACTOR = 1.3


# ============================================================================================
# the particle set
# ============================================================================================
@dataclass(frozen=True)
class GhostParticles:
    """Boundary particles outside the domain, each linked to its nearest real particle.

    Attributes
    ----------
    points : (G, 2) array
    volumes, h : (G,) arrays
        ``volumes`` is the layer spacing squared; ``h`` is the linked particle's h.
    layer : (G,) int array
        1 for the layer nearest the boundary (offset 0.5·dx), 2, 3, ...
    link : (G,) int array
        Index of the nearest real particle (the particle *k* of eq. (74)).
    tag : (G,) int array
        Index into ``ParticleSet.boundary_names`` of the segment the layer belongs to.
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray
    layer: np.ndarray
    link: np.ndarray
    tag: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class ParticleSet:
    """A generated set of SPH particles.

    Attributes
    ----------
    points : (N, 2) array
        Particle coordinates.
    volumes : (N,) array
        Particle volumes (areas in 2D): lattice cell areas or clipped Voronoi cell areas.
    h : (N,) array
        Smoothing lengths (pairs use :math:`h_{ij} = (h_i + h_j)/2`).
    region_ids : (N,) int array
        Index into ``region_names`` (-1: in no region).
    boundary_tags : (N,) int64 array
        Bit k set ↔ the particle lies on boundary segment ``boundary_names[k]``.
    region_names, boundary_names : tuple of str
    generator : str
        Registry name of the generator that made the set.
    params : dict
        The generator's parameters and diagnostics (JSON-serialisable).
    convergence : (K,) array
        Lloyd convergence error eq. (61), one entry per Voronoi diagram (empty otherwise).
    cell_vertices : (M, 2) array or None
        Voronoi cell outlines for plotting: vertices of cell i are
        ``cell_vertices[cell_offsets[i]:cell_offsets[i + 1]]`` (largest part of a cut cell).
    cell_offsets : (N + 1,) int array or None
    ghosts : GhostParticles or None
        Boundary-particle layers (:func:`add_boundary_layers`).
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray
    region_ids: np.ndarray
    boundary_tags: np.ndarray
    region_names: tuple[str, ...]
    boundary_names: tuple[str, ...]
    generator: str
    params: dict[str, Any] = field(default_factory=dict)
    convergence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cell_vertices: np.ndarray | None = None
    cell_offsets: np.ndarray | None = None
    ghosts: GhostParticles | None = None

    def __len__(self) -> int:
        return len(self.points)

    def __post_init__(self) -> None:
        n = len(self.points)
        for name in ("volumes", "h", "region_ids", "boundary_tags"):
            if len(getattr(self, name)) != n:
                raise InputError(f"ParticleSet.{name} has {len(getattr(self, name))} entries, "
                                 f"points has {n}")

    # ----- selection --------------------------------------------------------------------
    def tagged(self, name: str) -> np.ndarray:
        """Indices of the particles on boundary segment ``name``."""
        if name not in self.boundary_names:
            raise GeometryError(f"unknown boundary segment {name!r}; segments: "
                                f"{', '.join(self.boundary_names) or '(none)'}")
        bit = np.int64(1) << self.boundary_names.index(name)
        return np.flatnonzero(self.boundary_tags & bit)

    # ----- HDF5 -------------------------------------------------------------------------
    def save_hdf5(self, path: str | Path) -> None:
        """Write the set to an HDF5 file (datasets + JSON attributes); see :meth:`load_hdf5`."""
        import h5py

        with h5py.File(path, "w") as f:
            for name in ("points", "volumes", "h", "region_ids", "boundary_tags", "convergence"):
                f.create_dataset(name, data=getattr(self, name))
            if self.cell_vertices is not None:
                f.create_dataset("cell_vertices", data=self.cell_vertices)
                f.create_dataset("cell_offsets", data=self.cell_offsets)
            f.attrs["region_names"] = json.dumps(list(self.region_names))
            f.attrs["boundary_names"] = json.dumps(list(self.boundary_names))
            f.attrs["generator"] = self.generator
            f.attrs["params"] = json.dumps(self.params)
            f.attrs["format"] = "sphpetsc.ParticleSet/1"
            if self.ghosts is not None:
                g = f.create_group("ghosts")
                for name, value in asdict(self.ghosts).items():
                    g.create_dataset(name, data=value)

    @classmethod
    def load_hdf5(cls, path: str | Path) -> "ParticleSet":
        """Read a set written by :meth:`save_hdf5`."""
        import h5py

        with h5py.File(path, "r") as f:
            data = {name: f[name][...] for name in
                    ("points", "volumes", "h", "region_ids", "boundary_tags", "convergence")}
            if "cell_vertices" in f:
                data["cell_vertices"] = f["cell_vertices"][...]
                data["cell_offsets"] = f["cell_offsets"][...]
            ghosts = None
            if "ghosts" in f:
                ghosts = GhostParticles(**{k: f["ghosts"][k][...] for k in f["ghosts"]})
            return cls(
                **data,
                region_names=tuple(json.loads(f.attrs["region_names"])),
                boundary_names=tuple(json.loads(f.attrs["boundary_names"])),
                generator=str(f.attrs["generator"]),
                params=json.loads(f.attrs["params"]),
                ghosts=ghosts,
            )

    # ----- ParaView ---------------------------------------------------------------------
    def to_meshio(self, *, with_ghosts: bool = True):
        """A meshio point cloud (``vertex`` cells) with volume, h, region, tags and kind.

        Ghost particles (kind 1) follow the real ones (kind 0); ``link`` is -1 for real
        particles and the linked real particle for ghosts.
        """
        import meshio

        g = self.ghosts if with_ghosts and self.ghosts is not None else None
        ng = 0 if g is None else len(g)
        pts = self.points if g is None else np.concatenate([self.points, g.points])
        xyz = np.column_stack([pts, np.zeros(len(pts))])
        cat = (lambda a, b: a) if g is None else np.concatenate

        def both(real, ghost):
            return real if g is None else cat([real, ghost])

        point_data = {
            "volume": both(self.volumes, None if g is None else g.volumes),
            "h": both(self.h, None if g is None else g.h),
            "region_id": both(self.region_ids, None if g is None else np.full(ng, -1, np.int32)),
            "boundary_tags": both(self.boundary_tags,
                                  None if g is None else (np.int64(1) << g.tag.astype(np.int64))),
            "kind": np.concatenate([np.zeros(len(self), np.int32), np.ones(ng, np.int32)]),
            "layer": both(np.zeros(len(self), np.int32),
                          None if g is None else g.layer.astype(np.int32)),
            "link": both(np.full(len(self), -1, np.int64),
                         None if g is None else g.link.astype(np.int64)),
        }
        cells = [("vertex", np.arange(len(pts))[:, None])]
        return meshio.Mesh(xyz, cells, point_data=point_data)

    def write(self, path: str | Path) -> None:
        """Write the point cloud for ParaView; the format follows the suffix (.vtu, .xdmf)."""
        self.to_meshio().write(str(path))

    # ----- pictures ---------------------------------------------------------------------
    def plot(self, ax=None, *, color_by: str = "region", show_cells: bool = True,
             show_points: bool = True, show_ghosts: bool = True, domain: Domain | None = None):
        """Draw particles (and Voronoi cells if stored) with matplotlib; returns the axes.

        Parameters
        ----------
        color_by : {"region", "volume"}
        domain : Domain, optional
            Its outline is drawn when given.
        """
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection

        if color_by not in ("region", "volume"):
            raise InputError(f"color_by must be 'region' or 'volume', got {color_by!r}")
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 5))
        values = self.region_ids.astype(float) if color_by == "region" else self.volumes
        cmap = "tab10" if color_by == "region" else "viridis"
        if show_cells and self.cell_vertices is not None:
            polys = np.split(self.cell_vertices, self.cell_offsets[1:-1])
            pc = PolyCollection(polys, array=values, cmap=cmap, edgecolors="k",
                                linewidths=0.2 if len(self) < 20_000 else 0.05)
            ax.add_collection(pc)
            if color_by == "volume":
                ax.figure.colorbar(pc, ax=ax, label="Voronoi cell volume")
        if show_points:
            size = max(0.05, min(4.0, 4000.0 / len(self)))
            ax.scatter(*self.points.T, s=size, c="k" if show_cells else values,
                       cmap=None if show_cells else cmap, linewidths=0)
        if show_ghosts and self.ghosts is not None:
            ax.scatter(*self.ghosts.points.T, s=max(0.05, min(6.0, 6000.0 / len(self))),
                       c=self.ghosts.layer, cmap="autumn", marker="x", linewidths=0.5)
        if domain is not None:
            for line in domain.boundary_lines:
                ax.plot(*np.asarray(line.coords).T, "k-", lw=0.8)
        ax.set_aspect("equal")
        ax.autoscale_view()
        return ax


# ============================================================================================
# registry
# ============================================================================================
GENERATORS: dict[str, Callable[..., ParticleSet]] = {}


class UnknownGeneratorError(InputError, KeyError):
    """A generator name that is not registered; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def register_generator(name: str) -> Callable[[Callable[..., ParticleSet]], Callable[..., ParticleSet]]:
    """Decorator adding a generator ``f(domain, **params) -> ParticleSet`` under ``name``."""

    def deco(func: Callable[..., ParticleSet]) -> Callable[..., ParticleSet]:
        if name in GENERATORS:
            raise ValueError(f"generator {name!r} registered twice")
        GENERATORS[name] = func
        return func

    return deco


def generate(name: str, domain: Domain, **params: Any) -> ParticleSet:
    """Fill ``domain`` with the generator registered as ``name`` (see :data:`GENERATORS`)."""
    try:
        func = GENERATORS[name]
    except KeyError:
        raise UnknownGeneratorError(
            f"unknown particle generator {name!r}; valid generators: {', '.join(sorted(GENERATORS))}"
        ) from None
    return func(domain, **params)


# ============================================================================================
# smoothing lengths and tags
# ============================================================================================
#: Smoothing-length rules, see :func:`smoothing_lengths`.
H_RULES = ("global", "region", "neighbours")


def smoothing_lengths(
    volumes: np.ndarray,
    *,
    rule: str = "global",
    region_ids: np.ndarray | None = None,
    neighbour_pairs: np.ndarray | None = None,
    factor: float = H_FACTOR,
) -> np.ndarray:
    """Smoothing lengths from particle volumes, :math:`h = 1.3 \\sqrt{V_{max}}` (Section 3.4).

    Parameters
    ----------
    volumes : (N,) array
    rule : {"global", "region", "neighbours"}
        ``"global"``: :math:`h = 1.3\\sqrt{\\max_j V_j}` for every particle (Fig. 7).
        ``"region"``: the maximum is taken per sub-region (the paper's multi-resolution rule,
        Fig. 8 and Example 5).
        ``"neighbours"``: :math:`h_i = 1.3\\sqrt{\\max(V_i, \\max_{j \\in \\mathcal{N}_i} V_j)}`
        over the Voronoi neighbours of i, a per-particle alternative for strongly graded sets
        that avoids the jump of the region rule at sub-region borders.
    region_ids : (N,) int array
        Required for ``"region"``.
    neighbour_pairs : (P, 2) int array
        Voronoi neighbour pairs (both directions implied); required for ``"neighbours"``.
    factor : float
        1.3 in the paper.
    """
    volumes = np.asarray(volumes, dtype=float)
    if rule == "global":
        return np.full(len(volumes), factor * np.sqrt(volumes.max()))
    if rule == "region":
        if region_ids is None:
            raise InputError("smoothing-length rule 'region' needs region_ids")
        ids = np.asarray(region_ids)
        vmax = np.zeros(ids.max() + 2)
        np.maximum.at(vmax, ids + 1, volumes)
        return factor * np.sqrt(vmax[ids + 1])
    if rule == "neighbours":
        if neighbour_pairs is None:
            raise InputError("smoothing-length rule 'neighbours' needs neighbour_pairs")
        vmax = volumes.copy()
        p = np.asarray(neighbour_pairs)
        np.maximum.at(vmax, p[:, 0], volumes[p[:, 1]])
        np.maximum.at(vmax, p[:, 1], volumes[p[:, 0]])
        return factor * np.sqrt(vmax)
    raise InputError(f"unknown smoothing-length rule {rule!r}; valid rules: {', '.join(H_RULES)}")


def _make_set(domain: Domain, points: np.ndarray, volumes: np.ndarray, h: np.ndarray,
              generator: str, params: dict, *, tag_width: float, **extra: Any) -> ParticleSet:
    """Assemble a :class:`ParticleSet`: region ids and boundary tags from the domain."""
    region_ids = domain.region_ids(points)
    unassigned = int(np.count_nonzero(region_ids < 0))
    if unassigned:
        logger.warning("%s: %d particles lie in no region (region id -1)", generator, unassigned)
    tags = domain.boundary_tags(points, tag_width * np.sqrt(volumes))
    return ParticleSet(
        points=points, volumes=volumes, h=h, region_ids=region_ids, boundary_tags=tags,
        region_names=domain.region_names, boundary_names=domain.boundary_names,
        generator=generator, params=params, **extra,
    )


def _positive_int(value: Any, what: str) -> int:
    if int(value) != value or int(value) <= 0:
        raise InputError(f"{what} must be a positive integer, got {value!r}")
    return int(value)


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
        Lattice spacing dx.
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
    i0, i1 = np.floor((xmin - x0) / spacing) - 1, np.ceil((xmax - x0) / spacing) + 1
    j0, j1 = np.floor((ymin - y0) / dy) - 1, np.ceil((ymax - y0) / dy) + 1
    ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="xy")
    shift = 0.5 if arrangement == "square" else np.where(jj.astype(int) % 2 == 0, 0.25, 0.75)
    pts = np.column_stack([(x0 + (ii + shift) * spacing).ravel(),
                           (y0 + (jj + 0.5) * dy).ravel()])
    x, y = pts.T
    pts = pts[shapely.vectorized.contains(domain.shape, x, y)]
    if len(pts) == 0:
        raise InputError(f"lattice spacing {spacing} leaves no particle inside the domain")
    volumes = np.full(len(pts), spacing * dy)
    h = np.full(len(pts), h_factor * spacing)
    params = {"spacing": spacing, "arrangement": arrangement, "origin": [x0, y0],
              "h_factor": h_factor}
    logger.info("lattice: %d particles, dx = %g (%s)", len(pts), spacing, arrangement)
    return _make_set(domain, pts, volumes, h, "lattice", params, tag_width=tag_width)


def _sample_uniform(region_shape, n: int, rng: np.random.Generator,
                    accept: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """``n`` uniform random points in a shapely polygon by rejection from its bounding box."""
    xmin, ymin, xmax, ymax = region_shape.bounds
    out: list[np.ndarray] = []
    have = 0
    frac = max(region_shape.area / ((xmax - xmin) * (ymax - ymin)), 1e-3)
    while have < n:
        m = int(1.2 * (n - have) / frac) + 16
        p = rng.uniform((xmin, ymin), (xmax, ymax), size=(m, 2))
        keep = shapely.vectorized.contains(region_shape, p[:, 0], p[:, 1])
        if accept is not None:
            keep &= accept(p)
        out.append(p[keep])
        have += int(keep.sum())
    return np.concatenate(out)[:n]


@register_generator("random")
def random_points(
    domain: Domain,
    *,
    n: int,
    seed: int = 0,
    h_rule: str = "global",
    h_factor: float = H_FACTOR,
    tag_width: float = 0.75,
) -> ParticleSet:
    """Uniformly random points in the domain with their clipped Voronoi volumes (Fig. 7a).

    Parameters
    ----------
    n : int
        Number of particles (> 0).
    seed : int
        Seed of :func:`numpy.random.default_rng`; the same seed gives the same set.
    h_rule : str
        See :func:`smoothing_lengths`.
    """
    n = _positive_int(n, "random: point count n")
    rng = np.random.default_rng(seed)
    pts = _sample_uniform(domain.shape, n, rng)
    cells = clipped_voronoi(pts, domain)
    h = smoothing_lengths(cells.areas, rule=h_rule, region_ids=domain.region_ids(pts),
                          neighbour_pairs=cells.neighbour_pairs, factor=h_factor)
    params = {"n": n, "seed": seed, "h_rule": h_rule, "h_factor": h_factor}
    vertices, offsets = cells.outlines()
    return _make_set(domain, pts, cells.areas, h, "random", params, tag_width=tag_width,
                     cell_vertices=vertices, cell_offsets=offsets)


# ============================================================================================
# clipped Voronoi cells
# ============================================================================================
@dataclass
class VoronoiCells:
    """Voronoi cells of a point set clipped to a domain.

    Attributes
    ----------
    areas : (N,) array
        Cell areas :math:`V_j` (they sum to the domain area).
    centroids : (N,) array
        Area centroids, or density-weighted centroids
        :math:`\\int_{V_j} \\rho\\,\\mathbf{x}\\,dA / \\int_{V_j} \\rho\\,dA` when a density is given.
    n_cut : int
        Number of cells clipped with shapely (the rest were exact from mirroring).
    """

    areas: np.ndarray
    centroids: np.ndarray
    n_cut: int
    _points: np.ndarray
    _domain: Domain
    _simplices: np.ndarray
    _convex_vertices: np.ndarray
    _convex_offsets: np.ndarray
    _cut_outlines: dict[int, np.ndarray]

    @property
    def neighbour_pairs(self) -> np.ndarray:
        """(P, 2) pairs i < j of Voronoi neighbours (Delaunay edges between real points).

        Edges whose midpoint lies outside the domain (across a re-entrant corner) are dropped.
        """
        n = len(self.areas)
        s = self._simplices
        e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
        e = np.sort(e[(e[:, 0] < n) & (e[:, 1] < n)], axis=1)
        key = np.unique(e[:, 0] * n + e[:, 1])
        pairs = np.column_stack([key // n, key % n])
        if not self._domain.is_convex:
            mid = 0.5 * (self._points[pairs[:, 0]] + self._points[pairs[:, 1]])
            pairs = pairs[self._domain.contains(mid)]
        return pairs

    def outlines(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell outlines as flat (vertices, offsets); for cut cells the largest part."""
        lengths = np.diff(self._convex_offsets)
        pieces = np.split(self._convex_vertices, self._convex_offsets[1:-1])
        for i, ring in self._cut_outlines.items():
            pieces[i] = ring
            lengths[i] = len(ring)
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        return np.concatenate(pieces), offsets


def _mirror_points(points: np.ndarray, hull: Polygon, radius: np.ndarray) -> np.ndarray:
    """Reflections of the points closer than ``radius`` to each convex-hull edge.

    The reflection q' of q across a supporting line of the convex hull is never closer than
    q to any point of the hull, so the mirrors bound the boundary cells exactly at the hull
    edges without stealing any part of the domain.
    """
    ring = np.asarray(orient(hull, sign=1.0).exterior.coords)
    out = []
    for a, b in zip(ring[:-1], ring[1:]):
        t = b - a
        length = np.hypot(*t)
        t = t / length
        normal = np.array([t[1], -t[0]])  # outward for a CCW ring
        rel = points - a
        depth = -(rel @ normal)  # >= 0 inside
        along = rel @ t
        sel = (depth < radius) & (along > -radius) & (along < length + radius)
        out.append(points[sel] + 2.0 * depth[sel, None] * normal)
    return np.concatenate(out) if out else np.zeros((0, 2))


def _circumcentres(tri: np.ndarray) -> np.ndarray:
    """Circumcentres of triangles given as a (T, 3, 2) array."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ba, ca = b - a, c - a
    d = 2.0 * (ba[:, 0] * ca[:, 1] - ba[:, 1] * ca[:, 0])
    b2, c2 = np.sum(ba**2, axis=1), np.sum(ca**2, axis=1)
    ux = (ca[:, 1] * b2 - ba[:, 1] * c2) / d
    uy = (ba[:, 0] * c2 - ca[:, 0] * b2) / d
    return a + np.column_stack([ux, uy])


def _fan_moments(cell: np.ndarray, gen: np.ndarray, a: np.ndarray, b: np.ndarray, n: int,
                 density: Callable[[np.ndarray], np.ndarray] | None):
    """Area, area centroid and density moments of cells given as oriented edge lists.

    Each edge ``a → b`` of cell ``c`` (generator ``g``) contributes the signed triangle
    ``(g, a, b)``; the signs make this exact for non-convex and multi-part cells. Density
    moments use the 3-point edge-midpoint rule on every triangle (exact for quadratic ρ).
    """
    ga, gb = a - gen, b - gen
    tri = 0.5 * (ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0])
    areas = np.bincount(cell, tri, n)
    tc = (gen + a + b) / 3.0
    cx = np.bincount(cell, tri * tc[:, 0], n) / areas
    cy = np.bincount(cell, tri * tc[:, 1], n) / areas
    if density is None:
        return areas, np.column_stack([cx, cy])
    mids = (0.5 * (gen + a), 0.5 * (a + b), 0.5 * (b + gen))
    rho = [density(m) for m in mids]
    mass = np.bincount(cell, tri * (rho[0] + rho[1] + rho[2]) / 3.0, n)
    mx = sum(np.bincount(cell, tri * r * m[:, 0] / 3.0, n) for r, m in zip(rho, mids))
    my = sum(np.bincount(cell, tri * r * m[:, 1] / 3.0, n) for r, m in zip(rho, mids))
    return areas, np.column_stack([mx / mass, my / mass])


def clipped_voronoi(
    points: np.ndarray,
    domain: Domain,
    *,
    density: Callable[[np.ndarray], np.ndarray] | None = None,
    mirror_radius: np.ndarray | float | None = None,
) -> VoronoiCells:
    """Voronoi cells of ``points`` clipped to ``domain``: areas and (weighted) centroids.

    Parameters
    ----------
    points : (N, 2) array
        Generators, all inside the domain.
    domain : Domain
    density : callable, optional
        ``density((M, 2) points) -> (M,)`` weight ρ for the weighted centroids used by the
        multi-resolution relaxation.
    mirror_radius : float or (N,) array, optional
        Points closer than this to a convex-hull edge are mirrored across it
        (default 3·sqrt(area/N)).

    Notes
    -----
    The fast route: scipy's Delaunay triangulation (Voronoi vertices are its circumcentres) of
    the points, their mirrors across the edges of
    the domain's convex hull and a far ring of 32 auxiliary points (so every real cell is
    bounded). Cells with a vertex outside the domain, and (for non-convex domains) cells
    containing a point of a boundary edge that is not on the hull, are intersected with the
    domain polygon by shapely; all other cells are exact as they are. Areas and centroids
    of all cells then come from one vectorised pass over signed fan triangles.
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n < 3:
        raise InputError(f"clipped_voronoi: need at least 3 points, got {n}")
    spacing = np.sqrt(domain.area / n)
    radius = 3.0 * spacing if mirror_radius is None else mirror_radius
    mirrors = _mirror_points(points, domain.hull, np.broadcast_to(radius, (n,)))
    centre = np.array(domain.hull.centroid.coords[0])
    phi = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
    far = centre + 3.0 * domain.diameter * np.column_stack([np.cos(phi), np.sin(phi)])
    allpts = np.concatenate([points, mirrors, far])
    tri = Delaunay(allpts)
    simp = tri.simplices
    # Voronoi vertices are the circumcentres of the Delaunay triangles; the cell of a real
    # point is the fan of circumcentres of its triangles, ordered by angle around the point.
    circ = _circumcentres(allpts[simp])
    owner = simp.ravel()
    real = owner < n
    cell = owner[real]
    verts = circ[np.repeat(np.arange(len(simp)), 3)[real]]
    angle = np.arctan2(verts[:, 1] - points[cell, 1], verts[:, 0] - points[cell, 0])
    order = np.lexsort((angle, cell))
    cell = cell[order]
    verts = verts[order]
    lengths = np.bincount(cell, minlength=n)
    if (lengths < 3).any():  # cannot happen with the far ring, but never continue with garbage
        raise RuntimeError("clipped_voronoi: degenerate cell for a point inside the domain")
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    nxt = np.arange(len(verts)) + 1
    nxt[offsets[1:] - 1] = offsets[:-1]

    # which cells leave the domain?
    tol = 1e-9 * domain.diameter
    outside = np.zeros(len(verts), dtype=bool)
    hull_ring = np.asarray(orient(domain.hull, sign=1.0).exterior.coords)
    for a, b in zip(hull_ring[:-1], hull_ring[1:]):
        t = (b - a) / np.hypot(*(b - a))
        outside |= (verts - a) @ np.array([t[1], -t[0]]) > tol
    if not domain.is_convex:
        check = np.flatnonzero(~outside)
        inside = shapely.vectorized.contains(domain.shape, verts[check, 0], verts[check, 1])
        doubt = check[~inside]
        outside[doubt[domain.distance_to_boundary(verts[doubt]) > tol]] = True
    cut = np.zeros(n, dtype=bool)
    cut[cell[outside]] = True
    if not domain.is_convex:
        cut[_cells_on_inner_edges(points, domain, spacing)] = True

    keep = ~cut[cell]
    e_cell = cell[keep]
    e_a, e_b = verts[keep], verts[nxt][keep]
    cut_ids = np.flatnonzero(cut)
    cut_outlines: dict[int, np.ndarray] = {}
    extra_cell, extra_a, extra_b = [], [], []
    for i in cut_ids:
        poly = Polygon(verts[offsets[i]:offsets[i + 1]]).intersection(domain.shape)
        parts = [orient(p, sign=1.0) for p in _polygons(poly)]
        if not parts:
            raise RuntimeError(f"clipped_voronoi: cell of point {i} at {points[i]} has no area "
                               "inside the domain (is the point outside?)")
        for p in parts:
            for ring in (p.exterior, *p.interiors):
                c = np.asarray(ring.coords)
                extra_a.append(c[:-1])
                extra_b.append(c[1:])
                extra_cell.append(np.full(len(c) - 1, i))
        cut_outlines[int(i)] = np.asarray(max(parts, key=lambda p: p.area).exterior.coords)[:-1]
    if cut_ids.size:
        e_cell = np.concatenate([e_cell, *extra_cell])
        e_a = np.concatenate([e_a, *extra_a])
        e_b = np.concatenate([e_b, *extra_b])
    areas, centroids = _fan_moments(e_cell, points[e_cell], e_a, e_b, n, density)

    return VoronoiCells(areas=areas, centroids=centroids, n_cut=int(cut_ids.size),
                        _points=points, _domain=domain, _simplices=simp,
                        _convex_vertices=verts,
                        _convex_offsets=offsets, _cut_outlines=cut_outlines)


def _cells_on_inner_edges(points: np.ndarray, domain: Domain, spacing: float) -> np.ndarray:
    """Points whose cells contain a sample of a boundary edge that is not on the convex hull.

    Samples every ``spacing/8`` plus the edge end points; the owner of a boundary point is
    its nearest generator.
    """
    hull_ring = domain.hull.exterior
    tol = 1e-9 * domain.diameter
    samples = []
    for a, b in zip(domain.edge_start, domain.edge_end):
        if all(hull_ring.distance(Point(p)) <= tol for p in (a, 0.5 * (a + b), b)):
            continue
        m = int(np.ceil(np.hypot(*(b - a)) / (spacing / 8.0))) + 1
        s = np.linspace(0.0, 1.0, m)[:, None]
        samples.append(a + s * (b - a))
    if not samples:
        return np.zeros(0, dtype=np.int64)
    _, owner = cKDTree(points).query(np.concatenate(samples))
    return np.unique(owner)


# ============================================================================================
# Lloyd relaxation (Table 2)
# ============================================================================================
def lloyd_error(volumes: np.ndarray, points: np.ndarray, centres: np.ndarray) -> float:
    """Convergence error of Lloyd's algorithm, eq. (61).

    .. math::
        E_r = \\frac{N}{|\\mathbf{V}_j^{total}|^{1.5}}
              \\left( \\sum_{j=1}^N \\|\\mathbf{V}_j\\|^2
              \\left| \\mathbf{x}_{j(k)} - \\mathbf{x}^c_{j(k)} \\right|^2 \\right)^{0.5}

    with :math:`V^{total} = \\sum_j V_j`. For equal cells this is the rms distance between
    generators and centres divided by the mean spacing :math:`\\sqrt{V^{total}/N}`.
    """
    v = np.asarray(volumes, dtype=float)
    d2 = np.sum((np.asarray(points) - np.asarray(centres)) ** 2, axis=1)
    return float(len(v) / v.sum() ** 1.5 * np.sqrt(np.sum(v**2 * d2)))


def lloyd(
    points: np.ndarray,
    domain: Domain,
    *,
    max_iter: int = 15,
    tol: float = 1e-3,
    density: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, VoronoiCells, np.ndarray]:
    """Lloyd's algorithm as in Table 2, with the area (or density-weighted) centroid.

    Repeats: build the clipped Voronoi diagram of :math:`\\mathbf{x}_{j(k)}`, compute the
    centres :math:`\\mathbf{x}^c_{j(k)}` and the error :math:`E_r` of eq. (61); stop when
    :math:`E_r \\le \\varepsilon_{tol}` or after ``max_iter`` updates, else move every
    generator to its centre.

    Returns
    -------
    points : (N, 2) array
        Final generators.
    cells : VoronoiCells
        The diagram of the final generators (its areas are the particle volumes).
    history : (K,) array
        :math:`E_r` of each diagram, K ≤ max_iter + 1.

    Notes
    -----
    Table 2 takes the centre as the vertex average :math:`\\sum \\mathbf{x}_{v_j} / N_j`. We use
    the true area centroid of the clipped cell instead: the vertex average is biased towards
    the side of a cell where vertices crowd (short edges, and the extra vertices a boundary
    cut adds), so its fixed point is not a centroidal Voronoi tessellation and the iteration
    need not reduce Lloyd's energy; the area centroid is the minimiser of that energy per
    cell, so the relaxation converges to a CVT (Du, Faber & Gunzburger 1999, ref. [80]).
    With a density ρ the centre is :math:`\\int \\rho \\mathbf{x} dA / \\int \\rho dA`
    (weighted Voronoi tessellation). A centre that falls outside a non-convex domain (a cell
    wrapped around a re-entrant corner) leaves its generator where it was.
    """
    x = np.array(points, dtype=float)
    history: list[float] = []
    k = 0
    radius = None
    while True:
        cells = clipped_voronoi(x, domain, density=density, mirror_radius=radius)
        err = lloyd_error(cells.areas, x, cells.centroids)
        history.append(err)
        logger.debug("lloyd: iteration %d, E_r = %.4e, %d cut cells", k, err, cells.n_cut)
        if err <= tol or k >= max_iter:
            break
        new = cells.centroids
        if not domain.is_convex:
            bad = ~domain.contains(new)
            new[bad] = x[bad]
        x = new
        radius = 3.0 * np.sqrt(cells.areas)
        k += 1
    return x, cells, np.asarray(history)


@register_generator("voronoi")
def voronoi(
    domain: Domain,
    *,
    n: int,
    seed: int = 0,
    max_iter: int = 15,
    tol: float = 1e-3,
    h_rule: str = "global",
    h_factor: float = H_FACTOR,
    tag_width: float = 0.75,
) -> ParticleSet:
    """Voronoi particles relaxed by Lloyd's algorithm from a random start (Table 2, Fig. 7).

    Parameters
    ----------
    n : int
        Number of particles (> 0).
    seed : int
        Seed of the random start.
    max_iter, tol : int, float
        M and :math:`\\varepsilon_{tol}` of Table 2 (on eq. (61)).
    h_rule : str
        See :func:`smoothing_lengths`; the paper's choice is ``"global"``,
        :math:`h = 1.3\\sqrt{V_{max}}`.
    """
    n = _positive_int(n, "voronoi: point count n")
    rng = np.random.default_rng(seed)
    start = _sample_uniform(domain.shape, n, rng)
    pts, cells, history = lloyd(start, domain, max_iter=max_iter, tol=tol)
    h = smoothing_lengths(cells.areas, rule=h_rule, region_ids=domain.region_ids(pts),
                          neighbour_pairs=cells.neighbour_pairs, factor=h_factor)
    params = {"n": n, "seed": seed, "max_iter": max_iter, "tol": tol, "h_rule": h_rule,
              "h_factor": h_factor, "iterations": len(history) - 1}
    vertices, offsets = cells.outlines()
    logger.info("voronoi: %d particles, %d Lloyd iterations, E_r %.3e -> %.3e", n,
                len(history) - 1, history[0], history[-1])
    return _make_set(domain, pts, cells.areas, h, "voronoi", params, tag_width=tag_width,
                     convergence=history, cell_vertices=vertices, cell_offsets=offsets)


# ============================================================================================
# multi-resolution (Fig. 8, Example 5)
# ============================================================================================
def _area_field(domain: Domain, target_area: Callable[[np.ndarray], np.ndarray],
                smoothing: float, cell_size: float, max_cells: int = 400_000):
    """Smoothed log target cell area on a raster, as an interpolating callable.

    Outside the domain the raster takes the value of the nearest inside cell, so the
    Gaussian smoothing (σ = ``smoothing``) is not polluted by the exterior.
    """
    xmin, ymin, xmax, ymax = domain.bounds
    pad = 2.0 * cell_size + 2.0 * smoothing
    xmin, ymin, xmax, ymax = xmin - pad, ymin - pad, xmax + pad, ymax + pad
    step = max(cell_size, np.sqrt((xmax - xmin) * (ymax - ymin) / max_cells))
    gx = np.arange(xmin, xmax + step, step)
    gy = np.arange(ymin, ymax + step, step)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    inside = shapely.vectorized.contains(domain.shape, pts[:, 0], pts[:, 1]).reshape(X.shape)
    log_a = np.zeros(X.shape)
    log_a[inside] = np.log(target_area(pts[inside.ravel()]))
    _, (ix, iy) = distance_transform_edt(~inside, return_indices=True)
    log_a = log_a[ix, iy]
    if smoothing > 0:
        log_a = gaussian_filter(log_a, sigma=smoothing / step, mode="nearest")
    interp = RegularGridInterpolator((gx, gy), log_a, bounds_error=False, fill_value=None)
    return lambda p: np.exp(interp(p))


@register_generator("multires")
def multires(
    domain: Domain,
    *,
    counts: Mapping[str, int] | None = None,
    spacing: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    transition: float | None = None,
    seed: int = 0,
    max_iter: int = 15,
    tol: float = 1e-3,
    h_rule: str = "region",
    h_factor: float = H_FACTOR,
    tag_width: float = 0.75,
) -> ParticleSet:
    """Multi-resolution weighted Voronoi particles (Fig. 8, Example 5).

    Parameters
    ----------
    counts : mapping region name → int, optional
        Number of random start points in each sub-region (Example 5: 2411, 3165, 2246).
        Every region of the domain must be listed. Target cell area of region r:
        :math:`a_r = A_r / n_r`.
    spacing : callable, optional
        Instead of ``counts``: target spacing ``s(x, y)``; the target cell area is s² and the
        number of points :math:`\\int_\\Omega s^{-2} dA` (raster estimate).
    transition : float, optional
        Width σ of the Gaussian that smooths :math:`\\log a` across sub-region borders
        (default: four times the largest band spacing √a_r for ``counts``, 0 for ``spacing``).
        0 gives the paper's piecewise-constant density.
    seed : int
        Seed of the random start.
    max_iter, tol : int, float
        Table 2's M and :math:`\\varepsilon_{tol}` (Fig. 8 uses 15 iterations).
    h_rule : str
        ``"region"`` (paper: :math:`h = 1.3\\sqrt{V_{max}}` per sub-region) or ``"neighbours"``
        (per particle, for strongly graded sets); see :func:`smoothing_lengths`.

    Notes
    -----
    The paper's modification of ref. [69]: the density constraint per sub-region is removed,
    so points move freely across sub-region borders during relaxation. Here the relaxation is
    driven by one density field over the whole domain, :math:`\\rho = a(\\mathbf{x})^{-2}`:
    a centroidal Voronoi tessellation with density ρ has cell areas proportional to
    :math:`\\rho^{-1/2}` in 2D (Du, Faber & Gunzburger 1999), i.e. to the target area a.
    Membership is not fixed; region ids are assigned from the final positions, so the final
    count per region (``params["final_counts"]``) differs from the start counts near borders.
    """
    if (counts is None) == (spacing is None):
        raise InputError("multires: give exactly one of counts= or spacing=")
    rng = np.random.default_rng(seed)
    params: dict[str, Any] = {"seed": seed, "max_iter": max_iter, "tol": tol,
                              "h_rule": h_rule, "h_factor": h_factor}
    if counts is not None:
        counts = dict(counts)
        for name in counts:
            domain.region(name)  # raises for unknown names
            _positive_int(counts[name], f"multires: count for region {name!r}")
        missing = [r for r in domain.region_names if r not in counts]
        if missing:
            raise InputError(f"multires: no point count for region(s) {', '.join(missing)}")
        names = domain.region_names
        band_area = np.array([domain.region_area(r) / counts[r] for r in names])
        start = []
        for k, name in enumerate(names):
            region = domain.regions[name]
            if region.polygon is not None:
                shape = region.polygon
                accept = (lambda p, k=k: domain.region_ids(p) == k)
            else:
                shape = domain.shape
                accept = (lambda p, k=k: domain.region_ids(p) == k)
            start.append(_sample_uniform(shape, counts[name], rng, accept))
        start = np.concatenate(start)

        def target_area(p: np.ndarray) -> np.ndarray:
            ids = domain.region_ids(p)
            if (ids < 0).any():
                i = int(np.flatnonzero(ids < 0)[0])
                raise InputError(f"multires: the regions do not cover the domain; the point "
                                 f"{tuple(p[i])} is in no region")
            return band_area[ids]

        sigma = 4.0 * np.sqrt(band_area.max()) if transition is None else float(transition)
        cell_size = 0.25 * np.sqrt(band_area.min())
        params.update(counts={k: int(v) for k, v in counts.items()}, transition=sigma)
    else:
        sigma = 0.0 if transition is None else float(transition)

        def target_area(p: np.ndarray) -> np.ndarray:
            s = np.asarray(spacing(p[:, 0], p[:, 1]), dtype=float)
            if not np.all(s > 0):
                raise InputError("multires: the spacing function must be positive everywhere")
            return s**2

        probe = _sample_uniform(domain.shape, 20_000, np.random.default_rng(seed + 1))
        a_probe = target_area(probe)
        n = _positive_int(max(int(round(domain.area * np.mean(1.0 / a_probe))), 3),
                          "multires: number of points from the spacing function")
        cell_size = 0.25 * np.sqrt(a_probe.min())
        a_min = a_probe.min()
        start = _sample_uniform(domain.shape, n, rng,
                                lambda p: rng.uniform(size=len(p)) < a_min / target_area(p))
        params.update(n=n, transition=sigma)
    area = _area_field(domain, target_area, sigma, cell_size)
    pts, cells, history = lloyd(start, domain, max_iter=max_iter, tol=tol,
                                density=lambda p: area(p) ** -2.0)
    region_ids = domain.region_ids(pts)
    h = smoothing_lengths(cells.areas, rule=h_rule, region_ids=region_ids,
                          neighbour_pairs=cells.neighbour_pairs, factor=h_factor)
    params["iterations"] = len(history) - 1
    params["final_counts"] = {name: int(np.count_nonzero(region_ids == k))
                              for k, name in enumerate(domain.region_names)}
    vertices, offsets = cells.outlines()
    logger.info("multires: %d particles, %d iterations, E_r %.3e -> %.3e, final counts %s",
                len(pts), len(history) - 1, history[0], history[-1], params["final_counts"])
    return _make_set(domain, pts, cells.areas, h, "multires", params, tag_width=tag_width,
                     convergence=history, cell_vertices=vertices, cell_offsets=offsets)


# ============================================================================================
# boundary layers
# ============================================================================================
def add_boundary_layers(
    pset: ParticleSet,
    domain: Domain,
    names: Sequence[str],
    *,
    n_layers: int = 3,
    spacing: float | Mapping[str, float] | None = None,
) -> ParticleSet:
    """A copy of ``pset`` with layers of boundary particles outside the named segments.

    Layer k (1..n_layers) lies on the curve at distance (k − 1/2)·dx outside the segment
    (shapely's parallel offset, round joins at convex corners), sampled every ≈dx; points
    closer than (k − 1/2)·dx to another part of the domain are dropped. Three layers cover
    the 2h support of the cubic spline with h = 1.3 dx. Each boundary particle is linked to
    its nearest real particle (the particle k of eq. (74)) and takes that particle's h.

    Parameters
    ----------
    names : sequence of str
        Boundary segment names of ``domain``.
    n_layers : int
    spacing : float or mapping name → float, optional
        Layer spacing dx; by default the median √V of the real particles tagged with the
        segment (of all particles if none is tagged).
    """
    if isinstance(names, str):
        names = [names]
    if not names:
        raise InputError("add_boundary_layers: no boundary segment named")
    n_layers = _positive_int(n_layers, "add_boundary_layers: n_layers")
    tree = cKDTree(pset.points)
    pts, vol, layer, tag = [], [], [], []
    for name in names:
        seg = domain.boundary(name)
        if isinstance(spacing, Mapping) and name in spacing:
            dx = float(spacing[name])
        elif spacing is not None and not isinstance(spacing, Mapping):
            dx = float(spacing)
        else:
            on = pset.tagged(name) if name in pset.boundary_names else np.zeros(0, int)
            dx = float(np.median(np.sqrt(pset.volumes[on] if len(on) else pset.volumes)))
        if not dx > 0:
            raise InputError(f"add_boundary_layers: spacing for {name!r} must be positive")
        for k in range(1, n_layers + 1):
            offset = (k - 0.5) * dx
            for line in seg.lines:
                curve = line.parallel_offset(offset, "right", join_style=1, resolution=16)
                for piece in _lines(curve):
                    m = max(1, int(round(piece.length / dx)))
                    s = (np.arange(m) + 0.5) * piece.length / m
                    p = np.array([piece.interpolate(si).coords[0] for si in s])
                    p = p[domain.distance_to_boundary(p) >= offset * (1 - 1e-9)]
                    p = p[~domain.contains(p)]
                    pts.append(p)
                    vol.append(np.full(len(p), dx * dx))
                    layer.append(np.full(len(p), k))
                    tag.append(np.full(len(p), domain.boundary_names.index(name)))
    gp = np.concatenate(pts)
    _, link = tree.query(gp)
    ghosts = GhostParticles(points=gp, volumes=np.concatenate(vol), h=pset.h[link],
                            layer=np.concatenate(layer).astype(np.int32),
                            link=link.astype(np.int64),
                            tag=np.concatenate(tag).astype(np.int32))
    if pset.ghosts is not None:
        old = pset.ghosts
        ghosts = GhostParticles(*(np.concatenate([getattr(old, f), getattr(ghosts, f)])
                                  for f in ("points", "volumes", "h", "layer", "link", "tag")))
    params = dict(pset.params)
    params["boundary_layers"] = sorted(set(params.get("boundary_layers", [])) | set(names))
    logger.info("boundary layers: %d particles outside %s", len(gp), ", ".join(names))
    return replace(pset, ghosts=ghosts, params=params)


# ============================================================================================
# quality figures
# ============================================================================================
def voronoi_neighbours(points: np.ndarray, domain: Domain | None = None) -> np.ndarray:
    """(P, 2) Voronoi neighbour pairs whose common edge crosses the segment joining them.

    These are the Gabriel edges of the Delaunay triangulation: the long Delaunay edges along
    the hull of the point set (cells that meet only outside the domain) are dropped, and, with
    a domain, edges whose midpoint lies outside it (across a re-entrant corner).
    """
    points = np.asarray(points, dtype=float)
    simp = Delaunay(points).simplices
    e = np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [2, 0]]])
    mid = 0.5 * (points[e[:, 0]] + points[e[:, 1]])
    half = 0.5 * np.hypot(*(points[e[:, 0]] - points[e[:, 1]]).T)
    keep = cKDTree(points).query(mid)[0] >= half * (1.0 - 1e-9)
    if domain is not None:
        keep &= domain.contains(mid)
    return e[keep]


@dataclass(frozen=True)
class ParticleQuality:
    """Figures of merit of a particle set (see :func:`quality`)."""

    n: int
    neighbours_min: int
    neighbours_mean: float
    neighbours_max: int
    volume_ratio_max: float
    volume_ratio_voronoi_max: float | None
    nn_distance_min: float
    laplacian_error_interior: float | None
    laplacian_error_all: float | None
    n_interior: int

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON and docs tables)."""
        return asdict(self)


def quality(
    pset: ParticleSet,
    domain: Domain | None = None,
    *,
    operator: bool = True,
    scheme: str = "lian2021",
    kernel: str = "cubic",
    support: float = 2.0,
) -> ParticleQuality:
    """Quality figures of a particle set.

    * neighbour count min/mean/max: real particles j ≠ i with :math:`r_{ij} < 2 h_{ij}`,
      :math:`h_{ij} = (h_i + h_j)/2` (boundary particles are not counted);
    * ``volume_ratio_max``: max :math:`V_i / V_j` over those neighbour pairs, and
      ``volume_ratio_voronoi_max`` over Voronoi neighbours whose common edge crosses the
      segment joining them (Gabriel edges: this drops the long Delaunay edges along the hull,
      whose cells meet only outside the domain) for sets that store cells;
    * ``nn_distance_min``: :math:`\\min_i d_i / \\sqrt{V_i}` with :math:`d_i` the distance to the
      nearest other particle (the mean local spacing is :math:`\\sqrt{V_i}`);
    * the operator error of eq. (52) on :math:`f = x^2 + y^2`: max :math:`|\\nabla^2 f - 4|`
      over *interior* particles, those with distance to the domain boundary at least
      :math:`2 \\max(h_i, \\max_{j} h_j)` over their neighbours (full kernel support), and over
      all particles. Boundary particles (``pset.ghosts``) take part as neighbours with the
      exact f, but errors are taken over real particles only.

    Parameters
    ----------
    domain : Domain, optional
        Needed for the interior figure.
    operator : bool
        Compute the operator error (needs :mod:`sphpetsc.operators`).
    """
    n = len(pset)
    tree = cKDTree(pset.points)
    pairs = tree.query_pairs(support * float(pset.h.max()), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    r = np.hypot(*(pset.points[i] - pset.points[j]).T)
    keep = r < support * 0.5 * (pset.h[i] + pset.h[j])
    i, j = i[keep], j[keep]
    count = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    ratio = np.maximum(pset.volumes[i] / pset.volumes[j], pset.volumes[j] / pset.volumes[i])
    d, _ = tree.query(pset.points, k=2)
    nn = float(np.min(d[:, 1] / np.sqrt(pset.volumes)))
    vor_ratio = None
    if pset.cell_vertices is not None:
        vv = pset.volumes[voronoi_neighbours(pset.points, domain)]
        vor_ratio = float(np.max(vv.max(axis=1) / vv.min(axis=1)))
    err_int = err_all = None
    n_int = 0
    if operator:
        from .operators import second_derivatives

        x, v, h = pset.points, pset.volumes, pset.h
        if pset.ghosts is not None:
            x = np.concatenate([x, pset.ghosts.points])
            v = np.concatenate([v, pset.ghosts.volumes])
            h = np.concatenate([h, pset.ghosts.h])
        f = x[:, 0] ** 2 + x[:, 1] ** 2
        d2 = second_derivatives(x, v, h, f, scheme=scheme, kernel=kernel)
        err = np.abs(d2[:n, 0] + d2[:n, 1] - 4.0)
        err_all = float(err.max())
        if domain is not None:
            hreach = pset.h.copy()
            np.maximum.at(hreach, i, pset.h[j])
            np.maximum.at(hreach, j, pset.h[i])
            interior = domain.distance_to_boundary(pset.points) >= support * hreach
            n_int = int(interior.sum())
            err_int = float(err[interior].max()) if n_int else None
    return ParticleQuality(
        n=n, neighbours_min=int(count.min()), neighbours_mean=float(count.mean()),
        neighbours_max=int(count.max()), volume_ratio_max=float(ratio.max()),
        volume_ratio_voronoi_max=vor_ratio, nn_distance_min=nn,
        laplacian_error_interior=err_int, laplacian_error_all=err_all, n_interior=n_int,
    )
