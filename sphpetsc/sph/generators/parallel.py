"""Particle generation on every rank for its own share: lattices, random sets, Lloyd/WVT.

The serial generators of this package build a whole :class:`ParticleSet` on one process.
These build the particles a rank will own, so no rank ever holds all N (collective calls):

* :func:`lattice_local`: rank r takes a contiguous block of the global lattice index space of
  the domain's bounding box, keeps the points inside the domain and numbers them by an
  exclusive scan, so the set and its numbering do not depend on the number of ranks.
* :func:`random_start`: uniformly random points, drawn tile by tile: the bounding box is cut
  into tiles (about 2,000 points each), every tile's count follows from its share of the
  domain (or of each region, for multi-resolution bands) by a largest-remainder rule, and its
  points come from a generator seeded with (seed, tile): again the same set on any number of
  ranks. Ranks take contiguous ranges of tiles.
* :func:`parallel_lloyd`: Lloyd's algorithm (Table 2) with each rank relaxing the generators
  it owns (after a recursive coordinate bisection) with a halo of its neighbours' generators,
  clipped to the domain; the halo is wide enough (several spacings) for every owned cell to be
  exactly the cell of the serial diagram. The convergence error of eq. (61) is reduced over
  all ranks.
"""

from __future__ import annotations

import logging
import math
from typing import Callable

import numpy as np
import shapely.vectorized
from mpi4py import MPI
from shapely.geometry import box

from ...errors import InputError
from ...scene.geometry import Domain
from .base import H_RULES
from .particleset import H_FACTOR
from .voronoi import clipped_voronoi

__all__ = ["lattice_local", "random_start", "parallel_lloyd", "exchange_halo_points",
           "voronoi_local", "TILE_POINTS"]

logger = logging.getLogger(__name__)

#: expected points per tile of the random start
TILE_POINTS = 2000


def _exscan(comm, n: int) -> int:
    return comm.exscan(int(n)) or 0


# ----------------------------------------------------------------------------------------------
# lattice
# ----------------------------------------------------------------------------------------------
def lattice_local(comm, domain: Domain, spacing: float, *, jitter: float = 0.0, seed: int = 0,
                  h_factor: float = H_FACTOR, fit: bool = True):
    """This rank's share of a lattice of cell centres clipped to ``domain`` (collective).

    With ``fit`` (the default) the cells tile the domain's bounding box exactly: the spacing
    in x and in z is the box's width and height over round(width / spacing) and
    round(height / spacing), so that a rectangle is tiled for any spacing and the faces
    aligned with the box (bases, crests, vertical faces at its ends) are where the cells end
    (issue 11: a spacing that does not divide the domain left the top row 0.025 m below the
    Muskat crest). The two spacings differ by less than spacing^2 / extent; h is h_factor
    times the larger. Without ``fit``: square cells of ``spacing`` from the box's corner.

    Returns (points (m, 2), volumes (m,), h (m,), gid (m,)); gids number the points inside
    the domain in lattice (C) order over all ranks.
    """
    from ..particles import _hash_uniform

    if not (spacing > 0 and math.isfinite(spacing)):
        raise InputError(f"lattice spacing must be positive and finite, got {spacing!r}")
    xmin, ymin, xmax, ymax = domain.bounds
    if fit:
        nx = max(int(round((xmax - xmin) / spacing)), 1)
        ny = max(int(round((ymax - ymin) / spacing)), 1)
        sx, sy = (xmax - xmin) / nx, (ymax - ymin) / ny
    else:
        nx = max(int(np.ceil((xmax - xmin) / spacing - 1e-9)), 1)
        ny = max(int(np.ceil((ymax - ymin) / spacing - 1e-9)), 1)
        sx = sy = spacing
    total = nx * ny
    a = comm.rank * total // comm.size
    b = (comm.rank + 1) * total // comm.size
    idx = np.arange(a, b, dtype=np.int64)
    i, j = idx // ny, idx % ny
    pts = np.column_stack([xmin + (i + 0.5) * sx, ymin + (j + 0.5) * sy])
    if jitter:
        pts = pts + jitter * np.array([sx, sy]) * _hash_uniform(idx, 2, seed)
    inside = shapely.vectorized.contains(domain.shape, pts[:, 0], pts[:, 1])
    pts = pts[inside]
    start = _exscan(comm, len(pts))
    gid = start + np.arange(len(pts), dtype=np.int64)
    n_global = comm.allreduce(len(pts))
    if n_global == 0:
        raise InputError(f"lattice spacing {spacing} leaves no particle inside the domain")
    return pts, np.full(len(pts), sx * sy), np.full(len(pts), h_factor * max(sx, sy)), gid


# ----------------------------------------------------------------------------------------------
# random start, tile by tile
# ----------------------------------------------------------------------------------------------
def _allocate(counts_real: np.ndarray, total: int) -> np.ndarray:
    """Integers summing to ``total``, proportional to ``counts_real`` (largest remainder)."""
    w = np.asarray(counts_real, float)
    if w.sum() <= 0:
        return np.zeros(len(w), np.int64)
    exact = w / w.sum() * total
    base = np.floor(exact).astype(np.int64)
    rest = total - int(base.sum())
    order = np.argsort(-(exact - base), kind="stable")
    base[order[:rest]] += 1
    return base


def random_start(comm, domain: Domain, counts: dict[str, int], *, seed: int = 0,
                 tile_points: int = TILE_POINTS):
    """Uniformly random points in each named region (or ``{"domain": n}``), this rank's tiles.

    Returns (points (m, 2), gid (m,)); the union over ranks does not depend on the number of
    ranks. Collective.
    """
    names = list(counts)
    n_total = int(sum(counts.values()))
    if n_total < 3:
        raise InputError(f"random start: need at least 3 points, got {n_total}")
    xmin, ymin, xmax, ymax = domain.bounds
    area_box = (xmax - xmin) * (ymax - ymin)
    n_tiles = max(1, int(round(n_total / tile_points * area_box / domain.area)))
    tx = max(1, int(round(np.sqrt(n_tiles * (xmax - xmin) / (ymax - ymin)))))
    ty = max(1, int(round(n_tiles / tx)))
    wx, wy = (xmax - xmin) / tx, (ymax - ymin) / ty
    tiles = [box(xmin + a * wx, ymin + b * wy, xmin + (a + 1) * wx, ymin + (b + 1) * wy)
             for a in range(tx) for b in range(ty)]
    shapes = []
    for name in names:
        if name == "domain" and name not in domain.region_names:
            shapes.append(domain.shape)
        else:
            reg = domain.region(name)
            shapes.append(reg.polygon.intersection(domain.shape) if reg.polygon is not None
                          else domain.shape)
    # counts per (tile, region): replicated, O(tiles x regions)
    per = np.zeros((len(tiles), len(names)), np.int64)
    for k, (name, shape) in enumerate(zip(names, shapes)):
        areas = np.array([t.intersection(shape).area for t in tiles])
        per[:, k] = _allocate(areas, int(counts[name]))
    n_t = len(tiles)
    a, b = comm.rank * n_t // comm.size, (comm.rank + 1) * n_t // comm.size
    out = []
    for t in range(a, b):
        tile = tiles[t]
        for k, (name, shape) in enumerate(zip(names, shapes)):
            need = int(per[t, k])
            if not need:
                continue
            rng = np.random.default_rng([int(seed), t, k])
            x0, y0, x1, y1 = tile.bounds
            piece = tile.intersection(shape)
            frac = max(piece.area / tile.area, 1e-6)
            got = []
            have = 0
            while have < need:
                m = int(1.2 * (need - have) / frac) + 8
                cand = np.column_stack([rng.uniform(x0, x1, m), rng.uniform(y0, y1, m)])
                ok = shapely.vectorized.contains(piece, cand[:, 0], cand[:, 1])
                if name in domain.region_names and len(names) > 1:
                    ok &= domain.region_ids(cand) == domain.region_names.index(name)
                cand = cand[ok][: need - have]
                got.append(cand)
                have += len(cand)
            out.append(np.concatenate(got))
    pts = np.concatenate(out) if out else np.zeros((0, 2))
    start = _exscan(comm, len(pts))
    return pts, start + np.arange(len(pts), dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# halo of points and the parallel Lloyd relaxation
# ----------------------------------------------------------------------------------------------
def _alltoallv(comm, data: np.ndarray, dest: list[np.ndarray]) -> np.ndarray:
    """Send rows ``dest[q]`` of ``data`` to rank q; returns the rows received (collective)."""
    data = np.ascontiguousarray(data, dtype=float)
    ncol = data.shape[1]
    send = np.concatenate([data[i] for i in dest]) if len(data) else np.zeros((0, ncol))
    scount = np.array([len(i) * ncol for i in dest], dtype=np.int64)
    rcount = np.empty_like(scount)
    comm.Alltoall(scount, rcount)
    recv = np.empty(int(rcount.sum()))
    sdisp = np.concatenate([[0], np.cumsum(scount)[:-1]])
    rdisp = np.concatenate([[0], np.cumsum(rcount)[:-1]])
    comm.Alltoallv([send.ravel(), (scount, sdisp), MPI.DOUBLE], [recv, (rcount, rdisp), MPI.DOUBLE])
    return recv.reshape(-1, ncol)


def exchange_halo_points(comm, x: np.ndarray, width: float) -> np.ndarray:
    """The other ranks' points within ``width`` of this rank's bounding box (collective)."""
    d = x.shape[1] if x.ndim == 2 else 2
    box_ = (np.concatenate([x.min(axis=0), x.max(axis=0)]) if len(x)
            else np.concatenate([np.full(d, np.inf), np.full(d, -np.inf)]))
    boxes = np.array(comm.allgather(box_))
    dest = []
    for q in range(comm.size):
        if q == comm.rank or not len(x) or not np.isfinite(boxes[q]).all():
            dest.append(np.zeros(0, np.int64))
            continue
        lo, hi = boxes[q, :d] - width, boxes[q, d:] + width
        dest.append(np.flatnonzero(np.all((x >= lo) & (x <= hi), axis=1)))
    return _alltoallv(comm, x, dest)


def _migrate(comm, columns: np.ndarray, owners: np.ndarray) -> np.ndarray:
    dest = [np.flatnonzero(owners == q) for q in range(comm.size)]
    return _alltoallv(comm, columns, dest)


def parallel_lloyd(comm, x: np.ndarray, gid: np.ndarray, domain: Domain, *, max_iter: int = 15,
                   tol: float = 1e-3, density: Callable | None = None,
                   spacing: float | None = None, halo_spacings: float = 6.0):
    """Lloyd's algorithm on generators spread over the ranks (collective).

    The generators are first partitioned by recursive coordinate bisection; each iteration
    exchanges a halo of ``halo_spacings`` spacings, builds the clipped Voronoi cells of the
    owned generators (:func:`clipped_voronoi` with the halo as extra generators), reduces the
    eq. (61) error over all ranks and moves every owned generator to its centroid.

    Returns (points, gid, areas, history): the owned generators after relaxation, their ids,
    their cell areas (the particle volumes) and the eq. (61) error of every diagram.
    """
    from ..particles import rcb_owners

    x = np.asarray(x, float)
    owners = rcb_owners(comm, x)
    moved = _migrate(comm, np.column_stack([x, gid.astype(float)]), owners)
    x, gid = moved[:, :2].copy(), moved[:, 2].astype(np.int64)
    order = np.argsort(gid, kind="stable")
    x, gid = x[order], gid[order]
    n_global = comm.allreduce(len(x))
    if spacing is None:
        spacing = float(np.sqrt(domain.area / n_global))
    width = halo_spacings * spacing
    history = []
    k = 0
    while True:
        halo = exchange_halo_points(comm, x, width)
        pts = np.concatenate([x, halo]) if len(halo) else x
        if len(x):
            cells = clipped_voronoi(pts, domain, density=density, n_cells=len(x),
                                    spacing=spacing)
            areas, cent = cells.areas, cells.centroids
        else:
            areas, cent = np.zeros(0), np.zeros((0, 2))
        d2 = np.sum((x - cent) ** 2, axis=1)
        tot = comm.allreduce(float(areas.sum()))
        s2 = comm.allreduce(float(np.sum(areas ** 2 * d2)))
        err = n_global / tot ** 1.5 * math.sqrt(s2)
        history.append(err)
        logger.debug("parallel lloyd: iteration %d, E_r = %.4e", k, err)
        if err <= tol or k >= max_iter:
            break
        new = cent.copy()
        if not domain.is_convex and len(new):
            bad = ~domain.contains(new)
            new[bad] = x[bad]
        x = new
        k += 1
    return x, gid, areas, np.asarray(history)


def voronoi_local(comm, domain: Domain, *, counts: dict[str, int], seed: int = 0,
                  max_iter: int = 15, tol: float = 1e-3, density: Callable | None = None,
                  h_rule: str = "global", h_factor: float = H_FACTOR):
    """Relaxed (weighted) Voronoi particles, this rank's share (collective).

    ``counts``: points per region (``{"domain": n}`` for one band). With ``density`` the
    relaxation is the weighted one of the multi-resolution sets (Fig. 8). Returns (points,
    volumes, h, gid, history).
    """
    if h_rule not in ("global", "region"):
        raise InputError(f"parallel generation supports the smoothing-length rules 'global' "
                         f"and 'region' (of {', '.join(H_RULES)})")
    start, gid = random_start(comm, domain, counts, seed=seed)
    n_global = comm.allreduce(len(start))
    spacing = None
    if density is not None:  # the halo follows the coarsest band
        largest = max(domain.region_area(r) / c if r in domain.region_names else domain.area / c
                      for r, c in counts.items())
        spacing = float(np.sqrt(largest))
    pts, gid, areas, history = parallel_lloyd(comm, start, gid, domain, max_iter=max_iter,
                                              tol=tol, density=density, spacing=spacing)
    if h_rule == "global":
        vmax = comm.allreduce(float(areas.max()) if len(areas) else 0.0, op=MPI.MAX)
        h = np.full(len(pts), h_factor * np.sqrt(vmax))
    else:
        ids = domain.region_ids(pts)
        nreg = len(domain.region_names)
        vm = np.zeros(nreg + 1)
        np.maximum.at(vm, ids + 1, areas)
        vm = comm.allreduce(vm, op=MPI.MAX)
        h = h_factor * np.sqrt(vm[ids + 1])
    logger.info("voronoi (parallel): %d particles on %d ranks, %d Lloyd iterations, "
                "E_r %.3e -> %.3e", n_global, comm.size, len(history) - 1, history[0],
                history[-1])
    return pts, areas, h, gid, history
