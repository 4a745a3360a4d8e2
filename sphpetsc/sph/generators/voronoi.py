"""Clipped Voronoi cells and Lloyd relaxation (Section 3.4, Table 2, eq. 61, Fig. 7)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely.vectorized
from scipy.spatial import Delaunay, cKDTree
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from ...errors import InputError
from ...scene.geometry import Domain, _polygons
from .base import _make_set, _positive_int, _sample_uniform, register_generator, smoothing_lengths
from .particleset import H_FACTOR, ParticleSet

logger = logging.getLogger(__name__)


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
    n_cells: int | None = None,
    spacing: float | None = None,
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
    n_cells : int, optional
        Only the first ``n_cells`` points get cells; the others only shape them (the halo of
        a rank's generators in the parallel relaxation). Default: all points.
    spacing : float, optional
        Typical spacing, for the default mirror radius and the boundary sampling (default
        sqrt(area/N), right only when the points fill the whole domain).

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
    n_all = len(points)
    n = n_all if n_cells is None else int(n_cells)
    if n_all < 3:
        raise InputError(f"clipped_voronoi: need at least 3 points, got {n_all}")
    if spacing is None:
        spacing = np.sqrt(domain.area / n_all)
    radius = 3.0 * spacing if mirror_radius is None else mirror_radius
    mirrors = _mirror_points(points, domain.hull, np.broadcast_to(radius, (n_all,)))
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
        inner = _cells_on_inner_edges(points, domain, spacing)
        cut[inner[inner < n]] = True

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
