"""Figures of merit of a particle set (neighbours, volume ratios, eq. 52 error)."""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from ...scene.geometry import Domain
from .particleset import ParticleSet

logger = logging.getLogger(__name__)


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
    #: robust companions of the extremes (a maximum over 10^6 particles is one outlier)
    volume_ratio_p99: float | None = None
    laplacian_rms_interior: float | None = None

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
    * ``volume_ratio_p99``: the 99th percentile of that ratio over the pairs, and
      ``laplacian_rms_interior`` the RMS of the interior operator error below: robust figures
      for comparing large sets (a maximum over 10⁶ particles is one outlier);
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
        Compute the operator error (needs :mod:`sphpetsc.sph.operators`).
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
    err_int = err_all = rms_int = None
    n_int = 0
    if operator:
        from ..operators import second_derivatives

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
            rms_int = float(np.sqrt(np.mean(err[interior] ** 2))) if n_int else None
    return ParticleQuality(
        n=n, neighbours_min=int(count.min()), neighbours_mean=float(count.mean()),
        neighbours_max=int(count.max()), volume_ratio_max=float(ratio.max()),
        volume_ratio_voronoi_max=vor_ratio, nn_distance_min=nn,
        laplacian_error_interior=err_int, laplacian_error_all=err_all, n_interior=n_int,
        volume_ratio_p99=float(np.percentile(ratio, 99)) if len(ratio) else None,
        laplacian_rms_interior=rms_int,
    )
