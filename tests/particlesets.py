"""Small particle sets for the operator tests (lattice, jittered lattice, Lloyd-relaxed Voronoi).

The Lloyd relaxation here is deliberately simple (unit square, mirrored generators, scipy
Voronoi); the production generator lives in :mod:`sphpetsc.generators`.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import Voronoi

__all__ = ["lattice", "jittered", "lloyd_square", "interior"]


def lattice(n: int, dim: int = 2, length: float = 1.0):
    """``n`` points per direction on [0, length]^dim (cell centres); returns (x, V, h=1.3 dx)."""
    dx = length / n
    g = (np.arange(n) + 0.5) * dx
    x = np.stack([a.ravel() for a in np.meshgrid(*([g] * dim), indexing="ij")], axis=1)
    return x, np.full(len(x), dx**dim), 1.3 * dx


def jittered(n: int, amplitude: float = 0.2, seed: int = 0, dim: int = 2):
    """Lattice moved by uniform noise of ±amplitude·dx per coordinate; volumes dx^dim."""
    x, v, h = lattice(n, dim)
    dx = 1.0 / n
    rng = np.random.default_rng(seed)
    return x + rng.uniform(-amplitude, amplitude, x.shape) * dx, v, h


def _voronoi_cells(x):
    """Areas and centroids of the Voronoi cells of x clipped to the unit square (mirroring)."""
    n = len(x)
    mirrors = [x]
    for axis in range(2):
        for side in (0.0, 1.0):
            y = x.copy()
            y[:, axis] = 2 * side - y[:, axis]
            mirrors.append(y)
    vor = Voronoi(np.concatenate(mirrors))
    area = np.empty(n)
    cen = np.empty((n, 2))
    for i in range(n):
        reg = vor.regions[vor.point_region[i]]
        p = vor.vertices[reg]
        c = p.mean(axis=0)
        ang = np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0])
        p = p[np.argsort(ang)]
        q = np.roll(p, -1, axis=0)
        cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        a = 0.5 * cross.sum()
        area[i] = a
        cen[i] = ((p + q) * cross[:, None]).sum(axis=0) / (6 * a)
    return area, cen


def lloyd_square(n_points: int, iterations: int = 15, seed: int = 0):
    """Random points in the unit square relaxed by Lloyd's algorithm (Table 2 of the paper).

    Returns (x, V, h) with V the clipped Voronoi areas and h = 1.3 sqrt(V_max). A set is made
    once per test session (6,400 points take 20 s) and handed out as fresh copies.
    """
    x, area, h = _lloyd_square(n_points, iterations, seed)
    return x.copy(), area.copy(), h


@functools.lru_cache(maxsize=None)
def _lloyd_square(n_points: int, iterations: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n_points, 2))
    for _ in range(iterations):
        _, x = _voronoi_cells(x)
    area, _ = _voronoi_cells(x)
    return x, area, 1.3 * np.sqrt(area.max())


def interior(x, margin):
    """Mask of points at least ``margin`` inside the bounding box of [0, 1]^d."""
    return (x.min(axis=1) >= margin) & (x.max(axis=1) <= 1.0 - margin)
