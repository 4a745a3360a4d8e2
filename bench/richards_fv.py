"""Independent 1D Richards-equation reference solver (cell-centred finite volumes).

This module is a stand-alone reference used to validate other Richards
solvers.  It depends only on numpy and scipy and deliberately does not import
anything from the package it validates.

Physics
-------
Vertical column ``0 <= z <= L`` with ``z`` pointing upward, pressure head
``h`` (m), total head ``H = h + z``.  Mixed-form Richards equation::

    d theta(h)/dt + Ss * S(h) * dh/dt = d/dz ( K(h) * (dh/dz + 1) )

with ``S = theta/theta_s`` the saturation and ``Ss`` an optional specific
storage (1/m).  The Darcy flux (positive upward) is ``q_z = -K (dh/dz + 1)``.

Soils
-----
* van Genuchten-Mualem (``"vgm"``)::

      Se = (1 + (alpha |h|)^n)^(-m)   (h < 0),  Se = 1  (h >= 0),  m = 1 - 1/n
      theta = theta_r + (theta_s - theta_r) Se
      K = Ks Se^l (1 - (1 - Se^(1/m))^m)^2

* Gardner (``"gardner"``)::

      K = Ks exp(alpha h),  theta = theta_r + (theta_s - theta_r) exp(alpha h)
      (h < 0);   K = Ks, theta = theta_s (h >= 0)

Discretisation
--------------
``N`` uniform cells, cell centres ``z_i = (i + 1/2) L/N``.  Interior face
conductivities: arithmetic mean ``(K_i + K_{i+1})/2`` (default), optionally
geometric ``sqrt(K_i K_{i+1})`` or upstream (K of the cell with the larger
total head).  A Dirichlet boundary value is imposed *at the face* (z = 0 or
z = L); the boundary flux uses the one-sided difference over half a cell,
``(h_cell - h_b)/(dz/2)``, with the face conductivity taken as the same mean
(arithmetic by default) of ``K(h_b)`` and ``K(h_cell)``.

Time integration is by the method of lines with
:func:`scipy.integrate.solve_ivp` (``Radau`` by default, ``BDF`` possible)
with an analytic sparse (tridiagonal + 2 entries) Jacobian; alternatively
(``jac="fd"``) a finite-difference Jacobian with the same ``jac_sparsity``
pattern.  The cumulative
boundary volumes are integrated as two extra ODE components.

Mass conservation / formulations
--------------------------------
``formulation="theta"`` (the default when ``Ss == 0``): the unknowns are the
cell water contents, stored as the deficits ``theta_s - theta_i`` (full
relative precision near saturation); ``h_i`` is obtained from the analytic
inverse of the retention curve.  The semi-discrete system is then
``d theta_i/dt = (q_{i-1/2} - q_{i+1/2})/dz`` and
``sum_i theta_i dz - cum_top + cum_bottom`` is a *linear* invariant of the ODE.
Runge-Kutta (Radau IIA) and BDF methods preserve linear invariants exactly,
so the balance error is only limited by the Newton-iteration tolerance and
round-off (typically 1e-10 relative or better).  Limitation: the cells must
stay unsaturated (theta < theta_s); with ``Ss = 0`` a saturated cell has no
storage and ``h`` is not a function of ``theta``.  A terminal event stops
the integration with a RuntimeError if a cell comes within 1e-9 (relative)
of saturation -- use ``formulation="h"`` with ``Ss > 0`` for ponded or
saturated problems.

``formulation="h"`` (used automatically when ``Ss > 0``): the unknowns are
``h_i`` and ``dh_i/dt = (q_{i-1/2} - q_{i+1/2}) / (dz * Ceff(h_i))`` with
``Ceff = dtheta/dh + Ss S``.  Saturated cells are allowed if ``Ss > 0``
(with ``Ss = 0`` the capacity is floored at ``c_floor``).  The storage
``theta(h) + Ss G(h)`` (``G = int_0^h S dh'``) is a non-linear function of
the unknowns, so the balance error reflects the time-integration error; it
is reported so the user can judge.

Atmospheric (limited-flux) top boundary
---------------------------------------
For a top ``{"type": "flux", "q": q, "h_max": hmax, "h_min": hmin}``
the actual infiltration rate is, at every right-hand-side evaluation::

    I = q
    if hmax is not None:  I = min(I, I_D(hmax))     # ponding limit
    if hmin is not None:  I = max(I, I_D(hmin))     # evaporation limit

where ``I_D(hs) = K_f(hs, h_top) ((hs - h_top)/(dz/2) + 1)`` is the Darcy
infiltration that a surface head ``hs`` would produce.  This is the
continuous form of the HYDRUS switching rule: the surface becomes a
Dirichlet face ``h = hmax`` (``hmin``) as soon as the soil cannot take
(deliver) ``|q|``, and returns to the flux condition when the Darcy flux of
the Dirichlet value would exceed the prescribed flux in magnitude.  The
switching instants are located precisely with solve_ivp events and returned
in ``res["events"]``.

Note that the limited evaporation flux depends on the face conductivity:
with the arithmetic mean the evaporation limit ``I_D(h_min)`` is dominated
by ``K(h_cell)/2 * (h_cell - h_min)/(dz/2)`` and converges only slowly in
``dz``; with the geometric mean ``K(h_min)`` (about 1e-18 m/day at
-1000 m for the test soil) nearly shuts the surface.

Sign conventions of the results
-------------------------------
``top_flux`` / ``cum_top``: water entering the column through the top
(positive = infiltration, negative = evaporation).  ``bottom_flux`` /
``cum_bottom``: water leaving the column through the bottom (positive =
drainage downward out of the column).  Boundary *inputs* follow the brief:
a prescribed flux ``q`` is positive into the column at both ends.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy import sparse
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import hyp2f1

__all__ = ["Soil", "solve", "front_position", "interp_profile",
           "gardner_steady_exact"]

_TINY_SE = 1e-300


# ---------------------------------------------------------------------------
# soil models
# ---------------------------------------------------------------------------
class Soil:
    """Vectorised soil hydraulic functions.

    Parameters
    ----------
    soil : dict
        ``{"model": "vgm", "alpha", "n", "Ks", "theta_s", "theta_r", "l"}``
        (``l`` defaults to 0.5) or
        ``{"model": "gardner", "alpha", "Ks", "theta_s", "theta_r"}``.
        Units: alpha 1/m, Ks m/day, theta dimensionless.
    """

    def __init__(self, soil):
        self.model = soil.get("model", "vgm").lower()
        self.alpha = float(soil["alpha"])
        self.Ks = float(soil["Ks"])
        self.ts = float(soil["theta_s"])
        self.tr = float(soil["theta_r"])
        self.dt = self.ts - self.tr
        if self.model in ("vgm", "vg", "van_genuchten"):
            self.model = "vgm"
            self.n = float(soil["n"])
            self.m = 1.0 - 1.0 / self.n
            self.l = float(soil.get("l", 0.5))
        elif self.model == "gardner":
            pass
        else:
            raise ValueError("unknown soil model %r" % soil.get("model"))

    # effective saturation --------------------------------------------------
    def Se(self, h):
        """Effective saturation Se(h) in [0, 1]."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        hn = np.where(neg, h, -1.0)
        if self.model == "vgm":
            se = (1.0 + (self.alpha * -hn) ** self.n) ** (-self.m)
        else:
            se = np.exp(self.alpha * hn)
        return np.where(neg, se, 1.0)

    def deficit(self, h):
        """theta_s - theta(h), evaluated without cancellation near h = 0."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        hn = np.where(neg, h, -1.0)
        if self.model == "vgm":
            an = (self.alpha * -hn) ** self.n
            x = -np.expm1(-self.m * np.log1p(an))
        else:
            x = -np.expm1(self.alpha * hn)
        return np.where(neg, self.dt * x, 0.0)

    def theta(self, h):
        """Volumetric water content theta(h)."""
        return self.tr + self.dt * self.Se(h)

    def S(self, h):
        """Saturation theta/theta_s (multiplies Ss in the storage term)."""
        return self.theta(h) / self.ts

    def C(self, h):
        """Moisture capacity dtheta/dh (0 for h >= 0)."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        a = self.alpha * np.where(neg, -h, 1.0)
        if self.model == "vgm":
            an = a ** self.n
            c = (self.dt * self.alpha * self.m * self.n * an / a
                 * (1.0 + an) ** (-self.m - 1.0))
        else:
            c = self.dt * self.alpha * np.exp(-a)
        return np.where(neg, c, 0.0)

    def K(self, h):
        """Hydraulic conductivity K(h) (m/day)."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        hn = np.where(neg, h, -1.0)
        if self.model == "vgm":
            an = (self.alpha * -hn) ** self.n
            # x = Se^(1/m) = 1/(1 + an), 1 - x = an/(1 + an);
            # 1 - (1 - x)^m is evaluated without cancellation
            with np.errstate(divide="ignore"):
                l1mx = np.log(an) - np.log1p(an)
            se = np.exp(-self.m * np.log1p(an))
            f = -np.expm1(self.m * l1mx)
            k = self.Ks * se ** self.l * f * f
        else:
            k = self.Ks * np.exp(self.alpha * hn)
        return np.where(neg, k, self.Ks)

    def K_dK(self, h):
        """K(h) and dK/dh (used by the analytic Jacobian)."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        hn = np.where(neg, h, -1.0)
        if self.model == "vgm":
            a = -hn
            an = (self.alpha * a) ** self.n
            with np.errstate(divide="ignore"):
                l1mx = np.log(an) - np.log1p(an)          # log(1 - x)
            lx = -np.log1p(an)                            # log x
            se = np.exp(self.m * lx)
            f = -np.expm1(self.m * l1mx)
            dx = self.n * an / (a * (1.0 + an) ** 2)      # dx/dh
            dse = self.m * np.exp((self.m - 1.0) * lx) * dx
            df = self.m * np.exp((self.m - 1.0) * l1mx) * dx
            sl = se ** self.l
            k = self.Ks * sl * f * f
            if self.l != 0:
                dk = self.Ks * (self.l * sl / se * dse * f * f
                                + 2.0 * sl * f * df)
            else:
                dk = self.Ks * 2.0 * f * df
        else:
            k = self.Ks * np.exp(self.alpha * hn)
            dk = self.alpha * k
        return np.where(neg, k, self.Ks), np.where(neg, dk, 0.0)

    def h_of_deficit(self, dv):
        """Inverse retention curve in terms of the deficit theta_s - theta.

        Using the deficit keeps full relative precision close to
        saturation, where ``theta_s - theta`` is tiny.  ``dv <= 0`` maps to
        ``h = 0``.
        """
        x = np.clip(np.asarray(dv, dtype=float) / self.dt, 0.0,
                    1.0 - 1e-16)                  # x = 1 - Se
        lse = np.log1p(-x)                        # log Se <= 0
        if self.model == "vgm":
            y = np.expm1(-lse / self.m)           # (alpha|h|)^n
            return -(y ** (1.0 / self.n)) / self.alpha
        return lse / self.alpha

    def h_of_theta(self, theta):
        """Analytic inverse of the retention curve (h <= 0).

        ``theta`` is clipped to ``(theta_r, theta_s]``; ``theta >= theta_s``
        maps to ``h = 0``.
        """
        se = (np.asarray(theta, dtype=float) - self.tr) / self.dt
        se = np.clip(se, _TINY_SE, 1.0)
        lse = np.log(se)                      # <= 0
        if self.model == "vgm":
            # (alpha|h|)^n = Se^(-1/m) - 1
            y = np.expm1(-lse / self.m)
            return -(y ** (1.0 / self.n)) / self.alpha
        return lse / self.alpha

    def G(self, h):
        """G(h) = int_0^h S(h') dh'  (specific-storage part of the storage)."""
        h = np.asarray(h, dtype=float)
        neg = h < 0
        hn = np.where(neg, h, -1.0)
        if self.model == "vgm":
            a = -hn
            ise = -a * hyp2f1(self.m, 1.0 / self.n, 1.0 + 1.0 / self.n,
                              -(self.alpha * a) ** self.n)
        else:
            ise = np.expm1(self.alpha * hn) / self.alpha
        g = (self.tr * hn + self.dt * ise) / self.ts
        return np.where(neg, g, h)


# ---------------------------------------------------------------------------
# face conductivity
# ---------------------------------------------------------------------------
def _face_flux(kmean, KL, KR, dKL, dKR, hL, hR, zL, zR, dist):
    """Upward flux -Kf ((hR - hL)/dist + 1) and its derivatives in hL, hR."""
    HL, HR = hL + zL, hR + zR
    g = (hR - hL) / dist + 1.0
    if kmean == "arithmetic":
        Kf = 0.5 * (KL + KR)
        dfL, dfR = 0.5 * dKL, 0.5 * dKR
    elif kmean == "geometric":
        Kf = np.sqrt(KL * KR)
        with np.errstate(divide="ignore", invalid="ignore"):
            dfL = np.where(KL > 0, 0.5 * Kf * dKL / KL, 0.0)
            dfR = np.where(KR > 0, 0.5 * Kf * dKR / KR, 0.0)
    elif kmean == "upstream":
        up = HL > HR
        Kf = np.where(up, KL, KR)
        dfL = np.where(up, dKL, 0.0)
        dfR = np.where(up, 0.0, dKR)
    else:
        raise ValueError("kmean must be 'arithmetic', 'geometric' or "
                         "'upstream'")
    q = -Kf * g
    return q, -dfL * g + Kf / dist, -dfR * g - Kf / dist


# ---------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------
class _Column:
    def __init__(self, L, N, soil, top, bottom, Ss, kmean, formulation,
                 c_floor, storage="saturation"):
        self.L = float(L)
        self.N = int(N)
        self.dz = self.L / self.N
        self.z = (np.arange(self.N) + 0.5) * self.dz
        self.soil = soil if isinstance(soil, Soil) else Soil(soil)
        self.top = dict(top)
        self.bottom = dict(bottom)
        self.Ss = float(Ss)
        if storage not in ("saturation", "constant"):
            raise ValueError("storage must be 'saturation' or 'constant'")
        self.storage_form = storage
        self.kmean = kmean
        self.form = formulation
        self.c_floor = c_floor
        for name, bc in (("top", self.top), ("bottom", self.bottom)):
            t = bc.get("type")
            if t not in ("head", "flux", "free_drainage"):
                raise ValueError("%s boundary: unknown type %r" % (name, t))
        if self.top["type"] == "free_drainage":
            raise ValueError("free drainage is only available at the bottom")
        # K of the fixed boundary/limit heads, evaluated once
        self._Kfix = {}
        for bc in (self.top, self.bottom):
            for key in ("h", "h_max", "h_min"):
                if bc.get(key) is not None:
                    v = float(bc[key])
                    self._Kfix[v] = float(self.soil.K(v))

    def _Kb(self, hb):
        k = self._Kfix.get(hb)
        return float(self.soil.K(hb)) if k is None else k

    # state <-> heads -------------------------------------------------------
    def heads(self, u):
        if self.form == "theta":
            return self.soil.h_of_deficit(u)
        return u

    def storage(self, u):
        """Water volume per unit area stored in the column (from state)."""
        if self.form == "theta":
            return float(np.sum(self.soil.ts - u) * self.dz)
        h = u
        w = self.soil.theta(h)
        if self.Ss > 0:
            w = w + self.Ss * (h if self.storage_form == "constant" else self.soil.G(h))
        return float(np.sum(w) * self.dz)

    # boundary fluxes -------------------------------------------------------
    def _top_face(self, hs, hc, Kc, dKc):
        """Upward flux through the top face for surface head hs, d/dh_cell."""
        q, dqc, _ = _face_flux(self.kmean, Kc, self._Kb(hs), dKc, 0.0,
                               hc, hs, self.z[-1], self.L, 0.5 * self.dz)
        return q, dqc

    def _bottom_face(self, hb, hc, Kc, dKc):
        """Upward flux through the bottom face for face head hb, d/dh_cell."""
        q, _, dqc = _face_flux(self.kmean, self._Kb(hb), Kc, 0.0, dKc,
                               hb, hc, 0.0, self.z[0], 0.5 * self.dz)
        return q, dqc

    def top_darcy_in(self, hs, htop, Ktop=None):
        """Infiltration I_D(hs) produced by a surface head hs (into column)."""
        if Ktop is None:
            Ktop = self.soil.K(htop)
        return -self._top_face(hs, htop, Ktop, 0.0)[0]

    def top_inflow(self, htop, Ktop, dKtop=0.0):
        """Actual infiltration I through the top, state, and dI/dh_top."""
        bc = self.top
        if bc["type"] == "head":
            q, dq = self._top_face(float(bc["h"]), htop, Ktop, dKtop)
            return -q, 0, -dq
        I, dI, state = float(bc["q"]), 0.0, 0
        hmax = bc.get("h_max")
        hmin = bc.get("h_min")
        if hmax is not None:
            q, dq = self._top_face(float(hmax), htop, Ktop, dKtop)
            if -q < I:
                I, dI, state = -q, -dq, 1
        if hmin is not None:
            q, dq = self._top_face(float(hmin), htop, Ktop, dKtop)
            if -q > I:
                I, dI, state = -q, -dq, -1
        return I, state, dI

    def bottom_inflow(self, h0, K0, dK0=0.0):
        """Upward flux through z = 0 (positive = into the column), d/dh0."""
        bc = self.bottom
        if bc["type"] == "head":
            return self._bottom_face(float(bc["h"]), h0, K0, dK0)
        if bc["type"] == "flux":
            return float(bc["q"]), 0.0
        return -K0, -dK0  # free drainage: unit gradient, downward K(h_cell)

    # right-hand side and Jacobian -------------------------------------------
    def _balance(self, h, jac):
        """Storage rates s_i = (q_{i-1/2} - q_{i+1/2})/dz and derivatives."""
        N, dz = self.N, self.dz
        if jac:
            K, dK = self.soil.K_dK(h)
        else:
            K, dK = self.soil.K(h), np.zeros(N)
        qf, dqL, dqR = _face_flux(self.kmean, K[:-1], K[1:], dK[:-1],
                                  dK[1:], h[:-1], h[1:], self.z[:-1],
                                  self.z[1:], dz)
        q_bot, dqb = self.bottom_inflow(h[0], K[0], dK[0])
        I_top, _, dIt = self.top_inflow(h[-1], K[-1], dK[-1])
        s = np.empty(N)
        s[0] = q_bot
        s[1:] = qf
        s[:-1] -= qf
        s[-1] += I_top
        s /= dz
        if not jac:
            return s, q_bot, I_top, None
        lower = dqL / dz                     # ds_{i+1}/dh_i
        upper = -dqR / dz                    # ds_i/dh_{i+1}
        diag = np.empty(N)
        diag[0] = dqb
        diag[1:] = dqR
        diag[:-1] -= dqL
        diag[-1] += dIt
        diag /= dz
        return s, q_bot, I_top, (lower, diag, upper, dqb, dIt)

    def _ceff(self, h):
        ceff = self.soil.C(h)
        if self.Ss > 0:
            ceff = ceff + self.Ss * (1.0 if self.storage_form == "constant"
                                     else self.soil.S(h))
        else:
            ceff = np.maximum(ceff, self.c_floor)
        return ceff

    def rhs(self, t, y):
        N = self.N
        h = self.heads(y[:N])
        s, q_bot, I_top, _ = self._balance(h, False)
        dy = np.empty(N + 2)
        if self.form == "theta":
            dy[:N] = -s                   # unknown = deficit theta_s - theta
        else:
            dy[:N] = s / self._ceff(h)
        dy[N] = I_top
        dy[N + 1] = -q_bot
        return dy

    def _pattern(self):
        N = self.N
        i = np.arange(N)
        rows = np.concatenate((i[1:], i, i[:-1], [N, N + 1]))
        cols = np.concatenate((i[:-1], i, i[1:], [N - 1, 0]))
        return rows, cols

    def sparsity(self):
        rows, cols = self._pattern()
        return sparse.csc_matrix((np.ones(len(rows)), (rows, cols)),
                                 shape=(self.N + 2, self.N + 2))

    def jac(self, t, y):
        """Analytic Jacobian (sparse, CSC)."""
        N = self.N
        u = y[:N]
        h = self.heads(u)
        s, _, _, (lo, di, up, dqb, dIt) = self._balance(h, True)
        if self.form == "theta":
            # dh/dv = -1/C ; dv/dt = -s  =>  J = ds/dh / C (column scaling)
            C = self.soil.C(h)
            w = np.where(C > 0, 1.0 / np.where(C > 0, C, 1.0), 0.0)
            dhdu = -w
            rs = -1.0                        # row sign (dv/dt = -s)
            lo_, di_, up_ = rs * lo * dhdu[:-1], rs * di * dhdu, \
                rs * up * dhdu[1:]
        else:
            ce = self._ceff(h)
            dhdu = np.ones(N)
            # d/dh of 1/Ceff: numerical derivative of the capacity (diagonal)
            dh = 1e-7 * np.maximum(np.abs(h), 1e-3)
            dce = (self._ceff(h + dh) - self._ceff(h - dh)) / (2 * dh)
            lo_ = lo / ce[1:]
            up_ = up / ce[:-1]
            di_ = di / ce - s * dce / ce ** 2
        data = np.concatenate((lo_, di_, up_,
                               [dIt * dhdu[-1], -dqb * dhdu[0]]))
        rows, cols = self._pattern()
        return sparse.csc_matrix((data, (rows, cols)), shape=(N + 2, N + 2))

    # events for the limited top flux ---------------------------------------
    def events(self):
        bc = self.top
        evs, names = [], []
        if bc["type"] != "flux":
            return evs, names
        q = float(bc["q"])
        for key in ("h_max", "h_min"):
            lim = bc.get(key)
            if lim is None:
                continue

            def ev(t, y, lim=lim):
                ht = self.heads(y[self.N - 1:self.N])[0]
                return float(self.top_darcy_in(lim, ht)) - q
            ev.terminal = False
            ev.direction = 0
            evs.append(ev)
            names.append(key)
        return evs, names

    # face heads (post-processing) ------------------------------------------
    def _solve_face(self, fun, target, h_guess):
        """Solve fun(hb) = target for hb, fun increasing."""
        lo, hi = h_guess - 1.0, h_guess + 1.0
        flo, fhi = fun(lo) - target, fun(hi) - target
        k = 0
        while flo > 0 and k < 60:
            lo = h_guess - 2.0 ** (k + 1)
            flo = fun(lo) - target
            k += 1
        k = 0
        while fhi < 0 and k < 60:
            hi = h_guess + 2.0 ** (k + 1)
            fhi = fun(hi) - target
            k += 1
        if flo > 0 or fhi < 0:
            return np.nan
        return brentq(lambda x: fun(x) - target, lo, hi, xtol=1e-14,
                      rtol=1e-13, maxiter=200)

    def top_face_head(self, htop):
        bc = self.top
        if bc["type"] == "head":
            return float(bc["h"])
        I, state, _ = self.top_inflow(htop, self.soil.K(htop))
        if state == 1:
            return float(bc["h_max"])
        if state == -1:
            return float(bc["h_min"])
        return self._solve_face(lambda hs: float(self.top_darcy_in(hs, htop)),
                                I, htop)

    def bottom_face_head(self, h0):
        bc = self.bottom
        if bc["type"] == "head":
            return float(bc["h"])
        if bc["type"] == "free_drainage":
            return float(h0)
        K0 = self.soil.K(h0)
        f = lambda hb: float(self._bottom_face(hb, h0, K0, 0.0)[0])
        return self._solve_face(f, float(bc["q"]), h0)


# ---------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------
def solve(L, N, soil, top, bottom, h0, times, Ss=0.0, rtol=1e-9, atol=1e-11,
          kmean="arithmetic", method="Radau", formulation="auto",
          c_floor=1e-10, max_step=np.inf, first_step=None, jac="analytic",
          storage="saturation"):
    """Solve the 1D Richards equation on a vertical column.

    Parameters
    ----------
    L : float
        Column height (m); ``z`` runs upward from 0 (bottom) to ``L`` (top).
    N : int
        Number of uniform cells (cell centres at ``(i + 0.5) L/N``).
    soil : dict or Soil
        Soil description, see :class:`Soil`.
    top, bottom : dict
        Boundary conditions, one of ``{"type": "head", "h": value}``,
        ``{"type": "flux", "q": value, "h_max": 0.0 or None,
        "h_min": None or value}`` (``q`` in m/day, positive into the column at
        both ends; the limits are used at the top only) or
        ``{"type": "free_drainage"}`` (bottom only).
    h0 : callable
        Initial pressure head ``h0(z)`` (vectorised over an array of z).
    times : sequence of float
        Output times (days), integration starts at ``t = 0``.
    Ss : float, optional
        Specific storage (1/m), default 0.
    storage : {"saturation", "constant"}, optional
        ``"saturation"`` (HYDRUS): the storage term is ``Ss S(h) dh/dt``;
        ``"constant"``: ``Ss dh/dt`` (the C_l h of eqs. 28-29 of Lian et al. 2021,
        as sphpetsc stores it).
    rtol, atol : float, optional
        solve_ivp tolerances (atol applies to theta or h depending on the
        formulation, and to the cumulative volumes).
    kmean : {"arithmetic", "geometric", "upstream"}, optional
        Face-conductivity average, used at interior and Dirichlet faces.
    method : {"Radau", "BDF"}, optional
        Implicit solve_ivp integrator.
    formulation : {"auto", "theta", "h"}, optional
        ``"theta"``: water contents as unknowns (mass conservative up to the
        Newton tolerance, requires unsaturated cells and ``Ss == 0``);
        ``"h"``: pressure heads as unknowns with capacity ``C + Ss S``.
        ``"auto"`` picks ``"theta"`` if ``Ss == 0`` else ``"h"``.
    c_floor : float, optional
        Lower bound of the capacity in the ``"h"`` formulation with
        ``Ss == 0`` (avoids division by zero in saturated cells).
    max_step, first_step : float, optional
        Passed to solve_ivp.
    jac : {"analytic", "fd"}, optional
        Analytic sparse Jacobian (default) or finite differences with the
        tridiagonal ``jac_sparsity`` pattern.

    Returns
    -------
    dict
        ``z`` (N,) cell centres; ``times`` (T,); ``h``, ``theta`` (T, N);
        ``top_flux`` (T,) actual flux into the column through the top
        (m/day); ``bottom_flux`` (T,) flux out of the column through the
        bottom (m/day, positive downward/out); ``cum_top``, ``cum_bottom``
        (T,) the corresponding cumulative volumes per unit area (m);
        ``storage`` (T,) water volume in the column (m); ``balance_error``
        (T,) relative mass-balance error
        ``|dW - (cum_top - cum_bottom)| / max(|dW|, |cum_top| + |cum_bottom|)``;
        ``balance_error_abs`` (T,) the signed absolute error (m);
        ``h_top_face``, ``h_bottom_face`` (T,) pressure head at the
        boundary faces (prescribed, limit value, or the value reproducing
        the boundary flux); ``top_state`` (T,) 0 = prescribed flux,
        1 = ponding limit active, -1 = evaporation limit active;
        ``events`` dict mapping ``"h_max"``/``"h_min"`` to arrays of times
        at which the corresponding limit switches on or off, plus
        ``"<name>_cum_top"`` the cumulative top volume at those times, and
        ``"initial_state"`` (top state at t = 0; a limit that is active from
        the start produces no switching event);
        ``wall`` (s); ``formulation``; ``nfev``, ``njev``, ``nlu``;
        ``L``, ``N``, ``dz``.
    """
    t_wall = time.perf_counter()
    if formulation == "auto":
        formulation = "theta" if Ss == 0 else "h"
    if formulation not in ("theta", "h"):
        raise ValueError("formulation must be 'auto', 'theta' or 'h'")
    if formulation == "theta" and Ss != 0:
        raise ValueError("formulation='theta' requires Ss == 0; use 'h'")
    col = _Column(L, N, soil, top, bottom, Ss, kmean, formulation, c_floor, storage)
    sl = col.soil

    times = np.asarray(times, dtype=float)
    order = np.argsort(times)
    t_sorted = times[order]
    t_end = float(t_sorted[-1])

    hinit = np.asarray(h0(col.z), dtype=float) * np.ones(col.N)
    y0 = np.zeros(col.N + 2)
    if formulation == "theta":
        y0[:col.N] = sl.deficit(hinit)                # theta_s - theta
        if np.any(hinit >= 0):
            warnings.warn("initial condition has saturated cells; "
                          "formulation='theta' cannot represent h > 0")
    else:
        y0[:col.N] = hinit
    W0 = col.storage(y0[:col.N])

    evs, names = col.events()
    if formulation == "theta":
        # stop if a cell approaches saturation (theta formulation invalid)
        def ev_sat(t, y):
            return float(np.min(y[:col.N])) - 1e-9 * sl.dt
        ev_sat.terminal = True
        ev_sat.direction = -1
        evs = evs + [ev_sat]
    kw = {}
    if jac == "analytic":
        kw["jac"] = col.jac
    elif jac == "fd":
        kw["jac_sparsity"] = col.sparsity()
    else:
        raise ValueError("jac must be 'analytic' or 'fd'")
    if first_step is not None:
        kw["first_step"] = first_step
    sol = solve_ivp(col.rhs, (0.0, t_end), y0, method=method,
                    t_eval=t_sorted, rtol=rtol, atol=atol,
                    events=evs or None,
                    max_step=max_step, **kw)
    if sol.status == 1:
        raise RuntimeError(
            "a cell reached saturation at t = %.6g; formulation='theta' "
            "cannot represent saturated cells -- use formulation='h' with "
            "Ss > 0" % sol.t_events[-1][0])
    if sol.status != 0:
        raise RuntimeError("solve_ivp failed: %s" % sol.message)

    Y = np.empty((len(times), col.N + 2))
    Y[order] = sol.y.T
    U = Y[:, :col.N]
    Hh = np.array([col.heads(u) for u in U])
    TH = sl.ts - U if formulation == "theta" else sl.theta(Hh)
    cum_top = Y[:, col.N].copy()
    cum_bot = Y[:, col.N + 1].copy()

    top_flux = np.empty(len(times))
    bot_flux = np.empty(len(times))
    top_state = np.zeros(len(times), dtype=int)
    h_top_face = np.empty(len(times))
    h_bot_face = np.empty(len(times))
    W = np.empty(len(times))
    for k in range(len(times)):
        hk = Hh[k]
        Kt = sl.K(hk[-1])
        top_flux[k], top_state[k], _ = col.top_inflow(hk[-1], Kt)
        bot_flux[k] = -col.bottom_inflow(hk[0], sl.K(hk[0]))[0]
        h_top_face[k] = col.top_face_head(hk[-1])
        h_bot_face[k] = col.bottom_face_head(hk[0])
        W[k] = col.storage(U[k])
    dW = W - W0
    err = dW - (cum_top - cum_bot)
    scale = np.maximum(np.abs(dW), np.abs(cum_top) + np.abs(cum_bot))
    rel = np.where(scale > 0, np.abs(err) / np.where(scale > 0, scale, 1.0),
                   0.0)

    events = {}
    if names:
        h_init = col.heads(y0[:col.N])
        events["initial_state"] = col.top_inflow(h_init[-1],
                                                 sl.K(h_init[-1]))[1]
        for name, te, ye in zip(names, sol.t_events, sol.y_events):
            events[name] = np.asarray(te)
            events[name + "_cum_top"] = (np.asarray(ye)[:, col.N]
                                         if len(te) else np.zeros(0))

    if formulation == "theta" and np.any(U <= 0):
        warnings.warn("a cell reached saturation; the theta formulation is "
                      "not valid there (use formulation='h' with Ss > 0)")

    return {
        "z": col.z, "times": times, "h": Hh, "theta": TH,
        "top_flux": top_flux, "bottom_flux": bot_flux,
        "cum_top": cum_top, "cum_bottom": cum_bot,
        "storage": W, "balance_error": rel, "balance_error_abs": err,
        "h_top_face": h_top_face, "h_bottom_face": h_bot_face,
        "top_state": top_state, "events": events,
        "wall": time.perf_counter() - t_wall, "formulation": formulation,
        "nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu,
        "L": col.L, "N": col.N, "dz": col.dz,
    }


def front_position(z, theta, theta_init):
    """Height of the wetting front.

    The front is where ``d = theta - theta_init`` crosses half of its value
    in the top cell, searching downward from the top and interpolating
    linearly between cell centres.

    Parameters
    ----------
    z : array_like (N,)
        Cell-centre heights (increasing).
    theta : array_like (N,)
        Water content profile.
    theta_init : float or array_like (N,)
        Initial water content profile.

    Returns
    -------
    float
        Height of the front (m); ``nan`` if ``d`` never falls below half
        its top value (e.g. no change at the top).
    """
    z = np.asarray(z, dtype=float)
    d = np.asarray(theta, dtype=float) - np.asarray(theta_init, dtype=float)
    d = d * np.ones_like(z)
    target = 0.5 * d[-1]
    if target == 0:
        return np.nan
    s = np.sign(target)
    # walking down from the top, the first cell below the target; all cells
    # above it are at or above the target, so the first crossing is used
    below = np.nonzero(s * d < s * target)[0]
    if below.size == 0:
        return np.nan
    i = below[-1]
    d0, d1 = d[i], d[i + 1]
    return float(z[i] + (target - d0) / (d1 - d0) * (z[i + 1] - z[i]))


def interp_profile(res, z_query, k):
    """Linear interpolation of the pressure head of output ``k``.

    The boundary-face heads (``res["h_bottom_face"]`` at z = 0 and
    ``res["h_top_face"]`` at z = L) are included as nodes, so the
    interpolation is also correct in the half cells next to the ends.

    Parameters
    ----------
    res : dict
        Result of :func:`solve`.
    z_query : array_like
        Heights (m) in ``[0, L]``.
    k : int
        Output index.

    Returns
    -------
    numpy.ndarray
        ``h`` at ``z_query``.
    """
    zn = np.concatenate(([0.0], res["z"], [res["L"]]))
    hn = np.concatenate(([res["h_bottom_face"][k]], res["h"][k],
                         [res["h_top_face"][k]]))
    if not np.all(np.isfinite(hn[[0, -1]])):
        # fall back to linear extrapolation from the first two cells
        zn, hn = zn[1:-1], hn[1:-1]
    return np.interp(np.asarray(z_query, dtype=float), zn, hn)


def gardner_steady_exact(z, q, Ks, alpha):
    """Exact steady profile for Gardner soil, water table h(0) = 0.

    Infiltration rate ``q`` (> 0 downward, into the top).  Steady Darcy flux
    ``-K (dh/dz + 1) = -q``; with ``u = exp(alpha h)`` this is
    ``du/dz + alpha u = alpha q/Ks``, ``u(0) = 1``, hence::

        exp(alpha h) = q/Ks + (1 - q/Ks) exp(-alpha z)

    Parameters
    ----------
    z : array_like
        Heights (m).
    q, Ks, alpha : float
        Infiltration rate (m/day), saturated conductivity (m/day), alpha (1/m).

    Returns
    -------
    numpy.ndarray
        ``h(z)``.
    """
    z = np.asarray(z, dtype=float)
    r = q / Ks
    return np.log(r + (1.0 - r) * np.exp(-alpha * z)) / alpha


# ---------------------------------------------------------------------------
# self-check
# ---------------------------------------------------------------------------
def _selfcheck():
    print("richards_fv self-check (formulation: water content unknowns, "
          "Radau, rtol=1e-9, atol=1e-11, arithmetic K mean)")
    t_all = time.perf_counter()

    # (a) Gardner steady state --------------------------------------------
    print("\n(a) Gardner steady state: L=3, alpha=2, Ks=1, q=0.1, h(0)=0, "
          "t=200 d")
    ga = {"model": "gardner", "alpha": 2.0, "Ks": 1.0, "theta_s": 0.4,
          "theta_r": 0.23 * 0.4}
    # verify the exact solution by substitution (finite differences)
    zz = np.linspace(0.0, 3.0, 3001)
    hz = gardner_steady_exact(zz, 0.1, 1.0, 2.0)
    flux = np.exp(2.0 * hz) * (np.gradient(hz, zz, edge_order=2) + 1.0)
    print("    exact solution check: h(0)=%.1e, max|K(dh/dz+1) - q| = %.1e"
          % (hz[0], np.max(np.abs(flux - 0.1))))
    print("    %5s %12s %7s %10s %10s %8s" %
          ("N", "max|h-hex|", "order", "bal.err", "q_bottom", "wall[s]"))
    prev = None
    for N in (50, 100, 200, 400):
        r = solve(3.0, N, ga, {"type": "flux", "q": 0.1},
                  {"type": "head", "h": 0.0}, lambda z: -z, [200.0])
        e = np.max(np.abs(r["h"][-1] - gardner_steady_exact(r["z"], 0.1,
                                                            1.0, 2.0)))
        o = "" if prev is None else "%.2f" % np.log2(prev / e)
        print("    %5d %12.3e %7s %10.1e %10.6f %8.2f" %
              (N, e, o, r["balance_error"][-1], r["bottom_flux"][-1],
               r["wall"]))
        prev = e

    # (b) transient vG column ---------------------------------------------
    print("\n(b) van Genuchten infiltration: L=3, alpha=2.24, n=2.286, Ks=1, "
          "theta_s=0.36, theta_r=0.0072, l=0, q=0.1 (h_max=0), h(0)=0")
    vg = {"model": "vgm", "alpha": 2.24, "n": 2.286, "Ks": 1.0,
          "theta_s": 0.36, "theta_r": 0.0072, "l": 0.0}
    tb = [0.5, 1.0, 2.0]
    top = {"type": "flux", "q": 0.1, "h_max": 0.0}
    bot = {"type": "head", "h": 0.0}
    sl = Soil(vg)
    runs = {}
    for N in (300, 600, 1200, 2400):
        runs[N] = solve(3.0, N, vg, top, bot, lambda z: -z, tb)
    ref = runs[2400]
    zq = np.linspace(0.0, 3.0, 601)
    print("    %5s %6s %12s %7s %9s %12s %10s %8s" %
          ("N", "t", "max|h-h2400|", "order", "front z", "cum_bottom",
           "bal.err", "wall[s]"))
    prev = {}
    for N, r in runs.items():
        th0 = sl.theta(-r["z"])
        for k, t in enumerate(tb):
            zf = front_position(r["z"], r["theta"][k], th0)
            if N != 2400:
                e = np.max(np.abs(interp_profile(r, zq, k)
                                  - interp_profile(ref, zq, k)))
                es = "%12.3e" % e
                o = ("%7.2f" % np.log2(prev[t] / e)) if t in prev else ""
                prev[t] = e
            else:
                es, o = "%12s" % "ref", ""
            print("    %5d %6.2f %s %7s %9.4f %12.4e %10.1e %8s" %
                  (N, t, es, o, zf, r["cum_bottom"][k],
                   r["balance_error"][k], ("%.2f" % r["wall"]) if k == 0
                   else ""))
    print("    cum_top = %s (no ponding event: %s); bottom outflow is zero to "
          "round-off (front has not reached the water table)"
          % (np.array2string(ref["cum_top"], precision=6),
             all(len(r["events"]["h_max"]) == 0 for r in runs.values())))

    # (c) evaporation with limit ------------------------------------------
    print("\n(c) evaporation: same soil/column, q=-0.002, h_min=-1000, "
          "h_max=0, h(0)=0, 2 days")
    print("    t_limit = first time the surface reaches h_min (event); "
          "E/Ep = actual/potential evaporation")
    topc = {"type": "flux", "q": -0.002, "h_max": 0.0, "h_min": -1000.0}
    print("    %10s %5s %9s %10s %10s %10s %9s %9s %7s" %
          ("kmean", "N", "t_limit", "E/Ep>t_l", "E/Ep(t=2)", "h_cell(2)",
           "bal.err", "switches", "wall[s]"))
    for km, Ns in (("arithmetic", (300, 1200, 4800)), ("geometric", (1200,))):
        for N in Ns:
            r = solve(3.0, N, vg, topc, bot, lambda z: -z, [2.0], kmean=km)
            ev = r["events"]["h_min"]
            if r["events"]["initial_state"] == -1:
                t1, c1 = 0.0, 0.0
            elif len(ev):
                t1, c1 = ev[0], r["events"]["h_min_cum_top"][0]
            else:
                t1 = np.nan
            ratio = ((r["cum_top"][-1] - c1) / (-0.002 * (2.0 - t1))
                     if np.isfinite(t1) else np.nan)
            print("    %10s %5d %9.5f %10.4f %10.4f %10.2f %9.1e %9d %7.2f" %
                  (km, N, t1, ratio, r["top_flux"][-1] / -0.002,
                   r["h"][-1][-1], r["balance_error"][-1], len(ev),
                   r["wall"]))
    print("    (geometric mean: limit active from t = 0 because "
          "sqrt(K(-1000) K(-3)) is ~1e-11 m/day)")

    # (d) formulations / integrators --------------------------------------
    print("\n(d) case (b), N=600: other formulations/integrators vs the "
          "theta/Radau run")
    r0 = runs[600]
    print("    %-22s %14s %10s %8s" % ("variant", "max|dh| (t=2)", "bal.err",
                                         "wall[s]"))
    for label, kw in (("h-form, Ss=0", {"formulation": "h"}),
                      ("h-form, Ss=1e-4", {"formulation": "h", "Ss": 1e-4}),
                      ("theta-form, BDF", {"method": "BDF"})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = solve(3.0, 600, vg, top, bot, lambda z: -z, tb, **kw)
        print("    %-22s %14.2e %10.1e %8.2f" %
              (label, np.max(np.abs(r["h"][-1] - r0["h"][-1])),
               np.max(r["balance_error"]), r["wall"]))
    print("\ntotal self-check wall time %.1f s"
          % (time.perf_counter() - t_all))


if __name__ == "__main__":
    _selfcheck()
