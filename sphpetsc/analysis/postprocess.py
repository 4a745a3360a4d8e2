"""Post-processing of 2D seepage runs: phreatic line, seepage exit point, discharge.

All functions work on the particle cloud as :func:`sphpetsc.io.load` returns it (``points``
(N, 2) with the elevation last, a pressure-head field ``h`` (N,), a specific-discharge field
``q`` (N, 2), ``volumes`` (N,)), for regular and disordered (Voronoi) particle sets alike.
They are serial tools for gathered output, not solver code.

Functions
---------
phreatic_line
    The h = 0 contour (eq. 70) as z(x), from a piecewise-linear interpolant of h.
seepage_exit_height
    Elevation at which the phreatic line meets a vertical downstream face.
discharge_through_section
    Discharge per unit width through a vertical section, from the q field.
dupuit_charny_discharge
    The exact discharge of a rectangular dam, :math:`Q = K (H_1^2 - H_2^2) / (2L)`.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import LinearNDInterpolator

__all__ = [
    "phreatic_line",
    "seepage_exit_height",
    "discharge_through_section",
    "dupuit_charny_discharge",
]

log = logging.getLogger(__name__)


def _check_cloud(points: ArrayLike, values: ArrayLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points, dtype=float)
    val = np.asarray(values, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {pts.shape}")
    if val.shape[0] != pts.shape[0]:
        raise ValueError(f"{what} has {val.shape[0]} entries, points has {pts.shape[0]}")
    return pts, val


def phreatic_line(
    points: ArrayLike,
    h: ArrayLike,
    *,
    nx: int = 50,
    x: ArrayLike | None = None,
    nz: int = 400,
) -> tuple[np.ndarray, np.ndarray]:
    r"""The phreatic line :math:`h(x, z) = 0` (eq. 70) as a function z(x).

    Parameters
    ----------
    points : (N, 2) array
        Particle positions (x, z).
    h : (N,) array
        Pressure head.
    nx : int
        Number of equally spaced columns between the smallest and largest particle x (used
        when ``x`` is not given).
    x : array, optional
        The abscissae of the columns.
    nz : int
        Samples per column.

    Returns
    -------
    x, z : (M,) arrays
        For each column, the elevation of the *highest* sign change of h from :math:`h \ge 0`
        (below) to :math:`h < 0` (above); ``nan`` where the column is all wet or all dry
        (or lies outside the particle cloud).

    Notes
    -----
    h is interpolated piecewise linearly on the Delaunay triangulation of the particles
    (:class:`scipy.interpolate.LinearNDInterpolator`), sampled at ``nz`` points on each
    vertical line between the lowest and highest particle, and the crossing is located by
    linear interpolation between the two samples that bracket it. Along a vertical line the
    interpolant is piecewise linear with kinks only at triangle edges, so the result is the
    zero of the interpolant to within the sample spacing (exactly, if h is linear). The
    triangulation treats regular lattices and Voronoi clouds alike; on a lattice, a column at
    a particle abscissa reproduces the linear interpolation between the particles of that
    column.
    """
    pts, hv = _check_cloud(points, h, "h")
    xs = (np.linspace(pts[:, 0].min(), pts[:, 0].max(), int(nx)) if x is None
          else np.asarray(x, dtype=float).ravel())
    zs = np.linspace(pts[:, 1].min(), pts[:, 1].max(), int(nz))
    interp = LinearNDInterpolator(pts, hv)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    H = interp(X, Z)  # (M, nz), nan outside the convex hull
    z_out = np.full(len(xs), np.nan)
    for k in range(len(xs)):
        col = H[k]
        ok = np.isfinite(col)
        zc, hc = zs[ok], col[ok]
        if len(hc) < 2:
            continue
        cross = np.flatnonzero((hc[:-1] >= 0.0) & (hc[1:] < 0.0))
        if len(cross) == 0:
            continue
        j = cross[-1]
        z_out[k] = zc[j] + hc[j] / (hc[j] - hc[j + 1]) * (zc[j + 1] - zc[j])
    return xs, z_out


def seepage_exit_height(
    points: ArrayLike,
    h: ArrayLike,
    *,
    x_face: float,
    tol: float,
    eps: float = 1.0e-4,
    refine: bool = True,
) -> float:
    r"""Elevation where the phreatic line meets a vertical face :math:`x = x_{face}`.

    Parameters
    ----------
    points : (N, 2) array
        Particle positions (x, z).
    h : (N,) array
        Pressure head.
    x_face : float
        Abscissa of the face.
    tol : float
        Particles with :math:`|x - x_{face}| \le` ``tol`` are the face particles (use the
        generator's tag width, e.g. ``0.75 sqrt(V)``, to select the tagged row).
    eps : float
        A face particle is *wet* when :math:`h \ge -\varepsilon`. On a seepage face the
        solver clamps wet particles to h = 0 exactly (eq. 71), so a small ``eps`` only
        absorbs round-off.
    refine : bool
        Refine between the highest wet and the lowest dry particle (see Notes).

    Returns
    -------
    float
        The exit elevation; ``nan`` if the lowest face particle is dry; the top particle's
        elevation if the whole face is wet.

    Notes
    -----
    The face particles are sorted by elevation and the wet part is the contiguous run of wet
    particles from the bottom (the tail-water particles, h = H2 - z > 0, and the clamped
    seepage-face particles, h = 0). Its top particle :math:`z_w` is the unrefined answer.
    The exit point lies between :math:`z_w` and the next (dry) particle :math:`z_d`. With
    ``refine``, the pressure head of the dry part of the face, which falls continuously from
    0 at the exit point, is extrapolated linearly downward from its two lowest particles to
    h = 0, and the result is clipped to :math:`[z_w, z_d]`. Without two dry particles above
    the wet run the unrefined :math:`z_w` is returned.
    """
    pts, hv = _check_cloud(points, h, "h")
    on_face = np.abs(pts[:, 0] - float(x_face)) <= float(tol)
    if not on_face.any():
        raise ValueError(f"no particle within {tol} of x = {x_face}")
    order = np.argsort(pts[on_face, 1], kind="stable")
    z = pts[on_face, 1][order]
    hf = hv[on_face][order]
    wet = hf >= -float(eps)
    if not wet[0]:
        return float("nan")
    dry = np.flatnonzero(~wet)
    if len(dry) == 0:
        return float(z[-1])
    k = dry[0]  # first dry particle; k - 1 is the top of the wet run
    z_w, z_d = z[k - 1], z[k]
    if not refine or k + 1 >= len(z) or wet[k + 1]:
        return float(z_w)
    z1, z2, h1, h2 = z[k], z[k + 1], hf[k], hf[k + 1]
    if h1 == h2:
        return float(z_w)
    z0 = z1 - h1 * (z2 - z1) / (h2 - h1)  # zero of the line through the two lowest dry
    return float(np.clip(z0, z_w, z_d))


def discharge_through_section(
    points: ArrayLike,
    q: ArrayLike,
    volumes: ArrayLike,
    *,
    x: float,
    width: float | None = None,
) -> float:
    r"""Discharge per unit width through the vertical section at abscissa ``x``.

    .. math::
        Q(x) = \int q_x(x, z)\,dz \approx \frac{1}{w} \sum_i \phi_i\, q_{x,i} V_i,

    the mean of :math:`\int q_x\,dz` over a strip of width :math:`w` centred on the section.

    Parameters
    ----------
    points : (N, 2) array
        Particle positions (x, z).
    q : (N, 2) array
        Specific discharge (the run's ``q`` field; length/time).
    volumes : (N,) array
        Particle areas.
    x : float
        Abscissa of the section.
    width : float, optional
        Strip width w; default :math:`2\sqrt{\bar V}` (two particle spacings).

    Returns
    -------
    float
        Q in length²/time (divide by the saturated permeability for Q/K).

    Notes
    -----
    Each particle is treated as a cell of width :math:`s_i = \sqrt{V_i}` centred on
    :math:`x_i`; :math:`\phi_i \in [0, 1]` is the fraction of that width inside the strip.
    The estimate then does not depend on round-off in particle abscissae (a lattice column
    exactly on the strip edge counts half), and on a Voronoi cloud it averages the scatter
    of the particles across the strip. The unsaturated zone's (small) flux is included.
    """
    pts, qv = _check_cloud(points, q, "q")
    V = np.asarray(volumes, dtype=float)
    if qv.ndim != 2 or qv.shape[1] != 2:
        raise ValueError(f"q must have shape (N, 2), got {qv.shape}")
    s = np.sqrt(V)
    w = 2.0 * float(np.sqrt(V.mean())) if width is None else float(width)
    if not w > 0:
        raise ValueError(f"strip width must be positive, got {w}")
    lo = np.maximum(pts[:, 0] - s / 2, x - w / 2)
    hi = np.minimum(pts[:, 0] + s / 2, x + w / 2)
    phi = np.clip(hi - lo, 0.0, None) / s
    return float((phi * qv[:, 0] * V).sum() / w)


def dupuit_charny_discharge(k: float, H1: float, H2: float, L: float) -> float:
    r"""Exact discharge per unit width of a rectangular dam (Charny 1951).

    .. math:: Q = K \frac{H_1^2 - H_2^2}{2L}
    """
    return float(k) * (float(H1) ** 2 - float(H2) ** 2) / (2.0 * float(L))
