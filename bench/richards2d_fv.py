"""Independent 2D steady variably-saturated seepage reference solver (FV).

Standalone (numpy + scipy only).  It deliberately does not import anything
from the ``sphpetsc`` package, so it can be used to validate that code.

Problem ("Muskat dam"): rectangular earth dam 0<=x<=L, 0<=z<=D (z up) on an
impervious base.  Steady Richards equation

    div( K(h) grad(h + z) ) = 0

with van Genuchten-Mualem conductivity (h = pressure head, H = h + z total head)

    Se = (1 + (alpha|h|)^n)^(-m)  (h<0),  Se = 1 (h>=0),  m = 1 - 1/n
    K  = Ks Se^l (1 - (1 - Se^(1/m))^m)^2

Boundary conditions
    x = 0,  z <= H1 : H = H1                      (Dirichlet, at the face)
    x = 0,  z >  H1 : seepage face (only if H1 < D)
    x = L,  z <= H2 : H = H2                      (Dirichlet, at the face)
    x = L,  z >  H2 : seepage face  (h <= 0, outflow only)
    z = D           : seepage face  (in practice dry -> no flux)
    z = 0           : no flux

Seepage faces: a face is "active" (Dirichlet h = 0, i.e. H = z_face) or
"inactive" (no flux).  Active-set loop around a Newton solve: inactive faces
where the no-flux-predicted face pressure head h_face = H_cell - z_face
(zero normal gradient of H => H_face = H_cell) is > 0 are activated; active
faces with inflow are deactivated.  For a half-cell Dirichlet face with h = 0
the outward flux is K_f * (H_cell - z_face) * area/(d/2), so both tests reduce
to the sign of H_cell - z_face (= h_cell on the vertical faces): at the fixed
point the active set is exactly {faces with H_cell > z_face}.  By default
(inner=True) the set is re-evaluated at every Newton iterate (semismooth
Newton on outflow = K_f T max(H_cell - z_face, 0)); the outer loop then just
confirms the set is stable.  inner=False gives the plain outer loop (each
pass a full Newton solve with a frozen set); both reach the same fixed point.
Faces straddling the level H2 (or H1) are split into two sub-faces (below:
fixed Dirichlet, above: seepage sub-face), each with its own midpoint head.

Discretisation: cell-centred finite volumes, uniform Nx x Nz grid, two-point
flux  F = K_f * T * (H_P - H_N),  T = area/distance; face conductivity K_f is a
mean of the two cell values (arithmetic / harmonic / geometric / upstream);
at Dirichlet faces the distance is half a cell and K_f is the same mean of
K(h_cell) and K(h_face).  Newton with the analytic sparse Jacobian, direct
sparse solve (SuperLU) and Armijo backtracking on ||R||_2; when the Newton
direction fails 4 halvings a damped Picard direction (Jacobian without the
dK/dh terms) is tried instead (needed from the hydrostatic start because
dK/dh ~ |h|^(n-2) is unbounded at h -> 0- for n < 2); optional continuation
in alpha.  Results at H2 = 0.48 (self-check, 27x54 ... 432x864):
Q = 3.15200 +- 3e-5 m^2/day (0.73 % above Dupuit 3.1290), seepage exit
height 2.0957 +- 0.001 m (Polubarinova-Kochina free-surface value 2.032).

Units: m, day.  Discharges are per unit width (m^2/day).

Usage::

    from richards2d_fv import solve
    r = solve(108, 216, H2=0.48, kmean="arithmetic")
    r["Q_up"], r["z_exit_interp"], r["h"]     # h has shape (Nz, Nx)

Run ``python richards2d_fv.py`` for the self-check (single-threaded).
"""
import os
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

# ---------------------------------------------------------------- defaults
L_DAM = 1.62
D_DAM = 3.22
H1_DAM = 3.22
H2_DAM = 0.48
VG_DEFAULT = dict(alpha=3.383, n=1.3774, l=1.25, Ks=1.0)


# ---------------------------------------------------------------- soil
def vg_K(h, alpha=3.383, n=1.3774, l=1.25, Ks=1.0):
    """van Genuchten-Mualem K(h) and dK/dh (analytic).

    Note: for n < 2, dK/dh ~ |h|^(n-2) -> infinity as h -> 0-;  K is only
    Hoelder continuous (exponent n-1) at saturation."""
    h = np.asarray(h, dtype=float)
    K = np.full(h.shape, Ks, dtype=float)
    dK = np.zeros(h.shape, dtype=float)
    neg = h < 0.0
    if np.any(neg):
        m = 1.0 - 1.0 / n
        ah = alpha * (-h[neg])
        u = ah ** n
        Se = (1.0 + u) ** (-m)
        omw = u / (1.0 + u)                      # 1 - Se^(1/m)
        f = 1.0 - omw ** m
        Sel = Se ** l
        K[neg] = Ks * Sel * f * f
        dSe = alpha * m * n * ah ** (n - 1.0) * (1.0 + u) ** (-m - 1.0)
        df = alpha * m * n * ah ** (n - 2.0) * (1.0 + u) ** (-m - 1.0)
        dK[neg] = Ks * (l * Sel / Se * f * f * dSe + 2.0 * Sel * f * df)
    return K, dK


def _const_K(Kc):
    def fun(h, **kw):
        h = np.asarray(h, dtype=float)
        return np.full(h.shape, Kc), np.zeros(h.shape)
    return fun


# ---------------------------------------------------------------- face means
def _kmean(KP, KE, kind, up=None):
    """Face conductivity and partial derivatives d/dKP, d/dKE.
    ``up`` (bool array) = True where P is the upstream cell (for 'upstream')."""
    if kind == "arithmetic":
        Kf = 0.5 * (KP + KE)
        return Kf, np.full_like(Kf, 0.5), np.full_like(Kf, 0.5)
    if kind == "harmonic":
        s = KP + KE
        Kf = 2.0 * KP * KE / s
        return Kf, 2.0 * KE * KE / (s * s), 2.0 * KP * KP / (s * s)
    if kind == "geometric":
        Kf = np.sqrt(KP * KE)
        return Kf, 0.5 * Kf / KP, 0.5 * Kf / KE
    if kind == "upstream":
        Kf = np.where(up, KP, KE)
        return Kf, up.astype(float), (~up).astype(float)
    raise ValueError("unknown kmean %r" % kind)


# ---------------------------------------------------------------- geometry
class _Problem:
    def __init__(self, Nx, Nz, L, D, H1, H2, kmean, Kfun, bc):
        self.Nx, self.Nz, self.L, self.D = Nx, Nz, L, D
        self.H1, self.H2 = H1, H2
        self.kmean = kmean
        self.Kfun = Kfun
        self.dx, self.dz = L / Nx, D / Nz
        self.N = Nx * Nz
        self.xc = (np.arange(Nx) + 0.5) * self.dx
        self.zc = (np.arange(Nz) + 0.5) * self.dz
        self.Zc = np.tile(self.zc[:, None], (1, Nx)).ravel()   # p = j*Nx + i
        idx = np.arange(self.N).reshape(Nz, Nx)
        # interior faces: x-faces (P west, E east), z-faces (P below, E above)
        self.xP = idx[:, :-1].ravel(); self.xE = idx[:, 1:].ravel()
        self.zP = idx[:-1, :].ravel(); self.zE = idx[1:, :].ravel()
        self.P = np.concatenate([self.xP, self.zP])
        self.E = np.concatenate([self.xE, self.zE])
        self.T = np.concatenate([np.full(self.xP.size, self.dz / self.dx),
                                 np.full(self.zP.size, self.dx / self.dz)])
        # boundary (sub)faces
        bp, bT, bH, bh, bkind, bside, blo, bhi = [], [], [], [], [], [], [], []

        def add(p, area, dist, Hb, hb, kind, side, zlo, zhi):
            bp.append(p); bT.append(area / (0.5 * dist)); bH.append(Hb)
            bh.append(hb); bkind.append(kind); bside.append(side)
            blo.append(zlo); bhi.append(zhi)

        for side, i, Hd in (("up", 0, H1), ("down", Nx - 1, H2)):
            mode = bc.get(side, "dam")
            for j in range(Nz):
                z0, z1 = j * self.dz, (j + 1) * self.dz
                p = idx[j, i]
                if mode == "dirichlet":              # whole face H = Hd
                    zm = 0.5 * (z0 + z1)
                    add(p, z1 - z0, self.dx, Hd, Hd - zm, "dir", side, z0, z1)
                    continue
                if z1 <= Hd + 1e-12 * D:
                    zm = 0.5 * (z0 + z1)
                    add(p, z1 - z0, self.dx, Hd, Hd - zm, "dir", side, z0, z1)
                elif z0 >= Hd - 1e-12 * D:
                    zm = 0.5 * (z0 + z1)
                    add(p, z1 - z0, self.dx, zm, 0.0, "seep", side, z0, z1)
                else:                                # straddles Hd: split
                    zm = 0.5 * (z0 + Hd)
                    add(p, Hd - z0, self.dx, Hd, Hd - zm, "dir", side, z0, Hd)
                    zm = 0.5 * (Hd + z1)
                    add(p, z1 - Hd, self.dx, zm, 0.0, "seep", side, Hd, z1)
        if bc.get("top", "seep") == "seep":
            for i in range(Nx):
                add(idx[Nz - 1, i], self.dx, self.dz, D, 0.0, "seep", "top",
                    i * self.dx, (i + 1) * self.dx)
        self.bp = np.array(bp, dtype=int)
        self.bT = np.array(bT); self.bH = np.array(bH); self.bh = np.array(bh)
        self.bkind = np.array(bkind); self.bside = np.array(bside)
        self.blo = np.array(blo); self.bhi = np.array(bhi)
        self.seep = self.bkind == "seep"
        self.Kb = Kfun(self.bh)[0]               # K(h_face) (no derivative)

    # -------------------------------------------------------------- fluxes
    def fluxes(self, h, active, jac=False, picard=False):
        """Outward interior fluxes (P->E) and boundary outward fluxes.
        picard=True: Jacobian without the dK/dh terms (Picard matrix)."""
        K, dK = self.Kfun(h)
        if picard:
            dK = np.zeros_like(dK)
        H = h + self.Zc
        P, E = self.P, self.E
        dH = H[P] - H[E]
        Kf, aP, aE = _kmean(K[P], K[E], self.kmean, up=dH >= 0)
        F = Kf * self.T * dH
        on = (~self.seep) | active                # Dirichlet sub-faces in use
        bp = self.bp[on]
        dHb = H[bp] - self.bH[on]
        Kbf, bP, _ = _kmean(K[bp], self.Kb[on], self.kmean, up=dHb >= 0)
        Fb = Kbf * self.bT[on] * dHb
        if not jac:
            return F, Fb, on
        dF_dP = aP * dK[P] * self.T * dH + Kf * self.T
        dF_dE = aE * dK[E] * self.T * dH - Kf * self.T
        dFb = bP * dK[bp] * self.bT[on] * dHb + Kbf * self.bT[on]
        return F, Fb, on, (dF_dP, dF_dE, dFb, bp)

    def residual(self, h, active):
        F, Fb, on = self.fluxes(h, active)
        R = np.bincount(self.P, F, self.N) - np.bincount(self.E, F, self.N)
        R += np.bincount(self.bp[on], Fb, self.N)
        return R

    def residual_jac(self, h, active, picard=False):
        F, Fb, on, (dP, dE, dFb, bp) = self.fluxes(h, active, jac=True,
                                                   picard=picard)
        N, P, E = self.N, self.P, self.E
        R = np.bincount(P, F, N) - np.bincount(E, F, N) + np.bincount(bp, Fb, N)
        rows = np.concatenate([P, P, E, E, bp])
        cols = np.concatenate([P, E, P, E, bp])
        vals = np.concatenate([dP, dE, -dP, -dE, dFb])
        J = sp.csc_matrix((vals, (rows, cols)), shape=(N, N))
        return R, J


# ---------------------------------------------------------------- Newton
def _linesearch(prob, h, dh, nr, active, inner, dh_max, nhalf):
    """Armijo backtracking on ||R||_2 (optionally with a max-step cap)."""
    lam, ok = 1.0, False
    if dh_max is not None:
        big = np.max(np.abs(dh))
        if big > dh_max:
            lam = dh_max / big
    for _ in range(nhalf):
        hn = h + lam * dh
        an = _active_from(prob, hn) if inner else active
        Rn = prob.residual(hn, an)
        nrn = np.linalg.norm(Rn)
        if nrn <= (1.0 - 1e-4 * lam) * nr:
            ok = True
            break
        lam *= 0.5
    return hn, an, nrn, lam, ok


def _newton(prob, h, active, tol, maxit, log, dh_max=None, inner=False,
            hybrid=True):
    """Damped Newton for R(h; active) = 0.

    inner=True: semismooth variant -- the seepage active set is re-evaluated
    from the current iterate at every residual evaluation (primal-dual
    active-set / semismooth Newton on the complementarity form
    outflow = K_f T max(H_cell - z_face, 0)); the outer loop then only has
    to confirm that the set is stable."""
    nit = 0
    if inner:
        active = _active_from(prob, h)
    R, J = prob.residual_jac(h, active)
    nr = np.linalg.norm(R)
    hist = [nr]
    while nit < maxit:
        if np.max(np.abs(R)) < tol:
            break
        try:
            dh = spla.spsolve(J, -R)
        except Exception:                       # singular: fall back
            dh = spla.lsqr(J, -R)[0]
        if not np.all(np.isfinite(dh)):
            raise RuntimeError("non-finite Newton step")
        hn, an, nrn, lam, ok = _linesearch(prob, h, dh, nr, active, inner,
                                           dh_max, 30 if not hybrid else 4)
        kind = "N"
        if hybrid and not ok:
            # Newton direction poor (far from the solution, K' singular at
            # h -> 0-): take a damped Picard step instead
            _, JP = prob.residual_jac(h, active, picard=True)
            dhp = spla.spsolve(JP, -R)
            hn2, an2, nrn2, lam2, ok2 = _linesearch(prob, h, dhp, nr, active,
                                                    inner, dh_max, 30)
            if ok2 or nrn2 < nrn:
                hn, an, nrn, lam, ok, kind = hn2, an2, nrn2, lam2, ok2, "P"
        nit += 1
        if not ok:
            # stagnation (roundoff level or a bad direction): accept the
            # smallest step only if it does not blow the residual up
            if nrn > 10 * nr or np.max(np.abs(R)) < 1e3 * tol:
                if log:
                    print("    newton: line search failed at |R|=%.3e" % nr)
                break
        h, active = hn, an
        R, J = prob.residual_jac(h, active)
        nr = np.linalg.norm(R)
        hist.append(nr)
        if log:
            print("    it %3d %s lam %.3g |R|2 %.3e |R|inf %.3e  active %d"
                  % (nit, kind, lam, nr, np.max(np.abs(R)), active.sum()))
    return h, active, nit, hist


def _active_from(prob, h):
    """Seepage faces where the no-flux-predicted face pressure head
    H_cell - z_face is > 0 (== outflow if the face were made h = 0)."""
    H = h + prob.Zc
    return prob.seep & (H[prob.bp] - prob.bH > 0.0)


# ---------------------------------------------------------------- solve
def _interp_init(h_src, Nx, Nz, L, D):
    from scipy.interpolate import RegularGridInterpolator
    Nz0, Nx0 = h_src.shape
    x0 = (np.arange(Nx0) + 0.5) * L / Nx0
    z0 = (np.arange(Nz0) + 0.5) * D / Nz0
    f = RegularGridInterpolator((z0, x0), h_src + z0[:, None], method="linear",
                                bounds_error=False, fill_value=None)
    x = (np.arange(Nx) + 0.5) * L / Nx
    z = (np.arange(Nz) + 0.5) * D / Nz
    Z, X = np.meshgrid(z, x, indexing="ij")
    return (f(np.stack([Z.ravel(), X.ravel()], -1)).reshape(Nz, Nx) - Z)


def solve(Nx, Nz, H2=H2_DAM, kmean="arithmetic", *, L=L_DAM, D=D_DAM,
          H1=H1_DAM, alpha=3.383, n=1.3774, l=1.25, Ks=1.0, K_const=None,
          bc=None, h0=None, continuation=None, tol=1e-11, maxit=100,
          max_outer=50, init_active="all_down", dh_max=None, inner=True,
          hybrid=True, log=False):
    """Steady variably-saturated seepage through a rectangular dam.

    Parameters
    ----------
    Nx, Nz : grid (cells); dx = L/Nx, dz = D/Nz.
    H2 : tailwater level (m).  H1 : headwater level (m).
    kmean : "arithmetic" | "harmonic" | "geometric" | "upstream".
    alpha, n, l, Ks : van Genuchten-Mualem parameters (1/m, -, -, m/day).
    K_const : if given, use a constant conductivity instead (linear tests).
    bc : dict overriding boundary types: {"up": "dam"|"dirichlet",
         "down": "dam"|"dirichlet", "top": "seep"|"noflux"}.
    h0 : initial pressure head, array (Nz,Nx) on this grid or on any other
         grid (bilinearly interpolated in total head); default hydrostatic
         h = z_line(x) - z with z_line linear from (0,H1) to (L,H2).
    continuation : None or list of alpha factors (<1) solved first,
         e.g. [0.25, 0.5]; the last stage is always factor 1.
    tol : Newton stop on max |residual| (m^2/day per cell).
    inner : True (default): semismooth Newton -- the seepage active set is
         updated from every Newton iterate; the outer active-set loop then
         only confirms that the set is stable (normally 1 pass).  False: a
         plain outer active-set loop, each pass a full Newton solve with a
         frozen set (same fixed point, more iterations).
    init_active : "all_down" (default: all downstream seepage faces start
         active) or "guess" (from the initial guess, H_cell > z_face).
    hybrid : if the Newton direction fails the line search after 4
         halvings, try a damped Picard direction (Jacobian without dK/dh)
         and take the better one.  Needed for robust starts from the
         hydrostatic guess, since dK/dh ~ |h|^(n-2) is unbounded at h->0-.
    dh_max : optional cap on max|dh| of a full step.
    max_outer, maxit : outer active-set passes / Newton iterations per pass.

    Returns dict with (all discharges per unit width, m^2/day, positive in
    the flow direction):
      h (Nz,Nx) pressure head, H total head, x, z cell centres,
      Q_up        inflow through x = 0,
      Q_down_dir  outflow through the Dirichlet part (z<=H2) of x = L
                  (sub-face split of the face straddling H2),
      Q_seep      outflow through the seepage part of x = L (z > H2),
      Q_down      Q_down_dir + Q_seep,  Q_top outflow through the crest,
      Q_sections  {x: Q} through vertical face lines at L/4, L/2, 3L/4
                  (nearest face lines, linearly interpolated if x is not on a
                  face line; discrete conservation makes all lines equal),
      Q_mismatch  max |Q - Q_up| over down(+top) and all interior face lines,
      z_exit_top      top edge of the topmost seeping (active) face at x = L,
      z_exit_interp   zero crossing (linear in z) of the no-flux-predicted
                      face pressure head h_face = h(x_{Nx-1}, z) (adjacent
                      cell value) -- equivalently of the outflow density
                      (q = 2 Ks h_cell/dx on seeping faces); tends to lie
                      above the limit by O(dz),
      z_exit_contour  height where the h = 0 contour of the last two cell
                      columns (topmost zero crossing of h in z, per column)
                      linearly extrapolates to x = L; tends to lie below,
      Q_down_dir_lin, Q_seep_lin  same split but with the cumulative
                      whole-face outflow along x = L linearly interpolated at
                      z = H2 (the sub-face split and this one bracket the
                      slowly converging split; the flux density has a log
                      singularity at (L, H2)),
      resid_inf, resid_2 (final residual), newton_its (total), outer_its,
      newton_per_outer, wall (s), converged.
    """
    t0 = time.perf_counter()
    bc = dict(bc or {})
    if K_const is not None:
        Kfun = _const_K(K_const)
    else:
        def Kfun(h, _a=alpha, _n=n, _l=l, _K=Ks):
            return vg_K(h, _a, _n, _l, _K)
    prob = _Problem(Nx, Nz, L, D, H1, H2, kmean, Kfun, bc)
    # initial guess
    if h0 is None:
        X, Z = np.meshgrid(prob.xc, prob.zc)
        zl = H1 + (H2 - H1) * X / L
        h = (zl - Z).ravel()
    else:
        h0 = np.asarray(h0, float)
        if h0.shape != (Nz, Nx):
            h0 = _interp_init(h0, Nx, Nz, L, D)
        h = h0.ravel().copy()

    stages = []
    if continuation and K_const is None:
        stages = [float(c) for c in continuation if c < 1.0]
    stages.append(1.0)
    total_it, outer, per_outer, converged = 0, 0, [], False
    for fac in stages:
        if K_const is None:
            def Kfun_s(hh, _a=alpha * fac, _n=n, _l=l, _K=Ks):
                return vg_K(hh, _a, _n, _l, _K)
            prob.Kfun = Kfun_s
            prob.Kb = Kfun_s(prob.bh)[0]
        active = _active_from(prob, h)
        if init_active == "all_down" and fac == stages[0]:
            active = active | (prob.seep & (prob.bside == "down"))
        seen = {}
        for k in range(max_outer):
            h, active_n, nit, hist = _newton(prob, h, active, tol, maxit,
                                             log, dh_max, inner, hybrid)
            if inner:
                active = active_n
            total_it += nit
            per_outer.append(nit)
            outer += 1
            new = _active_from(prob, h)
            if log:
                print("  stage %.3g outer %d: newton %d, |R|=%.2e, active %d"
                      " -> %d" % (fac, k, nit, hist[-1], active.sum(),
                                  new.sum()))
            if np.array_equal(new, active):
                converged = True
                break
            key = new.tobytes()
            if key in seen:         # cycling: keep the smaller set and stop
                if log:
                    print("  active-set cycle detected")
                active = new & active
                h, active, nit, hist = _newton(prob, h, active, tol, maxit,
                                               log, dh_max, False, hybrid)
                total_it += nit
                per_outer.append(nit)
                converged = False
                break
            seen[key] = k
            active = new
    wall = time.perf_counter() - t0

    # ------------------------------------------------------------ outputs
    F, Fb, on = prob.fluxes(h, active)
    R = prob.residual(h, active)
    side = prob.bside[on]
    kind = prob.bkind[on]
    Q_up = -np.sum(Fb[side == "up"])
    Q_down_dir = np.sum(Fb[(side == "down") & (kind == "dir")])
    Q_seep = np.sum(Fb[(side == "down") & (kind == "seep")])
    Q_top = np.sum(Fb[side == "top"])
    nxf = prob.xP.size
    Fx = F[:nxf].reshape(Nz, Nx - 1)
    Qlines = Fx.sum(axis=0)                     # face line k = 1..Nx-1 at k*dx
    Q_sections = {}
    for frac in (0.25, 0.5, 0.75):
        xs = frac * L
        s = xs / prob.dx
        k0 = int(np.floor(s + 1e-9))
        w = s - k0
        if w < 1e-9:
            q = Qlines[k0 - 1]
        else:
            q = (1 - w) * Qlines[k0 - 1] + w * Qlines[k0]
        Q_sections[round(xs, 6)] = float(q)
    Q_down = Q_down_dir + Q_seep
    mism = max(abs(Q_down + Q_top - Q_up), np.max(np.abs(Qlines - Q_up)))

    # exit height at x = L
    hg = h.reshape(Nz, Nx)
    dsel = prob.seep & (prob.bside == "down")
    act_d = active & dsel
    z_exit_top = float(prob.bhi[act_d].max()) if act_d.any() else H2
    hb = hg[:, -1]

    def crossing(v):
        # highest upward crossing from >=0 (below) to <0 (above)
        zc = prob.zc
        for j in range(Nz - 2, -1, -1):
            if v[j] >= 0.0 and v[j + 1] < 0.0:
                return float(zc[j] + v[j] / (v[j] - v[j + 1]) * prob.dz)
        return float("nan")

    z_exit_interp = crossing(hb)
    z1, z2 = crossing(hg[:, -1]), crossing(hg[:, -2])
    z_exit_contour = z1 + 0.5 * (z1 - z2)
    # alternative Dirichlet/seepage split: cumulative face flux along x = L
    # (whole faces) linearly interpolated at z = H2
    fdown = Fb[side == "down"]
    jdown = prob.bp[on][side == "down"] // Nx
    cum = np.concatenate([[0.0], np.cumsum(np.bincount(jdown, fdown, Nz))])
    s2 = min(max(H2 / prob.dz, 0.0), Nz - 1e-12)
    j2 = int(np.floor(s2))
    Q_down_dir_lin = cum[j2] + (s2 - j2) * (cum[j2 + 1] - cum[j2])
    return dict(h=hg, H=hg + prob.zc[:, None], x=prob.xc, z=prob.zc,
                Nx=Nx, Nz=Nz, H2=H2, kmean=kmean,
                Q_up=float(Q_up), Q_down_dir=float(Q_down_dir),
                Q_seep=float(Q_seep), Q_down=float(Q_down),
                Q_top=float(Q_top), Q_sections=Q_sections,
                Q_lines=Qlines, Q_mismatch=float(mism),
                z_exit_top=z_exit_top, z_exit_interp=z_exit_interp,
                z_exit_contour=float(z_exit_contour),
                Q_down_dir_lin=float(Q_down_dir_lin),
                Q_seep_lin=float(Q_down - Q_down_dir_lin),
                resid_inf=float(np.max(np.abs(R))),
                resid_2=float(np.linalg.norm(R)),
                newton_its=total_it, outer_its=outer,
                newton_per_outer=per_outer, wall=wall, converged=converged,
                active_faces=int(act_d.sum()))


# ---------------------------------------------------------------- self-check
def _order(a, b, c):
    d1, d2 = b - a, c - b
    if d1 == 0 or d2 == 0 or np.sign(d1) != np.sign(d2):
        return float("nan")
    return float(np.log2(abs(d1 / d2)))


def _richardson(vals):
    """Extrapolate from the last three values of a ratio-2 sequence."""
    a, b, c = vals[-3:]
    p = _order(a, b, c)
    if not np.isfinite(p) or p <= 0:
        return float("nan"), p, abs(c - b)
    ext = c + (c - b) / (2 ** p - 1)
    return float(ext), p, abs(ext - c)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import sys
    quick = "--quick" in sys.argv          # only up to 108x216 (~15 s)
    noextra = "--no432" in sys.argv        # skip the 432x864 grid (~1 min)
    t_all = time.perf_counter()
    L, D, H1, H2 = L_DAM, D_DAM, H1_DAM, H2_DAM
    PK = 2.032

    print("=== (a) linear box: K=1, H=H1 at x=0, H=H2 on all of x=L, "
          "no-flux top/bottom (start from h=0, not from the exact solution)")
    for (nx, nz) in ((20, 40), (27, 54)):
        r = solve(nx, nz, H2=H2, K_const=1.0, h0=np.zeros((nz, nx)),
                  bc={"down": "dirichlet", "top": "noflux"})
        Hex = H1 + (H2 - H1) * r["x"] / L
        err = np.max(np.abs(r["H"] - Hex[None, :]))
        Qex = 1.0 * (H1 - H2) * D / L
        print("  %3dx%3d  Q_up=%.12f  Q_down=%.12f  Q_exact=%.12f  "
              "|dQ|=%.1e  max|H-Hex|=%.1e  newton=%d"
              % (nx, nz, r["Q_up"], r["Q_down"], Qex,
                 abs(r["Q_up"] - Qex), err, r["newton_its"]))

    QD = (H1 ** 2 - H2 ** 2) / (2 * L)
    print("\nDupuit-Charny Q = %.4f m^2/day ; Polubarinova-Kochina exit "
          "height %.3f m (free-surface problem)" % (QD, PK))

    grids = [(27, 54), (54, 108), (108, 216), (216, 432)]
    if quick:
        grids = grids[:3]
    elif not noextra:
        grids.append((432, 864))

    def row(r, tag=""):
        s = r["Q_sections"]
        print("  %-9s %3dx%3d Q_up=%.7f Qd_dir=%.6f Q_seep=%.6f Q_top=%.0e "
              "sec=%.7f/%.7f/%.7f mism=%.0e | z_int=%.5f z_top=%.5f "
              "z_con=%.5f "
              "| |R|=%.0e it=%d %s %.1fs%s"
              % (tag, r["Nx"], r["Nz"], r["Q_up"], r["Q_down_dir"],
                 r["Q_seep"], r["Q_top"], *list(s.values()),
                 r["Q_mismatch"], r["z_exit_interp"], r["z_exit_top"],
                 r["z_exit_contour"], r["resid_inf"], r["newton_its"], r["newton_per_outer"],
                 r["wall"], "" if r["converged"] else " NOT CONVERGED"),
              flush=True)

    print("\n=== (b) Muskat dam H2=%.2f, arithmetic mean" % H2)
    res = {}
    prev = None
    for (nx, nz) in grids:
        if nx <= 216:
            r = solve(nx, nz, H2=H2)             # hydrostatic initial guess
            row(r, "hydrost.")
        else:
            r = solve(nx, nz, H2=H2, h0=prev["h"])   # grid sequencing
            row(r, "seq.")
        res[(nx, "arithmetic")] = r
        prev = r
    r = solve(54, 108, H2=H2, inner=False)
    row(r, "outerAS")
    print("  (outerAS = plain outer active-set loop around Newton, "
          "dQ vs semismooth = %.1e)"
          % abs(r["Q_up"] - res[(54, "arithmetic")]["Q_up"]))

    def table(kind, keys):
        print("\n  convergence (%s):" % kind)
        out = {}
        for key in ("Q_up", "z_exit_interp", "z_exit_top", "z_exit_contour",
                    "Q_down_dir", "Q_down_dir_lin"):
            v = [res[(nx, kind)][key] for nx in keys]
            ds = np.diff(v)
            ords = [_order(v[i], v[i + 1], v[i + 2]) for i in
                    range(len(v) - 2)]
            ext, p, e = _richardson(v) if len(v) >= 3 else (np.nan,) * 3
            out[key] = (ext, p, e)
            print("   %-13s " % key + " ".join("%.7f" % x for x in v)
                  + " | diffs " + " ".join("%+.2e" % x for x in ds)
                  + " | orders " + " ".join("%.2f" % x for x in ords)
                  + " | Richardson %.6f (p=%.2f, |corr|=%.1e)" % (ext, p, e))
        return out

    ext = table("arithmetic", [g[0] for g in grids])
    rf = res[(grids[-1][0], "arithmetic")]
    print("   finest: Q/Q_Dupuit - 1 = %+.4f ; z_exit_interp - PK = %+.4f m"
          % (rf["Q_up"] / QD - 1, rf["z_exit_interp"] - PK))

    nm = 3 if len(grids) > 4 else 2
    print("\n=== other face means on the %d finest grids (warm start from "
          "arithmetic)" % nm)
    kinds = ("arithmetic", "harmonic", "geometric")
    for kind in kinds[1:]:
        for (nx, nz) in grids[-nm:]:
            r = solve(nx, nz, H2=H2, kmean=kind,
                      h0=res[(nx, "arithmetic")]["h"])
            res[(nx, kind)] = r
            row(r, kind[:5])
    exts = {"arithmetic": ext}
    for kind in kinds[1:]:
        exts[kind] = table(kind, [g[0] for g in grids[-nm:]])
    for (nx, nz) in grids[-nm:]:
        qs = [res[(nx, k)]["Q_up"] for k in kinds]
        zs = [res[(nx, k)]["z_exit_interp"] for k in kinds]
        print("  %3dx%3d spread over means: Q %.2e  z_exit_interp %.2e"
              % (nx, nz, max(qs) - min(qs), max(zs) - min(zs)))

    print("\n=== recommended reference values (H2=%.2f)" % H2)
    qe = [exts[k]["Q_up"][0] for k in kinds]
    qc = [exts[k]["Q_up"][2] for k in kinds]
    if np.all(np.isfinite(qe)):
        qref = float(np.mean(qe))
        qerr = max(max(qe) - min(qe), max(qc))
        print("  Q = %.6f +- %.1e m^2/day  (Richardson of the 3 means: %s)"
              % (qref, qerr, " ".join("%.6f" % q for q in qe)))
    ng_f = grids[-1][0]
    zz = [res[(ng_f, k)][key] for k in kinds
          for key in ("z_exit_interp", "z_exit_contour")]
    print("  exit height: %.4f +- %.4f m  (bracket of z_exit_contour/"
          "z_exit_interp over the 3 means at %dx%d: [%.4f, %.4f])"
          % (0.5 * (max(zz) + min(zz)), 0.5 * (max(zz) - min(zz)), ng_f,
             2 * ng_f, min(zz), max(zz)))
    print("  (no Richardson for the exit height: it converges non-"
          "monotonically at O(dz) because the seeping set is quantised)")

    if not quick:
        ng = 108
        print("\n=== other tailwater levels (%dx%d, arithmetic; hydrostatic "
              "start)" % (ng, 2 * ng))
        for H2b in (0.0, 1.0):
            r = solve(ng, 2 * ng, H2=H2b)
            row(r, "H2=%.2f" % H2b)
            print("      Dupuit Q=%.4f  ->  Q/Q_D - 1 = %+.4f"
                  % ((H1 ** 2 - H2b ** 2) / (2 * L),
                     r["Q_up"] / ((H1 ** 2 - H2b ** 2) / (2 * L)) - 1))
    print("\ntotal wall %.1f s" % (time.perf_counter() - t_all))
