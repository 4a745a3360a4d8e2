"""Boundary-particle layers outside chosen boundary segments (eq. 74, Section 4a)."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from ...errors import InputError
from ...scene.geometry import Domain, _lines
from .base import _positive_int
from .particleset import GhostParticles, ParticleSet

logger = logging.getLogger(__name__)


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
            p = _layer(domain, seg, dx, k)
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


def _layer(domain: Domain, seg, dx: float, k: int) -> np.ndarray:
    """Layer k of boundary particles outside segment ``seg``: on the curve (k - 1/2) dx
    outside it, sampled every ≈dx, without points closer than that to the domain."""
    offset = (k - 0.5) * dx
    out = []
    for line in seg.lines:
        curve = line.parallel_offset(offset, "right", join_style=1, resolution=16)
        for piece in _lines(curve):
            m = max(1, int(round(piece.length / dx)))
            s = (np.arange(m) + 0.5) * piece.length / m
            p = np.array([piece.interpolate(si).coords[0] for si in s])
            p = p[domain.distance_to_boundary(p) >= offset * (1 - 1e-9)]
            p = p[~domain.contains(p)]
            out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 2))


def layer_points(domain: Domain, name: str, dx: float, n_layers: int = 3):
    """(points, volumes) of ``n_layers`` layers of boundary particles outside segment ``name``
    (the geometry of :func:`add_boundary_layers`, without links)."""
    seg = domain.boundary(name)
    pts = [_layer(domain, seg, dx, k) for k in range(1, n_layers + 1)]
    p = np.concatenate(pts) if pts else np.zeros((0, 2))
    return p, np.full(len(p), dx * dx)


# ============================================================================================
# reflections (prescribed heads at the boundary itself)
# ============================================================================================
def reflect_across(points: np.ndarray, reach: np.ndarray, edges: tuple[np.ndarray, np.ndarray],
                   inside=None) -> tuple[np.ndarray, np.ndarray]:
    """Mirror images of the points within ``reach`` of the straight edges ``a[e] -> b[e]``
    (domain on the left), across each edge whose foot point lies on it.

    A point at depth d inside an edge gets an image at distance d outside it; the edge lies
    half-way between the two. Images that ``inside(points)`` says lie in the domain (at a
    concave corner) are dropped.

    Returns
    -------
    images : (M, 2) array
    source : (M,) int array, the index of the point each image reflects
    """
    points = np.asarray(points, float)
    out, src = [], []
    for pa, pb in zip(*edges):
        t = pb - pa
        length = float(np.hypot(*t))
        if length == 0.0:
            continue
        t = t / length
        n = np.array([t[1], -t[0]])  # outward: the domain is on the left
        rel = points - pa
        s = rel @ t
        depth = -(rel @ n)
        ok = (s > 0.0) & (s < length) & (depth > 0.0) & (depth < reach)
        idx = np.flatnonzero(ok)
        out.append(points[idx] + 2.0 * depth[idx, None] * n)
        src.append(idx)
    if not out:
        return np.zeros((0, points.shape[1])), np.zeros(0, np.int64)
    images, source = np.concatenate(out), np.concatenate(src).astype(np.int64)
    if inside is not None and len(images):
        keep = ~np.asarray(inside(images), bool)
        images, source = images[keep], source[keep]
    return images, source
