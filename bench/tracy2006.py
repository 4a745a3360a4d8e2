"""Exact reference solution of Tracy (2006), 2D transient Richards equation.

Standalone (numpy + scipy only); it deliberately does not import ``sphpetsc``.

Reference
---------
F. T. Tracy, "Clean two- and three-dimensional analytical solutions of
Richards' equation for testing numerical solvers", Water Resources Research
42 (2006) W08503, doi:10.1029/2005WR004638.  The 2D "specified head on all
sides" case (Tracy's eqs. 15-17 as cited by the secondary implementations
listed under *Parameter defaults*).

Problem
-------
Box 0 <= x <= a, 0 <= z <= L, z upward, pressure head h, total head h + z::

    d theta/dt = div( K(h) grad(h + z) )

Gardner (exponential) soil::

    K(h)     = Ks exp(alpha h)
    theta(h) = theta_r + (theta_s - theta_r) exp(alpha h)

Boundary conditions (t > 0)::

    h = h_r                                       on x = 0, x = a, z = 0
    h = (1/alpha) ln( exp(alpha h_r) + hb0 sin(pi x / a) )   on z = L
    hb0 = 1 - exp(alpha h_r)    (so h = 0, saturation, at the top centre)

Initial condition: h = h_r (dry) everywhere in the interior at t = 0; the
top boundary value is switched on at t = 0+.  (At t = 0 the series below
converges, pointwise in the interior, to exactly this: its transient part
is then minus the steady part.)

Transform
---------
With u = exp(alpha h): K grad h = (Ks/alpha) grad u and d theta/dt =
(theta_s - theta_r) du/dt, so Richards' equation becomes the *linear*
constant-coefficient advection-diffusion equation::

    c du/dt = u_xx + u_zz + alpha u_z,      c = alpha (theta_s - theta_r) / Ks

(c in day/m^2).  Tracy's variable hb = u - exp(alpha h_r) satisfies the same
equation with hb = 0 on x = 0, a and z = 0, hb = hb0 sin(pi x/a) on z = L,
hb = 0 at t = 0.  Back-transform: h = (1/alpha) ln( exp(alpha h_r) + hb ).

Series (separation of variables; hb = sin(pi x/a) f(z, t), then
f = exp(-alpha z/2) v removes the advection term)::

    beta     = sqrt( alpha^2/4 + (pi/a)^2 )
    lam_k    = k pi / L                             k = 1, 2, ...
    gam_k    = (beta^2 + lam_k^2) / c               (decay rates, 1/day)

    hb_s(x,z) = hb0 sin(pi x/a) exp(alpha (L - z)/2) sinh(beta z)/sinh(beta L)

    hb(x,z,t) = hb_s(x,z) + (2 hb0 / (L c)) sin(pi x/a) exp(alpha (L - z)/2)
                * sum_k (-1)^k (lam_k / gam_k) sin(lam_k z) exp(-gam_k t)

This agrees term by term with Tracy's formula as transcribed by gwassess
(same symbols; a = L in his example).  It was re-derived here
independently: the coefficients are the Fourier sine
coefficients of -exp(alpha z/2) hb_s(z)/sin(pi x/a) on (0, L), using
int_0^L sinh(beta z) sin(lam z) dz
    = (-1)^(k+1) lam sinh(beta L) / (beta^2 + lam^2).
The slowest decay rate is gam_1 = (alpha^2/4 + (pi/a)^2 + (pi/L)^2)/c.

Term-count rule (``n_terms``): the k-th term is bounded in modulus by
(2 hb0/L) exp(alpha L/2) exp(-beta^2 t/c) exp(-lam_k^2 t/c) / lam_k, and
sum_{k>=m} exp(-s k^2) <= exp(-s m^2) (1 + 1/(2 s m)) with s = (pi/L)^2 t/c.
N is the smallest integer for which this rigorous tail bound on
sum_{k>N} is <= tol_hb = rtol * alpha |h_r| exp(alpha h_r); since
|dh| <= |d hb| / (alpha exp(alpha h_r)) (to first order), the truncation
error in h is then <= rtol |h_r| everywhere (relative to the head scale
|h_r|; a relative error in h itself is meaningless where h -> 0 at the top
centre).  For the defaults and rtol = 1e-10: N = 81, 36, 26, 18, 11, 8, 5
at t = 0.01, 0.05, 0.1, 0.2, 0.5, 1, 2 day (3 at 5 day, 2 at 10 day).
N grows like
sqrt(c/t) as t -> 0 (N = 257, 812, 2566 at t = 1e-3, 1e-4, 1e-5 day);
t <= 0 returns the initial condition.  Rounding (about 1e-16 exp(alpha L/2)
/ (alpha exp(alpha h_r)) in h, 5.5e-13 m here) sets the floor; for a much
drier h_r it can exceed rtol |h_r|.  Measured: N terms vs 4N+50 terms
differ by <= 2.0e-11 |h_r| for t = 1e-4 ... 10 day.

Parameter defaults (``params_default``), converted to m and day
----------------------------------------------------------------
The paper itself was not accessible while writing this file.  The values
are those of Tracy's 2D example as transcribed by the public ``gwassess``
package (g-adopt/gwassess, ``TracyRichardsSolution2D``, which cites Tracy
(2006) p. 4, eqs. 15-17): alpha = 0.328 1/m, h_r = -15.24 m, L = 15.24 m,
theta_r = 0.15, theta_s = 0.45, Ks = 1e-5 m/s.  (An Underworld3 Tracy
notebook quotes the same groups alpha L = 5, alpha h_r = -5 from gwassess,
so it is not an independent confirmation.)  15.24 m = 50 ft and
0.328 1/m = 0.1 1/ft suggest the paper used English units (not verified).

    a, L     = 15.24 m       (50 ft; square box, a = L)
    alpha    = 0.328 1/m     (0.1 1/ft)
    h_r      = -15.24 m      (-50 ft)
    theta_r  = 0.15, theta_s = 0.45
    Ks       = 0.864 m/day   (1e-5 m/s as in gwassess; NOT verified against
                              the paper -- Ks only rescales time: t Ks is
                              invariant, c = 0.11389 day/m^2)

Derived: c = 0.113889 day/m^2, exp(alpha h_r) = 6.7466e-3, hb0 = 0.993253,
beta = 0.263420 1/m, gam_1 = 0.98240 1/day (slowest mode e-folds in
1.018 day).

Check (``fd_check``; ``python bench/tracy2006.py --check``, ~37 s)
-------------------------------------------------------------------
Measured with the default parameters; max |error| over the grid nodes
(N x N cells, spacing 15.24/N m); hb is dimensionless, h in m.

A. Space: linear hb equation, 5-point Laplacian + central advection,
   integrated *exactly* in time (discrete steady state + expm_multiply),
   vs the series.

    N    t=0.1      t=0.5      t=1        t=5        steady     | h, t=1
    16   1.703e-02  4.684e-03  2.548e-03  1.274e-03  1.497e-03  | 2.495e-01
    32   4.645e-03  1.190e-03  6.405e-04  3.186e-04  3.737e-04  | 6.598e-02
    64   1.198e-03  2.987e-04  1.608e-04  7.965e-05  9.338e-05  | 1.678e-02
    128  3.012e-04  7.486e-05  4.022e-05  1.991e-05  2.335e-05  | 4.209e-03
    order (64->128)  1.99  2.00  2.00  2.00  2.00               | 2.00

B. Time: Crank-Nicolson (first step as 4 backward-Euler quarter steps,
   Rannacher start) on the N = 32 grid; error in hb vs the exact-in-time
   semi-discrete solution of A (pure time error).

    dt       t=0.1      t=0.5      t=1        t=5
    0.1      3.763e-02  1.535e-03  4.859e-04  2.100e-05
    0.05     8.054e-03  3.865e-04  1.237e-04  5.305e-06
    0.025    1.514e-03  9.849e-05  3.132e-05  1.333e-06
    0.0125   3.654e-04  2.493e-05  7.887e-06  3.342e-07
    0.00625  9.167e-05  6.276e-06  1.979e-06  8.368e-08
    order    2.00       1.99       1.99       2.00

C. Nonlinear Richards equation in h itself (no transform): conservative
   5-point fluxes K_f (dh/dn + n_z), arithmetic-mean face K, method of
   lines with scipy BDF (rtol 1e-9); error in theta(h) and in h vs the
   series.  C1: defaults.  C2: same but h_r = -3 m.

    C1   t=0.1      t=0.5      t=1        t=5        | h, t=1
    16   1.130e-02  8.326e-03  1.069e-02  1.278e-02  | 8.491e-01
    32   4.310e-03  4.607e-03  5.220e-03  5.861e-03  | 6.980e-01
    64   1.511e-03  1.967e-03  2.151e-03  2.342e-03  | 4.813e-01
    order 1.51      1.23       1.28       1.32       | 0.54

    C2   t=0.1      t=0.5      t=1        t=5        | h, t=1
    16   3.593e-03  1.034e-03  5.649e-04  1.965e-04  | 1.374e-02
    32   1.135e-03  2.870e-04  1.527e-04  4.938e-05  | 3.694e-03
    64   3.162e-04  7.800e-05  4.105e-05  1.244e-05  | 9.867e-04
    128  8.741e-05  2.114e-05  1.104e-05  3.139e-06  | 2.630e-04
    order 1.85      1.88       1.90       1.99       | 1.91

A and B confirm the series against the linear PDE at second order in space
and time.  C confirms that it solves the nonlinear Richards equation in h
(C2 -> order 2).  C1's reduced order is a property of the h-based
discretisation, not of the series: the prescribed top head has a
logarithmic layer at the top corners of width ~ exp(alpha h_r) a/pi =
3.3 cm (h(x, L) = -15.24, -12.4, -11.0, -8.2 m at x = 0, 5, 10, 30 cm),
unresolved on these grids; the largest errors sit next to the top corners
and pollute the rest (order ~1.3 also for 3 < x < 12 m).  hb and theta
are smooth there; h is not.

Head figures for the defaults (``summary``; 241 x 241 nodes incl. boundary)
--------------------------------------------------------------------------
max h - min h over the closed box is fixed by the boundary data at
|h_r| = 15.24 m for every t > 0 (h = 0 at the top centre, h = h_r on the
walls), at t = 0.5 day and at steady state alike.  Interior measures:

    t = 0.5 day : range on the line z = L/2 is 4.945 m; h(a/2, L/2) = -10.30 m
    steady      : range on the line z = L/2 is 12.90 m; h(a/2, L/2) = -2.34 m

max |h(t) - h_steady| over the box: 11.21 m (t = 0.5 day), 7.639 m (1),
2.425 m (2), 0.1093 m (5), 7.955e-4 m (10 day).
"""
import argparse
import time

import numpy as np
import scipy.integrate as si
import scipy.sparse as sp
import scipy.sparse.linalg as spla

_DEFAULTS = dict(a=15.24, L=15.24, alpha=0.328, h_r=-15.24,
                 theta_r=0.15, theta_s=0.45, Ks=0.864, b=0.0)
_NMAX = 500000
_CHUNK = 4000000


def params_default():
    """Default parameters of the Tracy (2006) 2D example, in m and day.

    Returns
    -------
    dict
        ``a`` (box width, m), ``L`` (box height, m), ``alpha`` (Gardner
        exponent, 1/m), ``h_r`` (dry head, m), ``theta_r``, ``theta_s``
        (water contents, -), ``Ks`` (saturated conductivity, m/day).  See
        the module docstring for the source of each value.
    """
    return dict(_DEFAULTS)


def _params(params):
    unknown = set(params) - set(_DEFAULTS)
    if unknown:
        raise TypeError("unknown parameter(s): %s"
                        % ", ".join(sorted(unknown)))
    p = dict(_DEFAULTS)
    p.update({k: float(v) for k, v in params.items()})
    if p["alpha"] <= 0 or p["Ks"] <= 0 or p["theta_s"] <= p["theta_r"]:
        raise ValueError("need alpha > 0, Ks > 0, theta_s > theta_r")
    if p["h_r"] >= 0:
        raise ValueError("need h_r < 0")
    p["u_r"] = np.exp(p["alpha"] * p["h_r"])
    p["hb0"] = -np.expm1(p["alpha"] * p["h_r"])
    p["c"] = p["alpha"] * (p["theta_s"] - p["theta_r"]) / p["Ks"]
    if p["b"] < 0:
        raise ValueError("need b >= 0 (0: the 2D box)")
    # 3D (b > 0): hb = sin(pi x/a) sin(pi y/b) f(z, t) puts (pi/b)^2 next to (pi/a)^2
    p["beta"] = np.sqrt(0.25 * p["alpha"] ** 2 + (np.pi / p["a"]) ** 2
                        + ((np.pi / p["b"]) ** 2 if p["b"] > 0 else 0.0))
    return p


def decay_rates(k, **params):
    """Decay rates gam_k = (beta^2 + (k pi/L)^2)/c of the transient modes.

    Parameters
    ----------
    k : int or array_like of int
        Mode numbers (>= 1).
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        Rates in 1/day.
    """
    p = _params(params)
    lam = np.asarray(k, dtype=float) * np.pi / p["L"]
    return (p["beta"] ** 2 + lam ** 2) / p["c"]


def _tail_bound(N, t, p):
    """Rigorous bound on |sum_{k>N} term_k| of the hb series."""
    m = N + 1
    s = (np.pi / p["L"]) ** 2 * t / p["c"]
    lam = m * np.pi / p["L"]
    pref = 2.0 * p["hb0"] / p["L"] * np.exp(0.5 * p["alpha"] * p["L"])
    return (pref * np.exp(-p["beta"] ** 2 * t / p["c"] - s * m * m) / lam
            * (1.0 + 1.0 / (2.0 * s * m)))


def n_terms(t, rtol=1e-10, **params):
    """Number of series terms that guarantees |h error| <= rtol |h_r|.

    Parameters
    ----------
    t : float
        Time in days (> 0).
    rtol : float, optional
        Target truncation error in h relative to |h_r|.
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    int
        Smallest N whose rigorous tail bound (module docstring) is below
        ``rtol * alpha * |h_r| * exp(alpha h_r)``.
    """
    p = _params(params)
    if t <= 0:
        raise ValueError("n_terms needs t > 0")
    tol = rtol * p["alpha"] * abs(p["h_r"]) * p["u_r"]
    if _tail_bound(0, t, p) <= tol:
        return 1
    lo, hi = 0, 1
    while _tail_bound(hi, t, p) > tol:  # bound is decreasing in N
        lo, hi = hi, 2 * hi
        if hi > _NMAX:
            raise ValueError("t = %g day needs more than %d terms"
                             % (t, _NMAX))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _tail_bound(mid, t, p) > tol:
            lo = mid
        else:
            hi = mid
    return max(hi, 1)


def _sinh_ratio(z, p):
    """sinh(beta z)/sinh(beta L) without overflow."""
    b, L = p["beta"], p["L"]
    return np.exp(b * (z - L)) * np.expm1(-2 * b * z) / np.expm1(-2 * b * L)


def steady_hbar(x, z, **params):
    """Steady Kirchhoff variable hb_s = exp(alpha h_s) - exp(alpha h_r).

    Parameters
    ----------
    x, z : array_like
        Coordinates in m (broadcast together).
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        hb_s(x, z) (dimensionless).
    """
    p = _params(params)
    x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
    return (p["hb0"] * np.sin(np.pi * x / p["a"])
            * np.exp(0.5 * p["alpha"] * (p["L"] - z)) * _sinh_ratio(z, p))


def _to_head(hb, p):
    return np.log(p["u_r"] + hb) / p["alpha"]


def steady_head(x, z, **params):
    """Steady-state pressure head h_s(x, z) in m.

    Parameters
    ----------
    x, z : array_like
        Coordinates in m (broadcast together).
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        h_s = (1/alpha) ln(exp(alpha h_r) + hb_s).
    """
    p = _params(params)
    return _to_head(steady_hbar(x, z, **params), p)


def hbar(x, z, t, rtol=1e-10, nterms=None, **params):
    """Transient Kirchhoff variable hb = exp(alpha h) - exp(alpha h_r).

    Parameters
    ----------
    x, z : array_like
        Coordinates in m (broadcast together).
    t : float
        Time in days.  For t <= 0 the initial condition (hb = 0 except on
        the top boundary z = L) is returned.
    rtol : float, optional
        Truncation target passed to :func:`n_terms`.
    nterms : int, optional
        Force this number of series terms (overrides ``rtol``).
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        hb(x, z, t).
    """
    p = _params(params)
    x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
    shape = x.shape
    x, z = x.ravel(), z.ravel()
    t = float(t)
    if t <= 0:
        out = np.where(z >= p["L"],
                       p["hb0"] * np.sin(np.pi * x / p["a"]), 0.0)
        return out.reshape(shape)
    N = int(nterms) if nterms is not None else n_terms(t, rtol, **params)
    k = np.arange(1, N + 1, dtype=float)
    lam = k * np.pi / p["L"]
    gam = (p["beta"] ** 2 + lam ** 2) / p["c"]
    coef = np.where(k % 2 == 0, 1.0, -1.0) * lam / gam * np.exp(-gam * t)
    series = np.empty_like(z)
    step = max(1, _CHUNK // N)
    for i in range(0, z.size, step):
        series[i:i + step] = np.sin(np.outer(z[i:i + step], lam)) @ coef
    env = np.sin(np.pi * x / p["a"]) * np.exp(0.5 * p["alpha"] * (p["L"] - z))
    out = p["hb0"] * env * (_sinh_ratio(z, p)
                            + 2.0 / (p["L"] * p["c"]) * series)
    return out.reshape(shape)


def head(x, z, t, rtol=1e-10, nterms=None, **params):
    """Transient pressure head h(x, z, t) in m (Tracy 2006, 2D).

    Parameters
    ----------
    x, z : array_like
        Coordinates in m (broadcast together), 0 <= x <= a, 0 <= z <= L.
    t : float
        Time in days; t <= 0 gives the initial condition (h = h_r inside,
        top boundary head on z = L).
    rtol : float, optional
        Series truncation error in h is <= rtol * |h_r| (default 1e-10);
        the number of terms is :func:`n_terms` (t, rtol).
    nterms : int, optional
        Force this number of series terms.
    **params
        Overrides of :func:`params_default` (a, L, alpha, h_r, theta_r,
        theta_s, Ks).

    Returns
    -------
    ndarray
        h(x, z, t) = (1/alpha) ln(exp(alpha h_r) + hb(x, z, t)).
    """
    p = _params(params)
    hb = hbar(x, z, t, rtol=rtol, nterms=nterms, **params)
    # hb >= 0 exactly; clip round-off so that h -> h_r on the dry walls
    return _to_head(np.maximum(hb, 0.0), p)


def head3d(x, y, z, t, rtol=1e-10, nterms=None, b=15.24, **params):
    """Transient pressure head of Tracy's 3D box 0 <= x <= a, 0 <= y <= b, 0 <= z <= L (m).

    The top face holds h = (1/alpha) ln(exp(alpha h_r) + hb0 sin(pi x/a) sin(pi y/b)), the
    other faces h_r. The transformed equation c u_t = u_xx + u_yy + u_zz + alpha u_z with
    hb = sin(pi x/a) sin(pi y/b) f(z, t) gives f the 2D equation with (pi/a)^2 replaced by
    (pi/a)^2 + (pi/b)^2: the 2D series (:func:`hbar`) with that ``beta`` times
    sin(pi y/b). Its truncation bound holds as in 2D (|sin(pi y/b)| <= 1). Checked by
    :func:`check3d`.
    """
    p = _params({**params, "b": b})
    hb = hbar(x, z, t, rtol=rtol, nterms=nterms, **params, b=b) * np.sin(
        np.pi * np.asarray(y, float) / p["b"])
    return _to_head(np.maximum(hb, 0.0), p)


def check3d(t=0.5, n=200, seed=1, **params):
    """Residual of the 3D series in the transformed equation at ``n`` random interior points
    (central differences of hb, step 1e-3 of the box), its boundary values and t -> 0.

    Returns (max |c u_t - lap u - alpha u_z| / max |c u_t|, max boundary error in h (m),
    max |h - h_r| at t = 1e-4 day in the lower half)."""
    b = params.pop("b", 15.24)
    p = _params({**params, "b": b})
    rng = np.random.default_rng(seed)
    a, L = p["a"], p["L"]
    x, y, z = (rng.uniform(0.1, 0.9, n) * s for s in (a, b, L))
    u = lambda X, Y, Z, T: np.exp(p["alpha"] * head3d(X, Y, Z, T, b=b, rtol=1e-13,  # noqa: E731
                                                      **params))
    e = 1e-3 * min(a, b, L)
    dt = 1e-4 * t
    ut = (u(x, y, z, t + dt) - u(x, y, z, t - dt)) / (2 * dt)
    lap = sum((u(*(c + e * (k == i) for k, c in enumerate((x, y, z))), t)
               - 2 * u(x, y, z, t)
               + u(*(c - e * (k == i) for k, c in enumerate((x, y, z))), t)) / e ** 2
              for i in range(3))
    uz = (u(x, y, z + e, t) - u(x, y, z - e, t)) / (2 * e)
    res = np.abs(p["c"] * ut - lap - p["alpha"] * uz).max() / np.abs(p["c"] * ut).max()
    xs, ys = rng.uniform(0, a, n), rng.uniform(0, b, n)
    top = np.log(p["u_r"] + p["hb0"] * np.sin(np.pi * xs / a) * np.sin(np.pi * ys / b)) \
        / p["alpha"]
    bnd = max(np.abs(head3d(xs, ys, np.full(n, L), t, b=b, **params) - top).max(),
              np.abs(head3d(np.zeros(n), ys, z, t, b=b, **params) - p["h_r"]).max(),
              np.abs(head3d(xs, np.full(n, b), z, t, b=b, **params) - p["h_r"]).max(),
              np.abs(head3d(xs, ys, np.zeros(n), t, b=b, **params) - p["h_r"]).max())
    early = np.abs(head3d(x, y, 0.5 * z, 1e-4, b=b, **params) - p["h_r"]).max()
    return res, bnd, early


def theta(h, **params):
    """Gardner water content theta_r + (theta_s - theta_r) exp(alpha h).

    Parameters
    ----------
    h : array_like
        Pressure head in m.
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        Volumetric water content (-).
    """
    p = _params(params)
    return p["theta_r"] + (p["theta_s"] - p["theta_r"]) * np.exp(
        p["alpha"] * np.asarray(h, float))


def conductivity(h, **params):
    """Gardner conductivity K(h) = Ks exp(alpha h) in m/day.

    Parameters
    ----------
    h : array_like
        Pressure head in m.
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    ndarray
        Hydraulic conductivity (m/day).
    """
    p = _params(params)
    return p["Ks"] * np.exp(p["alpha"] * np.asarray(h, float))


# --------------------------------------------------------------------------
# Independent finite-difference checks
# --------------------------------------------------------------------------

def _grid(N, p):
    x = np.linspace(0.0, p["a"], N + 1)
    z = np.linspace(0.0, p["L"], N + 1)
    return x, z


def _fd_linear_operator(N, p):
    """Semi-discrete du/dt = A u + g for hb on the (N-1)^2 interior nodes.

    Unknown ordering k = j (N-1) + i (i along x, j along z).  A is
    (1/c)(D_xx + D_zz + alpha D_z) with 3-point second differences and the
    central first difference; g carries the top Dirichlet data.
    """
    x, z = _grid(N, p)
    dx, dz = p["a"] / N, p["L"] / N
    n = N - 1
    e = np.ones(n)
    d2x = sp.diags([e[:-1], -2 * e, e[:-1]], [-1, 0, 1]) / dx ** 2
    d2z = sp.diags([e[:-1], -2 * e, e[:-1]], [-1, 0, 1]) / dz ** 2
    d1z = sp.diags([-e[:-1], e[:-1]], [-1, 1]) / (2 * dz)
    Ix = sp.identity(n)
    A = (sp.kron(sp.identity(n), d2x) + sp.kron(d2z + p["alpha"] * d1z, Ix))
    A = (A / p["c"]).tocsc()
    top = p["hb0"] * np.sin(np.pi * x[1:-1] / p["a"])
    g = np.zeros(n * n)
    g[(n - 1) * n:] = (1 / dz ** 2 + p["alpha"] / (2 * dz)) * top / p["c"]
    X, Z = np.meshgrid(x[1:-1], z[1:-1])  # shape (n_z, n_x), matches k order
    return A, g, X.ravel(), Z.ravel()


def _semidiscrete_exact(N, times, p):
    """Exact-in-time solution of the semi-discrete linear system."""
    A, g, X, Z = _fd_linear_operator(N, p)
    us = spla.spsolve(A, -g)
    out, w, t0 = {}, -us, 0.0  # w = u - us, w(0) = -us
    for t in sorted(times):
        w = spla.expm_multiply(A * (t - t0), w)
        t0 = t
        out[t] = us + w
    return out, us, X, Z


def _crank_nicolson(N, dt, times, p, n_be=4):
    """CN for the semi-discrete system; first step as n_be BE sub-steps."""
    A, g, X, Z = _fd_linear_operator(N, p)
    I = sp.identity(A.shape[0], format="csc")
    be = spla.splu((I - (dt / n_be) * A).tocsc())
    lhs = spla.splu((I - 0.5 * dt * A).tocsc())
    rhs = (I + 0.5 * dt * A).tocsr()
    u = np.zeros(A.shape[0])
    for _ in range(n_be):
        u = be.solve(u + (dt / n_be) * g)
    nstep, out = 1, {}
    targets = {int(round(t / dt)): t for t in times}
    if 1 in targets:
        out[targets[1]] = u.copy()
    while nstep < max(targets):
        u = lhs.solve(rhs @ u + dt * g)
        nstep += 1
        if nstep in targets:
            out[targets[nstep]] = u.copy()
    return out


def _richards_mol(N, times, p, rtol=1e-9):
    """Nonlinear Richards in h (mixed form via theta'(h)), method of lines.

    Conservative 5-point scheme: face conductivity = arithmetic mean of the
    nodal K, flux K_f (dh/dn + n_z); Dirichlet nodes on the boundary.
    Integrated with scipy's BDF (sparse finite-difference Jacobian).
    """
    x, z = _grid(N, p)
    dx, dz = p["a"] / N, p["L"] / N
    al, Ks, dth = p["alpha"], p["Ks"], p["theta_s"] - p["theta_r"]
    H = np.full((N + 1, N + 1), p["h_r"])  # H[j, i]: j along z
    H[-1, :] = _to_head(p["hb0"] * np.sin(np.pi * x / p["a"]), p)
    H[-1, 0] = H[-1, -1] = p["h_r"]
    n = N - 1

    def rhs(_t, y):
        H[1:-1, 1:-1] = y.reshape(n, n)
        K = Ks * np.exp(al * H)
        Kx = 0.5 * (K[1:-1, 1:] + K[1:-1, :-1])  # faces i+1/2, rows 1..N-1
        Kz = 0.5 * (K[1:, 1:-1] + K[:-1, 1:-1])  # faces j+1/2, cols 1..N-1
        qx = Kx * (H[1:-1, 1:] - H[1:-1, :-1]) / dx
        qz = Kz * ((H[1:, 1:-1] - H[:-1, 1:-1]) / dz + 1.0)
        div = (qx[:, 1:] - qx[:, :-1]) / dx + (qz[1:, :] - qz[:-1, :]) / dz
        cap = al * dth * np.exp(al * H[1:-1, 1:-1])
        return (div / cap).ravel()

    e = np.ones(n)
    T = sp.diags([e[:-1], e, e[:-1]], [-1, 0, 1])
    S = (sp.kron(sp.identity(n), T) + sp.kron(T, sp.identity(n))) != 0
    y0 = np.full(n * n, p["h_r"])
    ts = sorted(times)
    sol = si.solve_ivp(rhs, (0.0, ts[-1]), y0, method="BDF", t_eval=ts,
                       rtol=rtol, atol=rtol * abs(p["h_r"]), jac_sparsity=S)
    if not sol.success:
        raise RuntimeError(sol.message)
    X, Z = np.meshgrid(x[1:-1], z[1:-1])
    return {t: sol.y[:, i] for i, t in enumerate(ts)}, X.ravel(), Z.ravel()


def _order(e):
    e = np.asarray(e, float)
    return np.log2(e[:-1] / e[1:])


def fd_check(times=(0.1, 0.5, 1.0, 5.0), verbose=True, **params):
    """Independent finite-difference verification of the series solution.

    Three checks, all on uniform N x N node grids and max-norms over the
    grid nodes:

    A. space: the linear hb equation with the 5-point Laplacian and central
       advection, integrated exactly in time (discrete steady state +
       ``scipy.sparse.linalg.expm_multiply``), N = 16, 32, 64, 128, vs
       :func:`hbar` / :func:`head`;
    B. time: Crank-Nicolson (Rannacher start) on N = 32 for dt = 0.1 /
       2^k, k = 0..4, vs the exact-in-time solution of A on the same grid;
    C. the nonlinear Richards equation in h (no Kirchhoff transform),
       method of lines + BDF, vs :func:`head` (error in theta and in h):
       C1 with the given parameters, N = 16, 32, 64; C2 the same with
       h_r = -3 m, N = 16, 32, 64, 128.

    Parameters
    ----------
    times : sequence of float, optional
        Output times in days (multiples of 0.1 for check B).
    verbose : bool, optional
        Print the tables.
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    dict
        Error tables ``"space"``, ``"time"``, ``"richards"`` (C1),
        ``"richards_mild"`` (C2), the observed orders ``"order_<table>"``
        of the last refinement, and ``"truncation"`` (series N vs 4N+50
        terms, max |dh|/|h_r|).
    """
    p = _params(params)
    times = tuple(float(t) for t in times)
    say = print if verbose else (lambda *a, **k: None)
    res = {}

    # ---- A: space --------------------------------------------------------
    t0 = time.perf_counter()
    say("A. space: linear hb FD (5-point + central advection), exact in "
        "time; max |error| at nodes")
    say("   %-5s" % "N" + "".join("  t=%-8g" % t for t in times)
        + "  steady    | h[m] t=%g" % times[min(2, len(times) - 1)])
    rows, semi32 = [], None
    for N in (16, 32, 64, 128):
        sd, us, X, Z = _semidiscrete_exact(N, times, p)
        if N == 32:
            semi32 = sd
        errs = [np.abs(sd[t] - hbar(X, Z, t, **params)).max() for t in times]
        errs.append(np.abs(us - steady_hbar(X, Z, **params)).max())
        tm = times[min(2, len(times) - 1)]
        hfd = _to_head(np.maximum(sd[tm], -p["u_r"] * (1 - 1e-15)), p)
        errs.append(np.abs(hfd - head(X, Z, tm, **params)).max())
        rows.append(errs)
        say("   %-5d" % N + "".join("  %.3e " % v for v in errs[:-1])
            + "| %.3e" % errs[-1])
    rows = np.array(rows)
    res["space"] = rows
    res["order_space"] = _order(rows)[-1]
    say("   order " + " ".join("%.2f" % o for o in _order(rows)[-1])
        + "   (%.1f s)" % (time.perf_counter() - t0))

    # ---- B: time ---------------------------------------------------------
    t0 = time.perf_counter()
    say("B. time: Crank-Nicolson (4 BE quarter steps first), N = 32, "
        "error vs exact-in-time semi-discrete solution")
    say("   %-8s" % "dt" + "".join("  t=%-8g" % t for t in times))
    rows = []
    for k in range(5):
        dt = 0.1 / 2 ** k
        cn = _crank_nicolson(32, dt, times, p)
        errs = [np.abs(cn[t] - semi32[t]).max() for t in times]
        rows.append(errs)
        say("   %-8g" % dt + "".join("  %.3e " % v for v in errs))
    rows = np.array(rows)
    res["time"] = rows
    res["order_time"] = _order(rows)[-1]
    say("   order   " + " ".join("  %.2f      " % o for o in _order(rows)[-1])
        + " (%.1f s)" % (time.perf_counter() - t0))

    # ---- C: nonlinear Richards in h --------------------------------------
    # C1 with the given parameters, C2 with a less dry h_r = -3 m (the
    # corner layer of the top head is then resolved on these grids).
    tm = times[min(2, len(times) - 1)]
    for tag, hr_c, Ns in (("C1", p["h_r"], (16, 32, 64)),
                          ("C2", -3.0, (16, 32, 64, 128))):
        t0 = time.perf_counter()
        pc = dict(params, h_r=hr_c)
        say("%s. nonlinear Richards in h (arith.-mean face K, MOL + BDF), "
            "h_r = %g m; max |theta error| at nodes, and |h error|"
            % (tag, hr_c))
        say("   %-5s" % "N" + "".join("  t=%-8g" % t for t in times)
            + "| h[m] t=%g" % tm)
        rows = []
        for N in Ns:
            hs, X, Z = _richards_mol(N, times, _params(pc))
            errs = [np.abs(theta(hs[t], **pc)
                           - theta(head(X, Z, t, **pc), **pc)).max()
                    for t in times]
            errs.append(np.abs(hs[tm] - head(X, Z, tm, **pc)).max())
            rows.append(errs)
            say("   %-5d" % N + "".join("  %.3e " % v for v in errs[:-1])
                + "| %.3e" % errs[-1])
        rows = np.array(rows)
        key = "richards" if tag == "C1" else "richards_mild"
        res[key] = rows
        res["order_" + key] = _order(rows)[-1]
        say("   order " + " ".join("%.2f" % o for o in _order(rows)[-1])
            + "   (%.1f s)" % (time.perf_counter() - t0))

    # ---- series self-consistency -----------------------------------------
    xs, zs = np.meshgrid(np.linspace(0, p["a"], 61),
                         np.linspace(0, p["L"], 61))
    worst = 0.0
    for t in (1e-4, 1e-2, 0.1, 1.0, 10.0):
        N = n_terms(t, **params)
        d = np.abs(head(xs, zs, t, **params)
                   - head(xs, zs, t, nterms=4 * N + 50, **params)).max()
        worst = max(worst, d / abs(p["h_r"]))
    say("series truncation self-check (N vs 4N+50 terms, t = 1e-4..10 day):"
        " max |dh|/|h_r| = %.1e" % worst)
    res["truncation"] = worst
    return res


def summary(verbose=True, n=241, **params):
    """Head range and distance from steady state for the given parameters.

    Parameters
    ----------
    verbose : bool, optional
        Print the figures.
    n : int, optional
        Nodes per side of the evaluation grid (boundary included).
    **params
        Overrides of :func:`params_default`.

    Returns
    -------
    dict
        ``range_box`` {t: max h - min h on the closed box}, ``range_mid``
        {t: same on the line z = L/2}, ``centre`` {t: h(a/2, L/2)} and
        ``dist`` {t: max |h(t) - h_steady|}; t = "steady" for the steady
        state.
    """
    p = _params(params)
    say = print if verbose else (lambda *a, **k: None)
    X, Z = np.meshgrid(np.linspace(0, p["a"], n), np.linspace(0, p["L"], n))
    hs = steady_head(X, Z, **params)
    out = dict(range_box={}, range_mid={}, centre={}, dist={})
    jm = (n - 1) // 2  # row z = L/2 (n odd)
    xc, zc = p["a"] / 2, p["L"] / 2
    for key, h, hc in [(0.5, head(X, Z, 0.5, **params),
                        head(xc, zc, 0.5, **params)),
                       ("steady", hs, steady_head(xc, zc, **params))]:
        out["range_box"][key] = h.max() - h.min()
        out["range_mid"][key] = h[jm].max() - h[jm].min()
        out["centre"][key] = float(hc)
    for t in (0.5, 1.0, 2.0, 5.0, 10.0):
        out["dist"][t] = np.abs(head(X, Z, t, **params) - hs).max()
    say("parameters: " + ", ".join("%s=%g" % (k, p[k]) for k in _DEFAULTS))
    say("derived: c=%.5g day/m^2, exp(alpha h_r)=%.4g, hb0=%.6g, "
        "beta=%.5g 1/m, gam_1=%.5g 1/day"
        % (p["c"], p["u_r"], p["hb0"], p["beta"], decay_rates(1, **params)))
    for key in (0.5, "steady"):
        lab = "t = 0.5 day" if key == 0.5 else "steady     "
        say("%s: max h - min h = %.4g m (box), %.4g m (z = L/2); "
            "h(a/2, L/2) = %.4g m" % (lab, out["range_box"][key],
                                      out["range_mid"][key],
                                      out["centre"][key]))
    for t, d in out["dist"].items():
        say("t = %-4g day: max |h - h_steady| = %.3e m" % (t, d))
    say("terms used (rtol 1e-10): " + ", ".join(
        "t=%g: %d" % (t, n_terms(t, **params))
        for t in (0.01, 0.05, 0.1, 0.2, 0.5, 1, 2)))
    return out


def main(argv=None):
    """Command line: ``--check`` runs :func:`fd_check`; always prints
    :func:`summary`."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="run the finite-difference verification")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    summary()
    if args.check:
        fd_check()
    print("total %.1f s" % (time.perf_counter() - t0))


if __name__ == "__main__":
    main()
