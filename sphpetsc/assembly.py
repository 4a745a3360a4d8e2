"""SPH operators assembled once as distributed PETSc Mats.

:class:`SPHOperators` builds, for the particles a rank owns (rows) and their halo (columns),

* ``G[m]``      — the normalised gradient of eq. (36), with its diagonal (rows sum to 0);
* ``W[mn]``     — zero-diagonal pair weights :math:`V_j \\mathcal{D}^{mn} \\tilde F_{ij}` of the
  chosen second-derivative scheme, one Mat per component on one nonzero pattern;
* ``rowsum[mn]`` — :math:`\\sum_j w^{mn}_{ij}` (the Vec ``W 1``);
* ``corr[mn]``  — the correction moments :math:`c_i^{mn\\,m'} = \\sum_j V_j r^{m'}_{ji}
  \\mathcal{D}^{mn}\\tilde F_{ij}` as Vecs (or ``None`` for schemes without them).

With these, the seepage operator of eqs. (54)–(57) is a few MatMults and diagonal scalings,
whatever the permeability (see :meth:`div_k_grad` and DESIGN.md):

.. math::
    \\nabla\\cdot(\\mathbf{k}\\nabla H)_i \\approx \\sum_{mn} \\tfrac12\\big[k\\circ(WH)
    - k\\circ H\\circ(W1) + W(k\\circ H) - H\\circ(Wk)\\big]^{mn}
    - \\sum_{m'} b^{m'}\\circ(G^{m'} H), \\quad b^{m'}_i = \\sum_{mn} k^{mn}_i c^{mn\\,m'}_i .

Off-diagonal components (xy, ...) are built only when ``anisotropic=True`` (a scene with some
:math:`k_{xy} \\ne 0`); an isotropic or axis-aligned scene needs only the diagonal components,
and a purely isotropic one only their sum (``laplacian_only=True``).
"""

from __future__ import annotations

import logging
import time

import numpy as np
from petsc4py import PETSc

from . import operators as ops
from .errors import InputError
from .kernels import get_kernel
from .particles import DistributedParticles

__all__ = ["SPHOperators", "csr_to_petsc"]

log = logging.getLogger(__name__)

_EV_PAIRS = PETSc.Log.Event("sph_neighbour_search")
_EV_WEIGHTS = PETSc.Log.Event("sph_weights")
_EV_ASSEMBLY = PETSc.Log.Event("sph_mat_assembly")
_EV_DIVKGRAD = PETSc.Log.Event("sph_div_k_grad")


def csr_to_petsc(comm, csr, col_global: np.ndarray, n_local: int, n_global: int) -> PETSc.Mat:
    """An MPIAIJ Mat from a local-row CSR whose columns index the owned+ghost set."""
    indptr = csr.indptr.astype(PETSc.IntType)
    cols = col_global[csr.indices].astype(PETSc.IntType)
    A = PETSc.Mat().createAIJ(
        size=((n_local, n_global), (n_local, n_global)),
        csr=(indptr, cols, csr.data.astype(PETSc.RealType)),
        comm=comm,
    )
    A.assemble()
    return A


class SPHOperators:
    """Constant operator Mats on a :class:`DistributedParticles` set.

    Parameters
    ----------
    particles : the distributed particle set.
    scheme : second-derivative scheme, one of ``operators.SECOND_DERIVATIVE_SCHEMES``.
    kernel : kernel name.
    components : which (m, n) components to build; default all diagonal ones, plus the
        off-diagonal ones when ``anisotropic``.
    cut : optional callable ``cut(x_i, x_j) -> bool mask`` removing pairs that cross an
        impermeable interface (eq. 73 by cut pairs) before any weight is computed.
    """

    def __init__(
        self,
        particles: DistributedParticles,
        *,
        scheme: str = "lian2021",
        kernel: str = "cubic",
        anisotropic: bool = False,
        cut=None,
        surface_weights: str = "scheme",
        surface_threshold: float = 0.95,
    ):
        if surface_weights not in ("scheme", "plain"):
            raise InputError(f"surface_weights must be 'scheme' or 'plain', got {surface_weights!r}")
        if scheme not in ops.SECOND_DERIVATIVE_SCHEMES:
            raise InputError(
                f"unknown second-derivative scheme {scheme!r}; valid schemes: "
                f"{', '.join(ops.SECOND_DERIVATIVE_SCHEMES)}"
            )
        self.p = particles
        self.comm = particles.comm
        self.scheme = scheme
        self.kernel = get_kernel(kernel, particles.dim)
        d = particles.dim
        all_comps = ops.components(d)
        self.components = all_comps if anisotropic else all_comps[:d]
        self.timings: dict[str, float] = {}

        t0 = time.perf_counter()
        with _EV_PAIRS:
            geom = ops.find_pairs(
                particles.x_all, particles.volume_all, particles.h_all, particles.n_local,
                support=self.kernel.support, order=particles.gid_all,
            )
            if cut is not None:
                geom = _remove_pairs(geom, cut(geom, particles.x_all))
        self.geom = geom
        t1 = time.perf_counter()
        with _EV_WEIGHTS:
            self.report = ops.NormalisationReport()
            L, gw = ops.normalisation_matrices(geom, self.kernel, self.report)
            gws = ops.gradient_weights(geom, L, gw)
            sws = ops.second_derivative_weights(
                geom, self.kernel, scheme, L=L, gw=gw, report=self.report
            )
            # eq. (68): D_surf = sum_j V_j W_ij (self included); < threshold: free surface
            wk = geom.Vj * self.kernel.value(geom.r, geom.hij)
            self.dsurf = geom.rowsum(wk) + particles.volume * self.kernel.value(0.0, particles.h)
            self.free_surface = self.dsurf < surface_threshold
            # the surface band: free-surface particles and their neighbours
            surf_all = np.concatenate(
                [self.free_surface, particles.ghost_values(self.free_surface.astype(float)) > 0.5])
            band = self.free_surface | (
                np.bincount(geom.row, weights=surf_all[geom.col], minlength=geom.n_rows) > 0)
            band_all = np.concatenate([band, particles.ghost_values(band.astype(float)) > 0.5])
            on = band_all[geom.row] | band_all[geom.col]
            if surface_weights == "plain" and self.comm.allreduce(int(on.any())):
                # eq. (72) on free-surface particles, with the plain kernel gradient (eq. 39
                # weights) on every pair that touches the surface band (free-surface particles
                # and their neighbours, whose normalisations L differ), both ways: V_i w_ij =
                # V_j w_ji there, so the truncated surface neither gains nor loses water its
                # neighbours do not see. Rows with such a pair carry no correction term (it is
                # not pairwise antisymmetric), like eq. (72).
                plain = ops.second_derivative_weights(geom, self.kernel, "espanol-revenga")
                touched = np.bincount(geom.row, weights=on, minlength=geom.n_rows) > 0
                self.uncorrected = touched
                for k, ow in enumerate(sws):
                    ow.w = np.where(on, plain[k].w, ow.w)
                    if ow.corr is not None:
                        ow.corr = np.where(touched[:, None], 0.0, ow.corr)
        t2 = time.perf_counter()
        with _EV_ASSEMBLY:
            cols = particles.row_all
            n, N = particles.n_local, particles.n_global
            mk = lambda csr: csr_to_petsc(self.comm, csr, cols, n, N)  # noqa: E731
            self.G = [mk(w.csr(geom)) for w in gws]
            self.W = {}
            self.rowsum = {}
            self.corr = {}
            comp_index = {c: k for k, c in enumerate(all_comps)}
            for c in self.components:
                ow = sws[comp_index[c]]
                self.W[c] = mk(ow.csr(geom, with_diagonal=False))
                self.rowsum[c] = particles.global_vector(geom.rowsum(ow.w))
                self.corr[c] = (
                    None if ow.corr is None
                    else [particles.global_vector(ow.corr[:, m]) for m in range(d)]
                )
        t3 = time.perf_counter()
        self.timings = {"neighbours": t1 - t0, "weights": t2 - t1, "assembly": t3 - t2}
        self._work = [particles.global_vector() for _ in range(5)]
        self._b = [particles.global_vector() for _ in range(d)]
        self.n_pairs = self.comm.allreduce(len(geom.r))

    # ---------------------------------------------------------------------------------------
    def new_vector(self) -> PETSc.Vec:
        return self.p.global_vector()

    def second_derivative(self, comp: tuple[int, int], f: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """:math:`\\partial^2 f/\\partial x^m\\partial x^n` at every owned particle."""
        W = self.W[comp]
        W.mult(f, out)
        out.axpy(-1.0, self.rowsum[comp] * f)  # - f_i sum_j w_ij
        if self.corr[comp] is not None:
            g = self._work[0]
            for m, Gm in enumerate(self.G):
                Gm.mult(f, g)
                g.pointwiseMult(g, self.corr[comp][m])
                out.axpy(-1.0, g)
        return out

    def gradient(self, f: PETSc.Vec, m: int, out: PETSc.Vec) -> PETSc.Vec:
        """Component ``m`` of the normalised gradient, eq. (36)."""
        self.G[m].mult(f, out)
        return out

    def div_k_grad(self, k: dict, H: PETSc.Vec, out: PETSc.Vec, *, correct=None) -> PETSc.Vec:
        """:math:`\\nabla\\cdot(\\mathbf{k}\\nabla H)` by eqs. (54)–(57) with arithmetic mean k.

        Parameters
        ----------
        k : mapping component (m, n) → Vec of :math:`k^{mn}_i` for every built component
            (off-diagonal entries counted once; they enter twice, for mn and nm).
        H : total head.
        correct : optional Vec mask (1 = apply the correction term of eq. 57, 0 = eq. 72 on
            free-surface particles); ``None`` applies it everywhere.
        """
        with _EV_DIVKGRAD:
            out.set(0.0)
            t_wh, t_kh, t_wk, kh, tmp = self._work[:5]
            b = self._b
            have_corr = False
            for c in self.components:
                kc = k[c]
                fac = 1.0 if c[0] == c[1] else 2.0
                W = self.W[c]
                kh.pointwiseMult(kc, H)
                W.mult(H, t_wh)  # W H
                W.mult(kh, t_kh)  # W (k H)
                W.mult(kc, t_wk)  # W k
                # 0.5 [k (WH) - k H (W1) + W(kH) - H (Wk)]
                t_wh.pointwiseMult(t_wh, kc)
                tmp.pointwiseMult(kh, self.rowsum[c])
                t_wh.axpy(-1.0, tmp)
                t_wh.axpy(1.0, t_kh)
                t_wk.pointwiseMult(t_wk, H)
                t_wh.axpy(-1.0, t_wk)
                out.axpy(0.5 * fac, t_wh)
                if self.corr[c] is not None:
                    for m in range(len(self.G)):
                        tmp.pointwiseMult(kc, self.corr[c][m])
                        if have_corr:
                            b[m].axpy(fac, tmp)
                        else:
                            tmp.copy(b[m])
                            b[m].scale(fac)
                    have_corr = True
            if have_corr:
                for m, Gm in enumerate(self.G):
                    Gm.mult(H, tmp)
                    tmp.pointwiseMult(tmp, b[m])
                    if correct is not None:
                        tmp.pointwiseMult(tmp, correct)
                    out.axpy(-1.0, tmp)
        return out

    def destroy(self):
        for A in self.G + list(self.W.values()):
            A.destroy()


def _remove_pairs(geom: ops.PairGeometry, remove: np.ndarray) -> ops.PairGeometry:
    keep = ~np.asarray(remove, dtype=bool)
    return ops.PairGeometry(
        dim=geom.dim, n_rows=geom.n_rows, n_all=geom.n_all, row=geom.row[keep],
        col=geom.col[keep], rji=geom.rji[keep], r=geom.r[keep], Vj=geom.Vj[keep],
        hij=geom.hij[keep], h_row=geom.h_row,
    )
