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
    margin = min(1.0, 10.0 / np.sqrt(n))  # ten mean spacings: a cell reaches no farther
    for axis in range(2):
        for side in (0.0, 1.0):
            y = x[np.abs(x[:, axis] - side) < margin].copy()
            y[:, axis] = 2 * side - y[:, axis]
            mirrors.append(y)
    vor = Voronoi(np.concatenate(mirrors))
    regions = [vor.regions[vor.point_region[i]] for i in range(n)]
    m = max(len(r) for r in regions)
    idx = np.array([r + [r[0]] * (m - len(r)) for r in regions])  # padded by repeats
    valid = np.array([[k < len(r) for k in range(m)] for r in regions])
    p = vor.vertices[idx]  # (n, m, 2)
    c = (p * valid[..., None]).sum(axis=1) / valid.sum(axis=1)[:, None]
    ang = np.arctan2(p[..., 1] - c[:, None, 1], p[..., 0] - c[:, None, 0])
    ang = np.where(valid, ang, np.inf)  # padding sorts last
    order = np.argsort(ang, axis=1)
    p = np.take_along_axis(p, order[..., None], axis=1)
    cnt = valid.sum(axis=1)
    nxt = (np.arange(m)[None, :] + 1) % cnt[:, None]  # the next vertex, wrapping per cell
    q = np.take_along_axis(p, nxt[..., None], axis=1)
    cross = (p[..., 0] * q[..., 1] - q[..., 0] * p[..., 1]) * (np.arange(m)[None, :] < cnt[:, None])
    area = 0.5 * cross.sum(axis=1)
    cen = ((p + q) * cross[..., None]).sum(axis=1) / (6 * area)[:, None]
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
