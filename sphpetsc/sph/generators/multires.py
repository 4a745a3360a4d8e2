"""Multi-resolution Voronoi sets (Fig. 8, Example 5)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import shapely.vectorized
from scipy.interpolate import RegularGridInterpolator
from scipy.ndimage import distance_transform_edt, gaussian_filter

from ...errors import InputError
from ...scene.geometry import Domain
from .base import _make_set, _positive_int, _sample_uniform, register_generator, smoothing_lengths
from .particleset import H_FACTOR, ParticleSet
from .voronoi import lloyd

logger = logging.getLogger(__name__)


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


