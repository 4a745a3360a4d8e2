#!/usr/bin/env python
"""Independent reference solver for the paper's Example 4: steady variably
saturated seepage through a trapezoidal embankment with seepage faces.

Standalone (numpy/scipy only; does NOT import sphpetsc).

Equation (z up, total head H = h + z, units m and day):

    div( K(h) grad H ) = 0      in the trapezoid (0,0)-(24,0)-(14,10)-(10,10)

Discretisation
--------------
* Standard P1 (linear triangle) Galerkin finite elements.  The element
  conductivity is the arithmetic mean of the three nodal conductivities,
  K_e = (K(h_1) + K(h_2) + K(h_3)) / 3, so the nodal residual is

      R_i(H) = sum_e K_e sum_j S^e_ij H_j,   S^e_ij = int_e grad(phi_i).grad(phi_j),

  which is exactly the (consistent) Galerkin stiffness with a piecewise
  constant K.  sum_i R_i = 0 identically, so the discrete fluxes are
  conservative: R_i at a Dirichlet node is the inflow through the boundary
  attributed to that node (R_i > 0: inflow, R_i < 0: outflow).
* Mesh: a structured (Nxi x Nz) grid mapped onto the trapezoid,
  z_j = 10 j / Nz,  x = z + xi_i (24 - 2 z),  xi_i = i / Nxi.  Every
  quadrilateral is split into two triangles along its SHORTER diagonal
  (a Delaunay-like choice that keeps angles small; because the grid is
  mirror-symmetric about x = 12 and the shorter-diagonal rule commutes with
  the mirror, the triangulation is mirror-symmetric, i.e. has no
  left/right diagonal bias).
* Nonlinear solver: Newton with the analytic Jacobian (including the
  dK/dh term), sparse direct solve (scipy SuperLU), backtracking line search
  on ||R_free||_2, and a damped Picard step as a fallback whenever the Newton
  line search fails.
* Seepage faces (upstream slope above z = 8, crest, downstream slope above
  z = 1): Signorini condition (h <= 0, outflow >= 0, h * outflow = 0) handled
  by a primal-dual active-set fixed-point iteration around the Newton solve:
  an inactive (no-flux) node becomes active (h = 0) if h > 0; an active node
  becomes inactive if its reaction is an inflow (R_i > 0).  Iterated until
  the active set no longer changes (with a one-node-at-a-time rule if a cycle
  is detected).

Soil: van Genuchten-Mualem, Ks = 1 m/day, alpha = 2.24 1/m, n = 2.286,
m = 1 - 1/n, l = 0:  K = Ks Se^l (1 - (1 - Se^(1/m))^m)^2,
Se = (1 + (alpha |h|)^n)^(-m) for h < 0, K = Ks for h >= 0.

Usage:
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \
        .venv/bin/python bench/trapezoid_fe.py [--grids 10,20,40,80,160] [--selfcheck-only]
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import RegularGridInterpolator

# ---------------------------------------------------------------- geometry
B = 24.0      # base length
HD = 10.0     # dam height
H1 = 8.0      # reservoir level
H2 = 1.0      # tail water level
# phreatic verticals: x = 0.5, 1, 2, ..., 23 (requested) plus half steps in the interior part
XS = sorted(set([0.5] + [float(v) for v in range(1, 24)] + [8.5 + v for v in range(13)]
                + [20.75, 23.5]))


# ---------------------------------------------------------------- soils
class VanGenuchten:
    def __init__(self, Ks=1.0, alpha=2.24, n=2.286, l=0.0):
        self.Ks, self.alpha, self.n, self.l = Ks, alpha, n, l
        self.m = 1.0 - 1.0 / n

    def K(self, h):
        K = np.full(h.shape, self.Ks)
        neg = h < 0
        a = self.alpha * (-h[neg])
        y = a ** self.n
        Se = (1.0 + y) ** (-self.m)
        wm = (y / (1.0 + y)) ** self.m
        K[neg] = self.Ks * Se ** self.l * (1.0 - wm) ** 2
        return K

    def dK(self, h):
        d = np.zeros(h.shape)
        neg = h < 0
        a = self.alpha * (-h[neg])
        n, m, l, al = self.n, self.m, self.l, self.alpha
        y = a ** n
        Se = (1.0 + y) ** (-m)
        wm = (y / (1.0 + y)) ** m
        # d/dh of Ks Se^l (1 - w^m)^2, w = y/(1+y), y = (alpha|h|)^n, written
        # so that no 0*inf occurs as h -> 0- (w^(m-1) dy/dh ~ a^(n-2)).
        t2 = Se ** l * 2.0 * (1.0 - wm) * m * n * al * a ** (n - 2.0) * (1.0 + y) ** (-1.0 - m)
        if l != 0.0:
            t1 = l * Se ** (l - 1.0) * m * n * al * a ** (n - 1.0) * (1.0 + y) ** (-m - 1.0) * (1.0 - wm) ** 2
        else:
            t1 = 0.0
        d[neg] = self.Ks * (t1 + t2)
        return d


class ConstantK:
    def __init__(self, Ks=1.0):
        self.Ks = Ks

    def K(self, h):
        return np.full(h.shape, self.Ks)

    def dK(self, h):
        return np.zeros(h.shape)


# ---------------------------------------------------------------- mesh
class Mesh:
    def __init__(self, Nxi, Nz, diag="short"):
        self.Nxi, self.Nz, self.diag = Nxi, Nz, diag
        xi = np.arange(Nxi + 1) / Nxi
        zz = HD * np.arange(Nz + 1) / Nz
        XI, ZZ = np.meshgrid(xi, zz)              # shape (Nz+1, Nxi+1)
        self.XI, self.ZZ = XI, ZZ
        self.X = (ZZ + XI * (B - 2.0 * ZZ)).ravel()
        self.Z = ZZ.ravel()
        self.xi, self.zz = xi, zz
        nid = lambda i, j: j * (Nxi + 1) + i
        I, J = np.meshgrid(np.arange(Nxi), np.arange(Nz))
        I, J = I.ravel(), J.ravel()
        p00, p10, p11, p01 = nid(I, J), nid(I + 1, J), nid(I + 1, J + 1), nid(I, J + 1)
        X, Z = self.X, self.Z
        d1 = (X[p11] - X[p00]) ** 2 + (Z[p11] - Z[p00]) ** 2
        d2 = (X[p01] - X[p10]) ** 2 + (Z[p01] - Z[p10]) ** 2
        if diag == "short":
            use1 = d1 < d2 * (1.0 - 1e-12)
            # exact ties (only possible for rectangles): alternate in a checkerboard
            tie = np.abs(d1 - d2) <= 1e-12 * d2
            use1 = np.where(tie, (I + J) % 2 == 0, use1)
        elif diag == "long":      # sensitivity only: the worse-shaped split
            use1 = d1 >= d2
        elif diag == "alt":       # sensitivity only: checkerboard alternation
            use1 = (I + J) % 2 == 0
        else:
            raise ValueError(diag)
        tA = np.where(use1[:, None], np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
        tB = np.where(use1[:, None], np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
        self.tri = np.concatenate([tA, tB], 0)
        self.N = X.size
        self._stiffness()
        self._pattern()
        # boundary node sets
        i_all = np.tile(np.arange(Nxi + 1), Nz + 1)
        j_all = np.repeat(np.arange(Nz + 1), Nxi + 1)
        self.i_all, self.j_all = i_all, j_all
        self.up = i_all == 0
        self.dn = i_all == Nxi
        self.crest = j_all == Nz

    def _stiffness(self):
        t = self.tri
        x, z = self.X[t], self.Z[t]
        b = np.stack([z[:, 1] - z[:, 2], z[:, 2] - z[:, 0], z[:, 0] - z[:, 1]], 1)
        c = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], 1)
        area2 = (x[:, 1] - x[:, 0]) * (z[:, 2] - z[:, 0]) - (x[:, 2] - x[:, 0]) * (z[:, 1] - z[:, 0])
        if np.any(area2 <= 0):
            raise RuntimeError("non-positive element area / orientation")
        self.area = 0.5 * area2
        self.S = (b[:, :, None] * b[:, None, :] + c[:, :, None] * c[:, None, :]) / (2.0 * area2)[:, None, None]
        # angles for mesh quality report
        P = np.stack([x, z], -1)
        angs = []
        for a in range(3):
            u = P[:, (a + 1) % 3] - P[:, a]
            v = P[:, (a + 2) % 3] - P[:, a]
            cs = (u * v).sum(1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
            angs.append(np.degrees(np.arccos(np.clip(cs, -1, 1))))
        angs = np.stack(angs, 1)
        self.max_angle, self.min_angle = angs.max(), angs.min()
        self.frac_obtuse = float(np.mean(angs.max(1) > 90.0 + 1e-9))

    def _pattern(self):
        t = self.tri
        rows = np.repeat(t, 3, axis=1).ravel()          # (ne,3,3) row index a
        cols = np.tile(t, (1, 3)).ravel()               # col index b
        key = rows.astype(np.int64) * self.N + cols
        ukey, inv = np.unique(key, return_inverse=True)
        self.inv = inv
        self.nnz = ukey.size
        r = ukey // self.N
        self.indices = (ukey % self.N).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=self.N))]).astype(np.int32)

    def csr(self, loc):
        data = np.bincount(self.inv, weights=loc.ravel(), minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.N, self.N))

    def edges(self):
        t = self.tri
        e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]], 0)
        e.sort(1)
        return np.unique(e, axis=0)


# ---------------------------------------------------------------- FE operators
def residual(mesh, soil, H):
    h = H - mesh.Z
    Kn = soil.K(h)
    Ke = Kn[mesh.tri].mean(1)
    g = np.einsum("eab,eb->ea", mesh.S, H[mesh.tri])
    return np.bincount(mesh.tri.ravel(), weights=(Ke[:, None] * g).ravel(), minlength=mesh.N)


def jacobian(mesh, soil, H, picard=False):
    h = H - mesh.Z
    Kn = soil.K(h)
    Ke = Kn[mesh.tri].mean(1)
    loc = Ke[:, None, None] * mesh.S
    if not picard:
        dKn = soil.dK(h)
        g = np.einsum("eab,eb->ea", mesh.S, H[mesh.tri])
        loc = loc + g[:, :, None] * (dKn[mesh.tri] / 3.0)[:, None, :]
    return mesh.csr(loc)


def newton(mesh, soil, H, dmask, Hd, tol=1e-11, maxit=60, log=None):
    H = H.copy()
    H[dmask] = Hd[dmask]
    free = np.flatnonzero(~dmask)
    stats = dict(newton=0, picard=0)
    R = residual(mesh, soil, H)
    nr = np.linalg.norm(R[free])
    for it in range(maxit):
        if np.abs(R[free]).max(initial=0.0) < tol:
            break
        J = jacobian(mesh, soil, H)
        Jff = J[free][:, free].tocsc()
        d = spla.splu(Jff, permc_spec="MMD_AT_PLUS_A").solve(-R[free])
        lam, ok = 1.0, False
        while lam >= 1.0 / 64:
            Hn = H.copy()
            Hn[free] += lam * d
            Rn = residual(mesh, soil, Hn)
            nrn = np.linalg.norm(Rn[free])
            if nrn <= (1.0 - 1e-4 * lam) * nr or (nrn < 1e3 * tol and lam == 1.0):
                ok = True
                break
            lam *= 0.5
        if ok:
            stats["newton"] += 1
        else:
            # damped Picard fallback: H <- H + w (H_picard - H)
            A = jacobian(mesh, soil, H, picard=True)
            Aff = A[free][:, free].tocsc()
            dp = spla.splu(Aff, permc_spec="MMD_AT_PLUS_A").solve(-R[free])
            w = 1.0
            while w > 1e-3:
                Hn = H.copy()
                Hn[free] += w * dp
                Rn = residual(mesh, soil, Hn)
                nrn = np.linalg.norm(Rn[free])
                if nrn < nr:
                    break
                w *= 0.5
            stats["picard"] += 1
        H, R, nr = Hn, Rn, nrn
        if log:
            log(f"      it {it:2d} lam={lam if ok else -1:.3g} |R|inf={np.abs(R[free]).max():.3e}")
    else:
        raise RuntimeError(f"Newton did not converge, |R|inf={np.abs(R[free]).max():.3e}")
    return H, R, stats


# ---------------------------------------------------------------- problem
def boundary_sets(mesh, h1=H1, h2=H2, seepage=True):
    eps = 1e-9
    Z = mesh.Z
    upD = mesh.up & (Z <= h1 + eps)
    dnD = mesh.dn & (Z <= h2 + eps)
    if seepage:
        seep = (mesh.up & ~upD) | (mesh.dn & ~dnD) | mesh.crest
    else:
        seep = np.zeros(mesh.N, bool)
    return upD, dnD, seep


def solve_problem(mesh, soil, h1=H1, h2=H2, seepage=True, H0=None, active0=None, log=None,
                  max_outer=200):
    Z = mesh.Z
    upD, dnD, seep = boundary_sets(mesh, h1, h2, seepage)
    Hd = np.zeros(mesh.N)
    Hd[upD] = h1
    Hd[dnD] = h2
    Hd[seep] = Z[seep]
    active = np.zeros(mesh.N, bool) if active0 is None else (active0 & seep)
    if H0 is None:
        # saturated linear solution as initial guess
        H0 = np.where(mesh.X < B / 2, h1, h2).astype(float)
        H0, _, _ = newton(mesh, ConstantK(1.0), H0, upD | dnD | active, Hd)
    H = H0
    hist = set()
    tot = dict(newton=0, picard=0, outer=0, single_flip=0)
    tol_r, tol_h = 1e-10, 1e-10
    for outer in range(max_outer):
        dmask = upD | dnD | active
        H, R, st = newton(mesh, soil, H, dmask, Hd)
        tot["newton"] += st["newton"]
        tot["picard"] += st["picard"]
        tot["outer"] += 1
        h = H - Z
        viol_act = seep & active & (R > tol_r)           # active node with inflow
        viol_ina = seep & ~active & (h > tol_h)          # no-flux node with h > 0
        if log:
            log(f"    outer {outer}: n_active={int(active.sum())} newton={st['newton']} picard={st['picard']}"
                f" deact={int(viol_act.sum())} act={int(viol_ina.sum())}")
        if not viol_act.any() and not viol_ina.any():
            break
        new = active.copy()
        new[viol_act] = False
        new[viol_ina] = True
        key = np.flatnonzero(new).tobytes()
        if key in hist:
            # cycle: flip only the single worst violator
            new = active.copy()
            sa = np.where(viol_act, R, -np.inf)
            si = np.where(viol_ina, h, -np.inf)
            if sa.max() >= si.max():
                new[np.argmax(sa)] = False
            else:
                new[np.argmax(si)] = True
            tot["single_flip"] += 1
        hist.add(np.flatnonzero(active).tobytes())
        active = new
    else:
        raise RuntimeError("active set did not converge")
    return dict(H=H, R=R, h=H - Z, active=active, upD=upD, dnD=dnD, seep=seep, stats=tot)


# ---------------------------------------------------------------- post-processing
def fluxes(mesh, sol):
    R, upD, dnD, seep, act = sol["R"], sol["upD"], sol["dnD"], sol["seep"], sol["active"]
    Q_in = R[upD].sum()
    Q_tail = -R[dnD].sum()
    sa = seep & act
    Q_seep_dn = -R[sa & mesh.dn].sum()
    Q_seep_other = -R[sa & ~mesh.dn].sum()
    free = ~(upD | dnD | sa)
    return dict(Q_in=Q_in, Q_tail=Q_tail, Q_seep_dn=Q_seep_dn, Q_seep_other=Q_seep_other,
                mismatch=Q_in - Q_tail - Q_seep_dn - Q_seep_other,
                free_res_inf=float(np.abs(R[free]).max()),
                max_R_active=float(R[sa].max(initial=-np.inf)),
                max_h_inactive=float(sol["h"][seep & ~act].max(initial=-np.inf)))


def exit_point(mesh, sol):
    """Exit point on the downstream slope (nodes i = Nxi, x = 24 - z)."""
    Nz, Nxi = mesh.Nz, mesh.Nxi
    idx = np.arange(Nz + 1) * (Nxi + 1) + Nxi
    z = mesh.Z[idx]
    h = sol["h"][idx]
    R = sol["R"][idx]
    act = sol["active"][idx] & sol["seep"][idx]
    jt = int(round(H2 / HD * Nz))
    ja = np.flatnonzero(act)
    out = dict()
    if ja.size == 0:
        k = jt
    else:
        k = ja.max()
        out["contiguous"] = bool(np.all(act[jt + 1:k + 1]))
    out["z_last_active"] = z[k]
    out["z_first_inactive"] = z[k + 1]
    out["h_inactive"] = h[k + 1:k + 5].tolist()
    # Signorini asymptotics near the exit point: on the no-flux side
    # h ~ -c d^(3/2) (d = distance above the exit point).  Fit c and the exit
    # point through the two lowest inactive nodes, clamp to [z_k, z_k+1].
    def fit(p, a, b):
        ha, hb = h[a], h[b]
        if not (ha < 0 and hb < 0):
            return np.nan
        rho = (ha / hb) ** (1.0 / p)
        ze = (z[a] - rho * z[b]) / (1.0 - rho)
        return float(min(max(ze, z[k]), z[k + 1]))
    out["z_exit"] = fit(1.5, k + 1, k + 2)
    out["z_exit_p2"] = fit(2.0, k + 1, k + 2)      # sensitivity: h ~ d^2
    out["z_exit_p32_far"] = fit(1.5, k + 2, k + 3)  # sensitivity: nodes k+2, k+3
    # outflow density q_j = -R_j / (support length along the slope); near the exit
    # point q ~ d^(1/2) on the seeping side -> q^2 linear, extrapolate from the
    # two active nodes below the last one (whose supports are fully seeping).
    ds = (z[1] - z[0]) * math.sqrt(2.0)
    q = -R / ds
    if k - 2 > jt:
        a, b = k - 2, k - 1
        qa2, qb2 = q[a] ** 2, q[b] ** 2
        if qa2 > qb2 > 0:
            ze = z[b] + qb2 * (z[b] - z[a]) / (qa2 - qb2)
            out["z_exit_q"] = float(ze)
        else:
            out["z_exit_q"] = np.nan
    else:
        out["z_exit_q"] = np.nan
    out["z_exit_h"] = out["z_exit"]
    # primary estimate: the flux-side estimator (smoother in the position of the exit
    # point relative to the nodes than the pressure-side one, which must be clamped
    # to [z_k, z_k+1]); the pressure-side one is kept as a cross-check.
    if np.isfinite(out["z_exit_q"]):
        out["z_exit"] = out["z_exit_q"]
    out["s_exit"] = out["z_exit"] * math.sqrt(2.0)
    out["q_profile"] = [(float(z[j]), float(q[j])) for j in range(jt + 1, min(k + 3, Nz + 1))]
    return out


def phreatic(mesh, sol, xs=XS, edges=None):
    """Highest h = 0 crossing along each vertical x = x0 of the P1 field."""
    if edges is None:
        edges = mesh.edges()
    X, Z, h = mesh.X, mesh.Z, sol["h"]
    a, b = edges[:, 0], edges[:, 1]
    res = []
    for x0 in xs:
        pts_z, pts_h = [], []
        sa, sb = X[a] - x0, X[b] - x0
        cross = (sa * sb < 0)
        t = sa[cross] / (sa[cross] - sb[cross])
        ea, eb = a[cross], b[cross]
        pts_z.append(Z[ea] + t * (Z[eb] - Z[ea]))
        pts_h.append(h[ea] + t * (h[eb] - h[ea]))
        on = np.abs(X - x0) < 1e-12
        pts_z.append(Z[on])
        pts_h.append(h[on])
        pz, ph = np.concatenate(pts_z), np.concatenate(pts_h)
        o = np.argsort(pz, kind="stable")
        pz, ph = pz[o], ph[o]
        ztop = min(x0, B - x0, HD)
        nonneg = np.flatnonzero(ph >= 0)
        if nonneg.size == 0:
            res.append((x0, np.nan, "dry"))
            continue
        m = nonneg.max()
        if m == pz.size - 1 or pz[m] >= ztop - 1e-12:
            res.append((x0, float(ztop), "surface"))
            continue
        z0 = pz[m] + ph[m] / (ph[m] - ph[m + 1]) * (pz[m + 1] - pz[m])
        res.append((x0, float(z0), "interior"))
    return res


# ---------------------------------------------------------------- grid sequence
def interp_to(mesh_c, H_c, mesh_f):
    Hc = H_c.reshape(mesh_c.Nz + 1, mesh_c.Nxi + 1)
    # interpolate in logical (z, xi) coordinates (the mapping is bilinear-exact for node rows)
    f = RegularGridInterpolator((mesh_c.zz, mesh_c.xi), Hc - mesh_c.ZZ, method="linear")
    hf = f(np.stack([mesh_f.Z, mesh_f.XI.ravel()], 1))
    return hf + mesh_f.Z, hf


def richardson(f1, f2, f3, r=2.0):
    """f1 coarse, f3 fine. Returns p, f_ext, uncertainty (GCI, Fs=1.25)."""
    e21, e32 = f2 - f1, f3 - f2
    if e32 == 0:
        return np.inf, f3, 0.0
    ratio = e21 / e32
    if ratio <= 0:
        # oscillatory convergence: no order; use the spread as uncertainty
        return np.nan, f3, 1.25 * max(abs(e21), abs(e32))
    p = math.log(ratio) / math.log(r)
    peff = min(max(p, 0.5), 4.0)
    fext = f3 + e32 / (r ** peff - 1.0)
    U = 1.25 * abs(fext - f3)
    return p, fext, U


# ---------------------------------------------------------------- self-checks
def selfchecks(log=print, Nz=20):
    out = {}
    Nxi = 2 * Nz
    mesh = Mesh(Nxi, Nz)
    # dK check by finite differences
    vg = VanGenuchten()
    hh = -np.logspace(-6, 1.3, 200)
    fd = (vg.K(hh + 1e-5 * np.abs(hh)) - vg.K(hh - 1e-5 * np.abs(hh))) / (2e-5 * np.abs(hh))
    out["dK_fd_relerr"] = float(np.max(np.abs(fd - vg.dK(hh)) / np.maximum(np.abs(fd), 1e-300)))
    # Jacobian check on a random-ish state
    rng = np.random.default_rng(1)
    Ht = 8 - 7 * mesh.X / B + 0.3 * rng.standard_normal(mesh.N)
    J = jacobian(mesh, vg, Ht)
    v = rng.standard_normal(mesh.N)
    eps = 1e-6
    Jv_fd = (residual(mesh, vg, Ht + eps * v) - residual(mesh, vg, Ht - eps * v)) / (2 * eps)
    out["jacobian_fd_relerr"] = float(np.abs(J @ v - Jv_fd).max() / np.abs(Jv_fd).max())
    # (a) equal levels, K constant -> H = const, Q = 0 ; also with van Genuchten K
    for name, soil in (("a_constK", ConstantK(1.0)), ("a_vG", VanGenuchten())):
        for lev in (5.0, 8.0):
            # start far from the answer (perturbed, with the seepage faces all active)
            H0 = lev + 0.5 * np.sin(mesh.X) * np.cos(mesh.Z)
            s = solve_problem(mesh, soil, h1=lev, h2=lev, seepage=True, H0=H0,
                              active0=boundary_sets(mesh, lev, lev)[2])
            fl = fluxes(mesh, s)
            out[f"{name}_H{lev:g}"] = dict(max_abs_H_minus_const=float(np.abs(s["H"] - lev).max()),
                                           Q_in=float(fl["Q_in"]), Q_tail=float(fl["Q_tail"]),
                                           Q_seep=float(fl["Q_seep_dn"] + fl["Q_seep_other"]),
                                           n_active=int(s["active"].sum()))
    # (b) constant K, Dirichlet-only linear problem
    for nz in (Nz, 80):
        m2 = Mesh(2 * nz, nz)
        s = solve_problem(m2, ConstantK(1.0), h1=H1, h2=H2, seepage=False)
        fl = fluxes(m2, s)
        out[f"b_dirichlet_only_Nz{nz}"] = dict(Q_in=float(fl["Q_in"]), Q_out=float(fl["Q_tail"]),
                                               mismatch=float(fl["mismatch"]),
                                               rel_mismatch=float(fl["mismatch"] / fl["Q_in"]))
    for k, v in out.items():
        log(f"  selfcheck {k}: {v}")
    return out


# ---------------------------------------------------------------- report
def order3(f1, f2, f3, r=2.0):
    e21, e32 = f2 - f1, f3 - f2
    if e32 == 0 or e21 * e32 <= 0:
        return float("nan")
    return math.log(e21 / e32) / math.log(r)


def _load(path):
    with open(path) as f:
        return json.load(f)


def write_report(outdir, csv_path, md_path):
    """Collect the JSON results of the runs (see the .md file) and write the CSV and MD."""
    from scipy.optimize import curve_fit
    J = lambda name: os.path.join(outdir, name)
    main = _load(J("trapezoid_fe.json"))
    res = sorted(main["results"], key=lambda r: r["Nz"])
    for r in res:   # primary estimator = flux side (also for JSON written by older versions)
        e = r["exit"]
        e["z_exit"] = e["z_exit_q"] if np.isfinite(e["z_exit_q"]) else e["z_exit_h"]
        e["s_exit"] = e["z_exit"] * math.sqrt(2.0)
    allr = {}
    for name in ("trapezoid_fe.json", "trapezoid_fe_scan.json", "trapezoid_fe_scan640.json"):
        if os.path.exists(J(name)):
            for r in _load(J(name))["results"]:
                allr[r["Nz"]] = r
    Ns = np.array(sorted(allr))
    zq = lambda r: r["exit"]["z_exit_q"]
    zh = lambda r: r["exit"]["z_exit_h"]
    f1, f2, f3 = res[-3], res[-2], res[-1]
    g1, g2, g3 = res[-4], res[-3], res[-2]
    lines = []
    P = lines.append
    # ---- Q (inflow through the upstream Dirichlet nodes)
    out = {}
    for key in ("Q_in", "Q_tail", "Q_seep_dn"):
        p, fe, U = richardson(f1[key], f2[key], f3[key])
        pc = order3(g1[key], g2[key], g3[key])
        out[key] = dict(p=p, p_coarser=pc, ext=fe, U=U)
    # multi-grid least-squares fit Q = Qinf + C h^p over all grids with Nz >= 200
    sel = Ns >= 200
    hh = 10.0 / Ns[sel]
    Qv = np.array([allr[n]["Q_in"] for n in Ns[sel]])
    fQ = lambda h, Qi, C, p: Qi + C * h ** p
    pq, cq = curve_fit(fQ, hh, Qv, p0=(Qv[-1], 0.01, 1.0))
    fixed = {}
    for pp in (0.7, 1.0):
        A = np.stack([np.ones(hh.size), hh ** pp], 1)
        fixed[pp] = np.linalg.lstsq(A, Qv, rcond=None)[0][0]
    out["Q_fit"] = dict(Qinf=pq[0], p=pq[2], n=int(sel.sum()), Nzmin=int(Ns[sel].min()),
                        Nzmax=int(Ns[sel].max()), Q_p07=fixed[0.7], Q_p1=fixed[1.0])
    # ---- exit point: phase-averaged q-estimator over one cycle of the exit position
    #      relative to the nodes (z_exit/dz advances by 0.3135 per unit of Nz, i.e. by
    #      ~0.135 cell per step of 10 in Nz; 8 consecutive grids ~ one cycle)
    cycles = {}
    for lo, hi in ((200, 270), (280, 350), (600, 670)):
        ns = [n for n in Ns if lo <= n <= hi]
        if len(ns) >= 8:
            v = np.array([zq(allr[n]) for n in ns])
            vh = np.array([zh(allr[n]) for n in ns])
            cycles[(lo, hi)] = dict(Nz_mean=float(np.mean(ns)), mean=float(v.mean()), lo=float(v.min()),
                                    hi=float(v.max()), mean_h=float(vh.mean()), n=len(ns))
    out["cycles"] = cycles
    ck = sorted(cycles)
    if len(ck) >= 2:
        cB, cC = cycles[ck[-2]], cycles[ck[-1]]
        rr = cC["Nz_mean"] / cB["Nz_mean"]
        pz = out["Q_in"]["p"]          # default: assume the exit point converges like Q
        pz_src = "order of Q"
        if len(ck) >= 3:
            # observed order from the three cycle means (unequal refinement ratios)
            from scipy.optimize import brentq
            cA = cycles[ck[-3]]
            hA, hB, hC = (10.0 / c["Nz_mean"] for c in (cA, cB, cC))
            dAB, dBC = cA["mean"] - cB["mean"], cB["mean"] - cC["mean"]
            g = lambda q: (hA ** q - hB ** q) / (hB ** q - hC ** q) - dAB / dBC
            try:
                pz = brentq(g, 0.1, 4.0)
                pz_src = "three cycle means"
            except ValueError:
                pass
        ext = {}
        for pp in (pz, 0.5, 1.0):
            ext[pp] = cC["mean"] + (cC["mean"] - cB["mean"]) / (rr ** pp - 1.0)
        zinf = ext[pz]
        Uz = max(1.25 * abs(zinf - cC["mean"]), abs(ext[0.5] - zinf), abs(ext[1.0] - zinf),
                 0.5 * (cC["hi"] - cC["lo"]))
        out["z_exit"] = dict(ext=zinf, U=Uz, p_assumed=pz, ext_p05=ext[0.5], ext_p1=ext[1.0],
                             ratio=rr, p_src=pz_src)
    else:
        p, fe, U = richardson(zq(f1), zq(f2), zq(f3))
        out["z_exit"] = dict(ext=fe, U=U, p_assumed=p)
    out["z_exit"]["p_3finest"] = order3(zq(f1), zq(f2), zq(f3))
    # ---- phreatic line, finest grid + change from the next coarser grid
    ph3 = f3["phreatic"]
    ph2 = {x: z for x, z, w in f2["phreatic"]}
    ph1 = {x: z for x, z, w in f1["phreatic"]}
    # ---- sensitivity runs (other triangulations / aspect ratios)
    sens = []
    for name, label in (("trapezoid_fe_alt.json", "alternating diagonals, Nxi=2Nz"),
                        ("trapezoid_fe_long.json", "longer diagonal, Nxi=2Nz"),
                        ("trapezoid_fe_nxi24.json", "shorter diagonal, Nxi=2.4Nz"),
                        ("trapezoid_fe_nxi14.json", "shorter diagonal, Nxi=1.4Nz")):
        if os.path.exists(J(name)):
            rs = sorted(_load(J(name))["results"], key=lambda r: r["Nz"])
            sens.append((label, rs))
    # ---------------- markdown
    ck_t = main.get("checks", {})
    P("# Example 4 reference: trapezoidal embankment, steady Richards, P1 FE\n")
    P("Generated by `bench/trapezoid_fe.py` (standalone numpy/scipy; does not import sphpetsc).\n")
    P("Discretisation: P1 Galerkin FE, element K = mean of the three nodal K(h); structured "
      "(Nxi x Nz) grid mapped onto the trapezoid (x = z + xi (24 - 2z)), Nxi = 2 Nz, each quad "
      "split along its shorter diagonal (mirror-symmetric mesh). Newton (analytic Jacobian, "
      "SuperLU, backtracking line search; damped Picard fallback steps taken: "
      f"{sum(r['stats']['picard'] for r in res)}) inside a "
      "primal-dual active-set loop for the seepage faces (Signorini). Newton tolerance "
      "|R_free|_inf < 1e-11.\n")
    P("Definitions: Q_in = sum of the nodal reactions R_i = sum_e K_e S^e_ij H_j over the upstream "
      "Dirichlet nodes (x = z <= 8); Q_tail = -(sum of R_i over downstream Dirichlet nodes, z <= 1); "
      "Q_seep = -(sum of R_i over active seepage-face nodes); mismatch = Q_in - Q_tail - Q_seep. "
      "z_last = highest active (h = 0, seeping) downstream node. z_exit (primary) = zero of the "
      "straight line through q_j^2 at the 2nd and 3rd active nodes below the last active one "
      "(q_j = -R_j / ds, ds = node spacing along the slope; near the exit point of a Signorini "
      "boundary q ~ sqrt(z_exit - z)); z_exit_h = cross-check from the pressure side: h at the two "
      "lowest inactive nodes fitted by h = -c (z - z_exit)^(3/2), clamped to [z_last, z_last + dz]. "
      "s_exit = sqrt(2) z_exit (distance along the slope from the toe (24,0)).\n")
    P("## Per-grid results\n")
    P("| Nz | Nxi | nodes | Q_in | Q_tail | Q_seep | mismatch | z_last | z_exit | z_exit_h | s_exit | Newton | act.-set its | wall [s] |")
    P("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in res:
        e = r["exit"]
        P(f"| {r['Nz']} | {r['Nxi']} | {r['nodes']} | {r['Q_in']:.7f} | {r['Q_tail']:.7f} | "
          f"{r['Q_seep_dn'] + r['Q_seep_other']:.7f} | {r['mismatch']:.1e} | {e['z_last_active']:.5f} | "
          f"{e['z_exit']:.5f} | {e['z_exit_h']:.5f} | {e['s_exit']:.5f} | {r['stats']['newton']} | "
          f"{r['stats']['outer']} | {r['wall']:.1f} |")
    P("")
    P("Seepage-face nodes on the upstream slope above z = 8 and on the crest: none active on any "
      "grid (Q_seep there = 0). Complementarity at convergence: max h on inactive seepage nodes "
      f"{max(r['max_h_inactive'] for r in res):.2e} m, max reaction on active seepage nodes "
      f"{max(r['max_R_active'] for r in res):.2e} (negative = outflow).\n")
    P("## Convergence and extrapolation\n")
    P(f"| quantity | p ({g1['Nz']},{g2['Nz']},{g3['Nz']}) | p ({f1['Nz']},{f2['Nz']},{f3['Nz']}) | finest | "
      "Richardson (p observed) | uncertainty (GCI, Fs=1.25) |")
    P("|---|---|---|---|---|---|")
    for key, lab in (("Q_in", "Q_in"), ("Q_tail", "Q_tail"), ("Q_seep_dn", "Q_seep")):
        o = out[key]
        P(f"| {lab} | {o['p_coarser']:.3f} | {o['p']:.3f} | {f3[key]:.7f} | {o['ext']:.6f} | {o['U']:.1e} |")
    oz = out["z_exit"]
    P(f"| z_exit (q-estimator) | {order3(zq(g1), zq(g2), zq(g3)):.3f} | {oz['p_3finest']:.3f} | {zq(f3):.5f} | see below | see below |")
    P("")
    fq = out["Q_fit"]
    P(f"Least-squares fit Q_in = Q_inf + C h^p over all {fq['n']} grids with {fq['Nzmin']} <= Nz <= "
      f"{fq['Nzmax']} (Nxi = 2 Nz): Q_inf = {fq['Qinf']:.6f}, p = {fq['p']:.3f}; with p fixed at 0.7 / 1.0: "
      f"Q_inf = {fq['Q_p07']:.6f} / {fq['Q_p1']:.6f}.\n")
    P("Exit point: the discrete seeping set ends at a node, so every local estimator carries an "
      "O(dz) error that depends on where the exit point falls between two nodes (it oscillates, "
      "not converging monotonically under halving). The estimator was therefore averaged over one "
      "full cycle of that position (8 consecutive grids, Nz step 10):\n")
    P("| Nz range | mean Nz | mean z_exit (q) | min | max | mean z_exit_h |")
    P("|---|---|---|---|---|---|")
    for (lo, hi), c in sorted(cycles.items()):
        P(f"| {lo}-{hi} | {c['Nz_mean']:.0f} | {c['mean']:.5f} | {c['lo']:.5f} | {c['hi']:.5f} | {c['mean_h']:.5f} |")
    P("")
    if "ext_p1" in oz:
        P(f"Extrapolating the two finest cycle means (ratio {oz['ratio']:.3f}) with order "
          f"(p = {oz['p_assumed']:.3f}, from the {oz['p_src']}): z_exit = {oz['ext']:.5f}; with p = 0.5 / 1: {oz['ext_p05']:.5f} / "
          f"{oz['ext_p1']:.5f}. Uncertainty = max(1.25 |extrapolated - finest mean|, spread over p in "
          f"[0.5,1], half the oscillation range at Nz~635) = {oz['U']:.4f}.\n")
    P("**Reference values**\n")
    P(f"- Q = {out['Q_in']['ext']:.5f} +- {out['Q_in']['U']:.5f} m^2/day (Richardson on Nz = {f1['Nz']}, {f2['Nz']}, {f3['Nz']}, observed order {out['Q_in']['p']:.3f})")
    P(f"- z_exit = {oz['ext']:.4f} +- {oz['U']:.4f} m, s_exit = {oz['ext'] * math.sqrt(2):.4f} +- {oz['U'] * math.sqrt(2):.4f} m, "
      f"x_exit = {B - oz['ext']:.4f} m")
    P(f"- Q_tail = {out['Q_tail']['ext']:.4f} +- {out['Q_tail']['U']:.4f}, Q_seep = {out['Q_seep_dn']['ext']:.4f} +- "
      f"{out['Q_seep_dn']['U']:.4f} (split converges slowly: the flux density has a log singularity at the "
      "tail-water/seepage-face junction z = 1)\n")
    P(f"## Phreatic line (h = 0, highest crossing along verticals), Nz = {f3['Nz']}\n")
    P("'surface': h >= 0 up to the dam surface on that vertical (submerged upstream slope x <= 8, "
      "seepage face / tail water downstream x >= 24 - z_exit); the value is the surface height.\n")
    P(f"| x | z (Nz={f1['Nz']}) | z (Nz={f2['Nz']}) | z (Nz={f3['Nz']}) | where | Richardson | change {f2['Nz']}->{f3['Nz']} |")
    P("|---|---|---|---|---|---|---|")
    phr = []
    for x, z, w in ph3:
        if w == "interior":
            p_, fe, U = richardson(ph1[x], ph2[x], z)
            P(f"| {x:g} | {ph1[x]:.5f} | {ph2[x]:.5f} | {z:.5f} | {w} | {fe:.5f} | {z - ph2[x]:+.1e} |")
        else:
            P(f"| {x:g} | {ph1[x]:.5f} | {ph2[x]:.5f} | {z:.5f} | {w} | | |")
        phr.append((x, z, w))
    P("")
    if sens:
        P("## Sensitivity to the triangulation (Q_in and z_exit q-estimator)\n")
        P("| mesh | Nz | Q_in | z_exit | Q_in of the reference mesh |")
        P("|---|---|---|---|---|")
        for label, rs in sens:
            for r in rs:
                if r["Nz"] >= 80:
                    ref = allr.get(r["Nz"])
                    P(f"| {label} | {r['Nz']} | {r['Q_in']:.7f} | {r['exit']['z_exit']:.5f} | "
                      f"{ref['Q_in'] if ref else float('nan'):.7f} |")
        P("")
    P("Notes on the sensitivity runs: all triangulations converge towards the same Q (their values "
      "at Nz = 320 differ from the reference mesh by -2e-5 ... +1.5e-4, the differences shrinking under "
      "refinement). With "
      "alternating diagonals the nodal reactions along the downstream slope alternate from node to "
      "node, which defeats the local two-node exit-point estimator (z_exit column meaningless for that "
      "mesh); the shorter-diagonal rule avoids this. Nxi = 2 Nz gives square cells at z = 2 "
      "(Nxi = 1.4 Nz would be square at mid height z = 5, Nxi = 2.4 Nz at the base); 1.4 and 2.4 "
      "give the same Q and z_exit within the stated uncertainties.\n")
    P("## Self-checks\n")
    for k, v in ck_t.items():
        P(f"- {k}: {v}")
    P("")
    P(f"Wall time of the main run (self-checks + Nz = 10..{f3['Nz']}): {main.get('t_total', float('nan')):.0f} s "
      "(single thread).\n")
    P("## Reproduce (OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1, one run at a time)\n")
    P("```")
    P("python bench/trapezoid_fe.py --grids 10,20,40,80,160,320,640,1280           # main, ~12 min (1280: 10 min, ~9 GB)")
    P("python bench/trapezoid_fe.py --no-selfcheck --grids 200,210,...,400 --json out/trapezoid_fe_scan.json      # ~5 min")
    P("python bench/trapezoid_fe.py --no-selfcheck --grids 320,600,610,...,670 --json out/trapezoid_fe_scan640.json  # ~10 min")
    P("python bench/trapezoid_fe.py --no-selfcheck --grids 40,80,160,320 --diag alt|long --json out/trapezoid_fe_alt|long.json")
    P("python bench/trapezoid_fe.py --no-selfcheck --grids 40,80,160,320 --nxi-factor 2.4|1.4 --json out/trapezoid_fe_nxi24|nxi14.json")
    P("python bench/trapezoid_fe.py --report    # writes this file and tests/data/reference/trapezoid_fe.csv")
    P("```")
    with open(md_path, "w") as f:
        f.write("\n".join(lines) + "\n")
    # ---------------- CSV
    with open(csv_path, "w") as f:
        w = f.write
        w("# Example 4 (trapezoidal embankment, steady variably saturated seepage) - independent reference.\n")
        w("# Solver: bench/trapezoid_fe.py (standalone numpy/scipy, not sphpetsc). Steady Richards div(K(h) grad(h+z))=0,\n")
        w("#   P1 Galerkin FE, element K = mean of the 3 nodal K(h); Newton with analytic Jacobian + SuperLU + line search;\n")
        w("#   seepage faces (upstream slope z>8, crest, downstream slope z>1) by a primal-dual active set (Signorini).\n")
        w("# Geometry: trapezoid (0,0),(24,0),(14,10),(10,10); H=8 on upstream slope z<=8, H=1 on downstream slope z<=1;\n")
        w("#   impervious base. Soil: van Genuchten-Mualem Ks=1 m/day, alpha=2.24 1/m, n=2.286, m=1-1/n, l=0. Units m, day.\n")
        w("# Mesh: (Nxi x Nz) grid mapped by x = z + xi (24-2z), Nxi = 2 Nz, quads split along the shorter diagonal;\n")
        w(f"#   grids Nz = {', '.join(str(r['Nz']) for r in res)} (+ Nz = 200..400 and 600..670 step 10 for the exit point).\n")
        w("# Q = discharge per unit width [m^2/day] = sum of nodal reactions on the upstream Dirichlet nodes (= outflow\n")
        w("#   through tail water + seepage face to round-off). Richardson extrapolation from Nz = "
          f"{f1['Nz']},{f2['Nz']},{f3['Nz']},\n")
        w(f"#   observed order p = {out['Q_in']['p']:.3f}; uncertainty = GCI (safety factor 1.25).\n")
        w("# z_exit = elevation of the exit point on the downstream slope [m] (upper end of the seeping part), from the\n")
        w("#   zero of q^2 (q = nodal outflow density, q ~ sqrt(z_exit - z)) extrapolated from the active nodes below it;\n")
        w("#   averaged over one cycle of its position relative to the nodes (8 grids) at Nz~235, ~315 and ~635, then\n")
        w(f"#   extrapolated with p = {oz['p_assumed']:.3f} ({oz.get('p_src', '')}); uncertainty covers p in [0.5,1] and the residual oscillation.\n")
        w("# s_exit = sqrt(2) z_exit = distance along the downstream slope from the toe (24,0). Q_tail/Q_seep: split of Q.\n")
        w(f"# Phreatic line: highest h=0 crossing along verticals x, finest grid Nz={f3['Nz']} (only verticals where it is\n")
        w("#   inside the dam; for x<=8 the upstream slope is submerged, for x>=24-z_exit the downstream slope seeps/is\n")
        w(f"#   submerged). Max change of the listed z between Nz={f2['Nz']} and {f3['Nz']}: "
          f"{max(abs(z - ph2[x]) for x, z, wh in phr if wh == 'interior'):.1e} m.\n")
        w("quantity,value,uncertainty\n")
        w(f"Q,{out['Q_in']['ext']:.6f},{out['Q_in']['U']:.6f}\n")
        w(f"z_exit,{oz['ext']:.5f},{oz['U']:.5f}\n")
        w(f"s_exit,{oz['ext'] * math.sqrt(2):.5f},{oz['U'] * math.sqrt(2):.5f}\n")
        w(f"Q_tail,{out['Q_tail']['ext']:.5f},{out['Q_tail']['U']:.5f}\n")
        w(f"Q_seep,{out['Q_seep_dn']['ext']:.5f},{out['Q_seep_dn']['U']:.5f}\n")
        w("x,z_phreatic\n")
        for x, z, wh in phr:
            if wh == "interior":
                w(f"{x:g},{z:.5f}\n")
    return out

# ---------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grids", default="10,20,40,80,160")
    ap.add_argument("--nxi-factor", type=float, default=2.0)
    ap.add_argument("--diag", default="short", choices=["short", "long", "alt"])
    ap.add_argument("--no-selfcheck", action="store_true")
    ap.add_argument("--report", action="store_true",
                    help="only collect out/trapezoid_fe*.json and write the CSV and MD")
    ap.add_argument("--selfcheck-only", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--json", default=os.path.join(os.path.dirname(__file__), "..", "out", "trapezoid_fe.json"))
    args = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    if args.report:
        write_report(os.path.join(here, "..", "out"),
                     os.path.join(here, "..", "tests", "data", "reference", "trapezoid_fe.csv"),
                     os.path.join(here, "trapezoid_fe.md"))
        return
    t_start = time.time()
    log = lambda s: print(s, flush=True)
    t0 = time.time()
    checks = {} if args.no_selfcheck else selfchecks(log)
    t_checks = time.time() - t0
    if args.selfcheck_only:
        return
    grids = [int(g) for g in args.grids.split(",")]
    soil = VanGenuchten()
    results = []
    prev = None
    for Nz in grids:
        assert Nz % 10 == 0
        Nxi = int(round(args.nxi_factor * Nz))
        t0 = time.time()
        mesh = Mesh(Nxi, Nz, args.diag)
        log(f"grid Nz={Nz} Nxi={Nxi}: nodes={mesh.N} elements={len(mesh.tri)} "
            f"angles [{mesh.min_angle:.1f},{mesh.max_angle:.1f}] obtuse={mesh.frac_obtuse:.3f}")
        if prev is None:
            H0, act0 = None, None
        else:
            H0, hf = interp_to(prev[0], prev[1]["H"], mesh)
            _, _, seep = boundary_sets(mesh)
            act0 = seep & (hf >= -1e-12)
        sol = solve_problem(mesh, soil, H0=H0, active0=act0, log=log)
        wall = time.time() - t0
        fl = fluxes(mesh, sol)
        ex = exit_point(mesh, sol)
        ph = phreatic(mesh, sol)
        rec = dict(Nz=Nz, Nxi=Nxi, nodes=mesh.N, elements=len(mesh.tri), wall=wall,
                   max_angle=mesh.max_angle, frac_obtuse=mesh.frac_obtuse,
                   **{k: float(v) for k, v in fl.items()}, exit=ex, phreatic=ph, stats=sol["stats"],
                   up_active=int((sol["active"] & mesh.up).sum()),
                   crest_active=int((sol["active"] & mesh.crest).sum()))
        results.append(rec)
        log(f"  Q_in={fl['Q_in']:.8f} Q_tail={fl['Q_tail']:.8f} Q_seep_dn={fl['Q_seep_dn']:.8f} "
            f"Q_seep_other={fl['Q_seep_other']:.3e} mismatch={fl['mismatch']:.2e}")
        log(f"  exit: z_last={ex['z_last_active']:.4f} z_exit={ex['z_exit']:.5f} h={ex['z_exit_h']:.5f} p2={ex['z_exit_p2']:.5f} "
            f"far={ex['z_exit_p32_far']:.5f} q={ex.get('z_exit_q', np.nan):.5f} contiguous={ex.get('contiguous')}")
        log(f"  stats={sol['stats']} wall={wall:.1f}s")
        prev = (mesh, sol)
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(dict(checks=checks, results=results, t_checks=t_checks, diag=args.diag,
                       nxi_factor=args.nxi_factor,
                       t_total=time.time() - t_start), f, indent=1, default=float)
    log(f"total wall {time.time() - t_start:.1f}s; wrote {args.json}")


if __name__ == "__main__":
    main()
