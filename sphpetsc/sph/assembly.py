"""SPH operators assembled once as distributed PETSc Mats.

:class:`SPHOperators` builds, for the particles a rank owns (rows) and their halo (columns),

* ``G[m]``      — the normalised gradient of eq. (36), with its diagonal (rows sum to 0);
* ``W[mn]``     — pair weights (stored diagonal, all zero) :math:`V_j \\mathcal{D}^{mn} \\tilde F_{ij}` of the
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
from mpi4py import MPI
from petsc4py import PETSc

from ..errors import InputError
from . import operators as ops
from .conservative import conservative_weights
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
    return _aij(comm, indptr, cols, csr.data, n_local, n_global)


def _aij(comm, indptr, cols, data, n_local: int, n_global: int) -> PETSc.Mat:
    """An assembled MPIAIJ Mat from local-row CSR arrays with global column indices."""
    A = PETSc.Mat().createAIJ(
        size=((n_local, n_global), (n_local, n_global)),
        csr=(np.asarray(indptr, dtype=PETSc.IntType), np.asarray(cols, dtype=PETSc.IntType),
             np.ascontiguousarray(data, dtype=PETSc.RealType)),
        comm=comm,
    )
    A.assemble()
    return A


#: scheme "conservative": rows whose support offset (see SPHOperators) is below this are made
#: exact for quadratics; the others (truncated supports: free surfaces, cut interfaces) are not
CONSERVATIVE_OFFSET_MAX = 0.2


class _Pattern:
    """The nonzero pattern all operator Mats share, built once (global column indices).

    Each row holds its diagonal first, then its pairs, then any ``extra`` entries (global
    columns that are not pairs, e.g. the soil particle an eq. (74) mirror particle copies,
    which may lie beyond the kernel support); W and G store zeros on the diagonal/extras
    they do not use, so W, G and the implicit Jacobian share one pattern (MatAXPY with
    SAME_NONZERO_PATTERN). :meth:`with_diagonal` puts values on it.
    """

    def __init__(self, geom: ops.PairGeometry, row_all: np.ndarray, extra=None):
        n = geom.n_rows
        it = PETSc.IntType
        row_all = np.asarray(row_all).astype(it)
        self.n = n
        self.row = geom.row
        cols = row_all[geom.col]
        n_pair = np.diff(geom.indptr)
        if extra is None:
            e_row, e_col = np.zeros(0, np.int64), np.zeros(0, it)
        else:
            e_row, e_col = (np.asarray(a) for a in extra)
            e_col = e_col.astype(it)
            # drop extras that are already pairs or the diagonal
            key = lambda r, c: r.astype(np.int64) * (int(row_all.max(initial=0)) + 2) + c  # noqa: E731
            have = np.concatenate([key(geom.row, cols), key(np.arange(n), row_all[:n])])
            new = ~np.isin(key(e_row, e_col), have)
            e_row, e_col = e_row[new], e_col[new]
            order = np.argsort(e_row, kind="stable")
            e_row, e_col = e_row[order], e_col[order]
        n_extra = np.bincount(e_row, minlength=n)
        per_row = 1 + n_pair + n_extra
        self.indptr_d = np.concatenate([[0], np.cumsum(per_row)]).astype(it)
        start = self.indptr_d[:-1]
        self.diag = start
        # slot of pair k (row r, its j-th pair): start[r] + 1 + j
        j_in_row = np.arange(len(cols)) - np.repeat(geom.indptr[:-1], n_pair)
        self.pairs = (start[geom.row] + 1 + j_in_row).astype(np.int64)
        e_first = np.concatenate([[0], np.cumsum(n_extra)])[:-1]
        e_j = np.arange(len(e_row)) - np.repeat(e_first, n_extra)
        self.extras = (start[e_row] + 1 + n_pair[e_row] + e_j).astype(np.int64)
        self.cols_d = np.empty(int(self.indptr_d[-1]), dtype=it)
        self.cols_d[self.diag] = row_all[:n]
        self.cols_d[self.pairs] = cols
        self.cols_d[self.extras] = e_col

    def with_diagonal(self, w: np.ndarray) -> np.ndarray:
        """Values on the pattern: w on the pairs, -sum_j w_ij on the diagonal, 0 on extras."""
        v = np.zeros(len(self.cols_d))
        v[self.pairs] = w
        v[self.diag] = -np.bincount(self.row, weights=w, minlength=self.n)
        return v

    def pairs_only(self, w: np.ndarray) -> np.ndarray:
        """Values on the pattern: w on the pairs, 0 on the diagonal and the extras."""
        v = np.zeros(len(self.cols_d))
        v[self.pairs] = w
        return v


class SPHOperators:
    r"""Constant operator Mats on a :class:`DistributedParticles` set.

    Parameters
    ----------
    particles : the distributed particle set.
    scheme : second-derivative scheme, one of ``operators.SECOND_DERIVATIVE_SCHEMES``.
    kernel : kernel name.
    components : which (m, n) components to build; default all diagonal ones, plus the
        off-diagonal ones when ``anisotropic``.
    cut : optional callable ``cut(x_i, x_j) -> bool mask`` removing pairs that cross an
        impermeable interface (eq. 73 by cut pairs) before any weight is computed.
    surface_threshold, surface_offset : a free-surface particle (eq. 68/72) has
        :math:`D_{surf} <` ``surface_threshold`` and, unless ``surface_offset`` is None, a
        kernel-weighted centroid offset :math:`|\sum_j V_j W_{ij}\mathbf{r}_{ji}|/(h_i D_{surf})`
        above ``surface_offset`` (a one-sided support).
    keep_geometry : keep the pair geometry as ``self.geom`` (≈ 50 B per pair, more than the
        Mats); by default it is freed after assembly and ``self.geom`` is ``None``.
    extra_entries : optional (local rows, global columns) added to the shared nonzero pattern
        with zero values (e.g. mirror links of eq. 74 that the implicit Jacobian needs).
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
        surface_offset: float | None = 0.15,
        surface_candidates: np.ndarray | None = None,
        keep_geometry: bool = False,
        extra_entries: tuple[np.ndarray, np.ndarray] | None = None,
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
            #: distance from each owned particle to its nearest neighbour (inf: none)
            self.nearest = _row_min(geom.r, geom.indptr, geom.n_rows)
        t1 = time.perf_counter()
        with _EV_WEIGHTS:
            # eq. (68): D_surf = sum_j V_j W_ij (self included); < threshold: free surface
            wk = geom.Vj * ops._kernel_values(geom, self.kernel)
            self.dsurf = geom.rowsum(wk) + particles.volume * self.kernel.value(0.0, particles.h)
            # kernel-weighted centroid offset |sum_j V_j W_ij r_ji| / (h_i D_surf,i): 0.25 or
            # more on a truncated (free-surface) support, < 0.15 inside even on jittered sets
            c1 = np.stack([geom.rowsum(wk * geom.rji[:, a]) for a in range(d)], axis=1)
            self.support_offset = np.linalg.norm(c1, axis=1) / (particles.h * self.dsurf)
            del c1, wk
            self.free_surface = self.dsurf < surface_threshold
            if surface_offset is not None:
                # eq. (68) alone flags interior particles of disordered sets, whose D_surf
                # fluctuates (measured: unrelaxed random points, most of the set), and they
                # then get eq. (72)'s uncorrected weights: a truncated support is also
                # one-sided
                self.free_surface &= self.support_offset > surface_offset
            if surface_candidates is not None:
                # ``surface_candidates``: the particles that move (not prescribed). A
                # prescribed particle stays a free-surface particle only if a moving neighbour
                # has a truncated support too (a prescribed face, e.g. a dam face); prescribed
                # boundary-particle layers behind fully supported soil particles are boundary
                # data, and the soil rows next to them keep their scheme's weights.
                movable = np.asarray(surface_candidates, bool)
                trunc_free = movable & (self.dsurf < 0.995)
                tf_all = np.concatenate(
                    [trunc_free, particles.ghost_values(trunc_free.astype(float)) > 0.5])
                near = np.bincount(geom.row, weights=tf_all[geom.col], minlength=geom.n_rows) > 0
                self.free_surface &= movable | near
            # the surface band: free-surface particles and their neighbours
            surf_all = np.concatenate(
                [self.free_surface, particles.ghost_values(self.free_surface.astype(float)) > 0.5])
            band = self.free_surface | (
                np.bincount(geom.row, weights=surf_all[geom.col], minlength=geom.n_rows) > 0)
            band_all = np.concatenate([band, particles.ghost_values(band.astype(float)) > 0.5])
            on = band_all[geom.row] | band_all[geom.col]
            plain_band = surface_weights == "plain" and self.comm.allreduce(int(on.any()))
            if not plain_band:
                del on

            self.report = ops.NormalisationReport()
            L, gw = ops.normalisation_matrices(geom, self.kernel, self.report)
            plain = None
            if plain_band:  # eq. (39) weights (plain kernel gradient), see below
                plain = ops.second_derivative_weights(
                    geom, self.kernel, "espanol-revenga", gw=gw, components=self.components)
            gt = ops.normalised_gradients(geom, L, gw)
            conservative = scheme == "conservative"
            if not conservative:
                del gw
            gws = ops.gradient_weights(geom, L, None, gt=gt)
            sws = ops.second_derivative_weights(
                geom, self.kernel, "lian2021" if conservative else scheme, L=L, gt=gt,
                report=self.report, components=self.components,
            )
            del gt
            if not conservative:
                del L
            if plain_band:
                # eq. (72) on free-surface particles, with the plain kernel gradient (eq. 39
                # weights) on every pair that touches the surface band (free-surface particles
                # and their neighbours, whose normalisations L differ), both ways: V_i w_ij =
                # V_j w_ji there, so the truncated surface neither gains nor loses water its
                # neighbours do not see. Rows with such a pair carry no correction term (it is
                # not pairwise antisymmetric), like eq. (72).
                touched = np.bincount(geom.row, weights=on, minlength=geom.n_rows) > 0
                self.uncorrected = touched
                for k, ow in enumerate(sws):
                    ow.w = np.where(on, plain[k].w, ow.w)
                    if ow.corr is not None:
                        ow.corr = np.where(touched[:, None], 0.0, ow.corr)
                del plain
            self.constrained = None
            if conservative:
                # symmetric pair coefficients closest to the (band-adjusted) eq. (52) ones that
                # keep every fully supported moving row exact for quadratics
                # (sphpetsc.sph.conservative); the surface band's eq. (39) pairs start symmetric
                movable = (np.ones(particles.n_local, bool) if surface_candidates is None
                           else np.asarray(surface_candidates, bool))
                self.constrained = movable & (self.support_offset < CONSERVATIVE_OFFSET_MAX)
                sws = conservative_weights(
                    particles, geom, self.kernel, sws, L, gw, self.components,
                    symmetric_pairs=on if plain_band else None,
                    constrained=self.constrained, report=self.report)
                del L, gw
            if plain_band:
                del on
        t2 = time.perf_counter()
        with _EV_ASSEMBLY:
            n, N = particles.n_local, particles.n_global
            pat = _Pattern(geom, particles.row_all, extra_entries)
            n_pairs = len(geom.r)
            self.geom = geom if keep_geometry else None
            del geom  # the pattern holds what assembly needs
            self.G = []
            for ow in gws:
                self.G.append(_aij(self.comm, pat.indptr_d, pat.cols_d, pat.with_diagonal(ow.w),
                                   n, N))
                ow.w = None
            del gws
            self.W = {}
            self.rowsum = {}
            self.corr = {}
            for c, ow in zip(self.components, sws):
                # the pattern of G (an explicit zero diagonal): W, G and the implicit
                # solver's Jacobian share one nonzero pattern, so MatAXPY between them is
                # SAME_NONZERO_PATTERN (a straight add of value arrays, not a merge)
                wd = pat.pairs_only(ow.w)
                self.W[c] = _aij(self.comm, pat.indptr_d, pat.cols_d, wd, n, N)
                del wd
                self.rowsum[c] = particles.global_vector(
                    np.bincount(pat.row, weights=ow.w, minlength=n))
                # whether the scheme has a correction term is a global fact: a rank whose
                # rows all fell back (or that owns no row) must still create the Vecs
                has_corr = self.comm.allreduce(int(ow.corr is not None), op=MPI.MAX)
                corr = ow.corr if ow.corr is not None else np.zeros((n, d))
                self.corr[c] = (
                    None if not has_corr
                    else [particles.global_vector(corr[:, m]) for m in range(d)]
                )
                ow.w = ow.corr = None
            del sws, pat
        t3 = time.perf_counter()
        self.timings = {"neighbours": t1 - t0, "weights": t2 - t1, "assembly": t3 - t2}
        self._work = [particles.global_vector() for _ in range(5)]
        self._b = [particles.global_vector() for _ in range(d)]
        self._dense = None  # see _fused
        self.n_pairs = self.comm.allreduce(n_pairs)

    # ---------------------------------------------------------------------------------------
    def new_vector(self) -> PETSc.Vec:
        return self.p.global_vector()

    def second_derivative(self, comp: tuple[int, int], f: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """:math:`\\partial^2 f/\\partial x^m\\partial x^n` at every owned particle."""
        W = self.W[comp]
        W.mult(f, out)
        t = self._work[1]
        t.pointwiseMult(self.rowsum[comp], f)
        out.axpy(-1.0, t)  # - f_i sum_j w_ij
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

    def _fused(self):
        """Dense N×3 blocks for W·[H, kH, k] in one MatMatMult per component (W read once).

        ``X`` (one, shared) and ``Y[c]`` (one per component) are MATDENSE; Vecs alias their
        columns. Created on the first :meth:`div_k_grad` (collective, like that call).
        """
        if self._dense is None:
            p = self.p
            n, N = p.n_local, p.n_global
            X = PETSc.Mat().createDense(((n, N), (PETSc.DECIDE, 3)), comm=self.comm)
            X.setUp()
            X.assemble()
            xa = X.getDenseArray()

            def cols(arr):
                return [PETSc.Vec().createWithArray(arr[:, c], size=(n, N), comm=self.comm)
                        for c in range(3)]

            Y, ycols = {}, {}
            for c in self.components:
                Y[c] = self.W[c].matMult(X)
                ycols[c] = cols(Y[c].getDenseArray())
            self._dense = (X, cols(xa), Y, ycols)
        return self._dense

    def div_k_grad(self, k: dict, H: PETSc.Vec, out: PETSc.Vec, *, correct=None) -> PETSc.Vec:
        """:math:`\\nabla\\cdot(\\mathbf{k}\\nabla H)` by eqs. (54)–(57) with arithmetic mean k.

        Parameters
        ----------
        k : mapping component (m, n) → Vec of :math:`k^{mn}_i` for every built component
            (off-diagonal entries counted once; they enter twice, for mn and nm).
        H : total head.
        correct : optional Vec mask (1 = apply the correction term of eq. 57, 0 = eq. 72 on
            free-surface particles); ``None`` applies it everywhere.

        Notes
        -----
        Per component the three products :math:`WH`, :math:`W(kH)`, :math:`Wk` are one
        MatMatMult of W with the dense block [H, kH, k] (same numbers as three MatMults).
        """
        with _EV_DIVKGRAD:
            X, (xh, xkh, xk), Y, ycols = self._fused()
            out.set(0.0)
            tmp = self._work[4]
            b = self._b
            have_corr = False
            H.copy(xh)
            for c in self.components:
                kc = k[c]
                fac = 1.0 if c[0] == c[1] else 2.0
                kc.copy(xk)
                xkh.pointwiseMult(kc, H)
                self.W[c].matMult(X, result=Y[c])  # [W H, W (k H), W k]
                t_wh, t_kh, t_wk = ycols[c]
                # 0.5 [k (WH) - k H (W1) + W(kH) - H (Wk)]
                t_wh.pointwiseMult(t_wh, kc)
                tmp.pointwiseMult(xkh, self.rowsum[c])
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
        if self._dense is not None:
            X, xcols, Y, ycols = self._dense
            for v in xcols + [v for vs in ycols.values() for v in vs]:
                v.destroy()
            for A in [X, *Y.values()]:
                A.destroy()
            self._dense = None


def _row_min(values: np.ndarray, indptr: np.ndarray, n: int) -> np.ndarray:
    """Minimum of ``values`` over each CSR row (inf for an empty row)."""
    out = np.full(n, np.inf)
    counts = np.diff(indptr)
    rows = np.flatnonzero(counts)
    if rows.size:
        out[rows] = np.minimum.reduceat(values, indptr[:-1][rows])
    return out


def _remove_pairs(geom: ops.PairGeometry, remove: np.ndarray) -> ops.PairGeometry:
    keep = ~np.asarray(remove, dtype=bool)
    return ops.PairGeometry(
        dim=geom.dim, n_rows=geom.n_rows, n_all=geom.n_all, row=geom.row[keep],
        col=geom.col[keep], rji=geom.rji[keep], r=geom.r[keep], Vj=geom.Vj[keep],
        hij=geom.hij[keep], h_row=geom.h_row,
    )
