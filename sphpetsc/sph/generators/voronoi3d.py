r"""Centroidal Voronoi (Lloyd) particles in a 3D box.

The cells are clipped to the box by mirror generators: a generator's mirror image across a face
makes that face the bisector between the two, so every generator's Voronoi cell lies inside the
box and the cells tile it (volumes sum to the box's to round-off). Lloyd's iteration moves each
generator to its cell's centroid (Section 3.4 of the paper, Table 2's quality measure
:func:`~sphpetsc.sph.generators.voronoi.lloyd_error`, here with 3D cells).

Serial (one process), for boxes of up to some 10⁵ particles: each iteration builds the 3D
Voronoi diagram (scipy/Qhull) of the generators and their mirrors near the faces, and one convex
hull per cell.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, Voronoi

from ...errors import InputError

__all__ = ["box_cells", "lloyd_box"]


def box_cells(points: np.ndarray, lengths, origin=None) -> tuple[np.ndarray, np.ndarray]:
    """Volumes and centroids of the Voronoi cells of ``points`` clipped to the box.

    Parameters
    ----------
    points : (N, 3) generators, inside the box.
    lengths, origin : the box :math:`\\prod_a [o_a, o_a + L_a]`.

    Returns
    -------
    volumes (N,), centroids (N, 3).
    """
    x = np.asarray(points, float)
    L = np.asarray(lengths, float)
    o = np.zeros(3) if origin is None else np.asarray(origin, float)
    if x.ndim != 2 or x.shape[1] != 3 or L.shape != (3,):
        raise InputError("box_cells: points (N, 3) and three lengths")
    if len(x) < 5:
        raise InputError(f"box_cells: {len(x)} points; a 3D Voronoi diagram needs at least 5")
    if np.any(x < o) or np.any(x > o + L):
        raise InputError("box_cells: every generator must lie inside the box")
    n = len(x)
    s = float(np.prod(L) / n) ** (1.0 / 3.0)
    width = 3.0 * s
    mirrors = [x]
    for a in range(3):
        for side in (0, 1):
            face = o[a] + side * L[a]
            near = np.abs(x[:, a] - face) < width
            m = x[near].copy()
            m[:, a] = 2.0 * face - m[:, a]
            mirrors.append(m)
    vor = Voronoi(np.concatenate(mirrors))
    vols = np.empty(n)
    cents = np.empty((n, 3))
    for i in range(n):
        region = vor.regions[vor.point_region[i]]
        if -1 in region or not region:
            raise InputError(f"box_cells: the cell of generator {i} is unbounded (too few "
                             "generators for the box)")
        v = vor.vertices[region]
        hull = ConvexHull(v)
        c0 = v.mean(axis=0)
        tri = v[hull.simplices] - c0  # (T, 3, 3): tetrahedra of the hull faces and c0
        tv = np.abs(np.einsum("ti,ti->t", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0
        vols[i] = tv.sum()
        cents[i] = c0 + (tv[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * vols[i])
    return vols, cents


def lloyd_box(n: int, lengths, *, origin=None, iterations: int = 20, seed: int = 0,
              start: np.ndarray | None = None):
    """``n`` centroidal Voronoi particles in a 3D box by Lloyd's iteration.

    Parameters
    ----------
    n : number of particles.
    lengths, origin : the box.
    iterations : Lloyd iterations.
    seed : of the uniform random start (ignored with ``start``).
    start : (n, 3) starting generators instead of a random start.

    Returns
    -------
    points (n, 3), volumes (n,) (the cells' volumes: they tile the box), history: the
    Lloyd error :math:`\\sqrt{\\sum_i V_i |x_i - c_i|^2 / \\sum_i V_i}/s` per iteration, with
    s the mean spacing (the 3D counterpart of Table 2's measure).
    """
    L = np.asarray(lengths, float)
    o = np.zeros(3) if origin is None else np.asarray(origin, float)
    if start is None:
        n = int(n)
        x = o + np.random.default_rng(seed).uniform(0.0, 1.0, (n, 3)) * L
    else:
        x = np.array(start, float)
        n = len(x)
    s = float(np.prod(L) / n) ** (1.0 / 3.0)
    history = []
    vols, cents = box_cells(x, L, o)
    for _ in range(int(iterations)):
        history.append(float(np.sqrt((vols * ((x - cents) ** 2).sum(1)).sum() / vols.sum()) / s))
        x = cents
        vols, cents = box_cells(x, L, o)
    history.append(float(np.sqrt((vols * ((x - cents) ** 2).sum(1)).sum() / vols.sum()) / s))
    return x, vols, np.array(history)
