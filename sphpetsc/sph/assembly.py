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
_EV_STREAM = PETSc.Log.Event("sph_streamed_gradient")


def csr_to_petsc(comm, csr, col_global: np.ndarray, n_local: int, n_global: int) -> PETSc.Mat:
    """An MPIAIJ Mat from a local-row CSR whose columns index the owned+ghost set."""
    indptr = csr.indptr.astype(PETSc.IntType)
    cols = col_global[csr.indices].astype(PETSc.IntType)
    return _aij(comm, indptr, cols, csr.data, n_local, n_global)


def release_freed_memory() -> None:
    """Give memory freed by numpy back to the operating system (glibc ``malloc_trim``).

    The per-block temporaries (a few MB each) come from the heap, and glibc keeps freed heap
    pages; the Mats and large arrays that follow are mapped separately and cannot reuse them,
    so without this the resident set carries the freed blocks to the end of the set-up
    (measured at 10^6 particles: about 400 MB). A no-op where glibc is not the allocator.
    """
    if _LIBC[0] is None:
        try:
            import ctypes

            lib = ctypes.CDLL("libc.so.6")
            _LIBC[0] = lib if hasattr(lib, "malloc_trim") else False
        except OSError:
            _LIBC[0] = False
    if _LIBC[0]:
        _LIBC[0].malloc_trim(0)


_LIBC = [None]


def _preallocated(comm, indptr_d, cols_d, n_local: int, n_global: int) -> PETSc.Mat:
    """An MPIAIJ Mat with the pattern's nonzeros allocated (and holding zeros)."""
    A = PETSc.Mat().createAIJ(size=((n_local, n_global), (n_local, n_global)), comm=comm)
    A.setPreallocationCSR((indptr_d, cols_d))
    A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
    return A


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


def _pattern(indptr, col_local, row_all, n: int, extra=None):
    """The nonzero pattern all operator Mats share: (indptr_d, cols_d), PetscInt, global cols.

    Each row holds its diagonal first, then its pairs (in the order of the pair store), then
    any ``extra`` entries (local row, global column) that are not pairs or the diagonal, e.g.
    the soil particle an eq. (74) mirror particle copies, which may lie beyond the kernel
    support. W stores zeros on its diagonal and the extras, G on the extras, so W, G and the
    implicit Jacobian share one pattern (MatAXPY with SAME_NONZERO_PATTERN).
    """
    it = PETSc.IntType
    row_all = np.asarray(row_all)
    counts = np.diff(indptr)
    cols = row_all[col_local].astype(it)
    diag = row_all[:n].astype(it)
    if extra is not None and len(extra[0]):
        e_row, e_col = (np.asarray(a) for a in extra)
        e_col = e_col.astype(it)
        rows = np.repeat(np.arange(n, dtype=np.int64), counts)
        base = int(row_all.max(initial=0)) + 2
        have = np.concatenate([rows * base + cols, np.arange(n, dtype=np.int64) * base + diag])
        new = ~np.isin(e_row.astype(np.int64) * base + e_col, have)
        e_row, e_col = e_row[new], e_col[new]
        order = np.argsort(e_row, kind="stable")
        e_row, e_col = e_row[order], e_col[order]
        del rows, have
    else:
        e_row, e_col = np.zeros(0, np.int64), np.zeros(0, it)
    n_extra = np.bincount(e_row, minlength=n)
    indptr_d = np.concatenate([[0], np.cumsum(1 + counts + n_extra)]).astype(it)
    # insert the diagonal before each row's pairs, the extras after them
    cols_d = np.insert(cols, np.asarray(indptr[:-1]), diag)
    del cols
    if len(e_row):
        row_end = np.asarray(indptr[1:]) + np.arange(1, n + 1)  # in cols_d, after the diagonals
        cols_d = np.insert(cols_d, row_end[e_row], e_col)
    return indptr_d, cols_d.astype(it, copy=False)


def _row_any(flags: np.ndarray, indptr: np.ndarray) -> np.ndarray:
    """Per CSR row: is any pair flag set (False for an empty row)."""
    n = len(indptr) - 1
    out = np.zeros(n, bool)
    counts = np.diff(indptr)
    rows = np.flatnonzero(counts)
    if rows.size:
        out[rows] = np.logical_or.reduceat(np.asarray(flags, bool), np.asarray(indptr[:-1])[rows])
    return out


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
    laplacian_only : an isotropic scene: build one ``W[(0, 0)]`` holding the Laplacian
        :math:`\sum_m W^{mm}` (and the summed correction moments) instead of one Mat per
        diagonal component; the flux term then applies k_xx (= k_yy) to it.
    block_rows : rows per block of the build. Except for the ``conservative`` scheme (one
        global solve) and ``keep_geometry``, pairs and weights exist only for one block at a
        time; between the two passes only the neighbour columns are kept (4 bytes per pair;
        r_ji is recomputed from the coordinates), and pass 2 writes the weights straight into
        the preallocated Mats.

    Notes
    -----
    Memory (2D, 20 pairs per particle, measured in docs/performance.md): each Mat holds
    12 bytes per nonzero; the build's peak adds the neighbour store (4 bytes per pair) and one
    block's temporaries. Measured at 10^6 particles, 1 rank, the isotropic operators
    (G_x, G_y, W): peak 1.5 KB per particle for the whole process, 0.94 KB retained.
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
        laplacian_only: bool = False,
        block_rows: int = ops.ROW_BLOCK,
        pair_scale: np.ndarray | None = None,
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

        conservative = scheme == "conservative"
        # (the conservative scheme keeps one Mat per component: its moment conditions are
        # per component)
        self.laplacian_only = bool(laplacian_only) and not conservative
        self.div_calls = 0  # div_k_grad_isotropic evaluations (last_products belong to the last)
        if self.laplacian_only and anisotropic:
            raise InputError("laplacian_only needs an isotropic scene (anisotropic=False)")
        if self.laplacian_only:
            self.components = [all_comps[0]]
        # the conservative scheme solves for all pairs at once; the others are row-local and
        # are built one block of rows at a time (only one block's temporaries exist)
        whole = conservative or keep_geometry
        rows_per_block = max(particles.n_local, 1) if whole else max(1, int(block_rows))
        n, N = particles.n_local, particles.n_global
        x_all, v_all, h_all = particles.x_all, particles.volume_all, particles.h_all
        # pair factor 4 s_i s_j / (s_i + s_j)^2 on W (1 where s_i = s_j): with s = k_sat it
        # turns the arithmetic pair mean of k into the harmonic mean of k_sat across a material
        # interface (SeepageProblem, -seepage_interface_mean); NaN: no factor on that particle
        s_all = None
        if pair_scale is not None:
            ps_ = np.asarray(pair_scale, float)
            s_all = np.concatenate([ps_, particles.ghost_values(ps_)])

        # ---- pass 1: pairs, eq. (68) D_surf, support offsets, the neighbour store -----------
        t0 = time.perf_counter()
        self.dsurf = np.zeros(n)
        self.support_offset = np.zeros(n)
        self.nearest = np.full(n, np.inf)
        store_col, counts, whole_geom = [], np.zeros(n, np.int64), None
        t_kernel = 0.0
        with _EV_PAIRS:
            for s, g in ops.iter_pair_blocks(x_all, v_all, h_all, n,
                                             support=self.kernel.support,
                                             order=particles.gid_all, block=rows_per_block):
                if cut is not None:
                    g = _remove_pairs(g, cut(_Absolute(g, s), x_all))
                e = s + g.n_rows
                tk = time.perf_counter()
                self.nearest[s:e] = _row_min(g.r, g.indptr, g.n_rows)
                # eq. (68): D_surf = sum_j V_j W_ij (self included); < threshold: free surface
                wk = g.Vj * ops._kernel_values(g, self.kernel)
                self.dsurf[s:e] = g.rowsum(wk) + particles.volume[s:e] * self.kernel.value(
                    0.0, particles.h[s:e])
                # kernel-weighted centroid offset |sum_j V_j W_ij r_ji| / (h_i D_surf,i):
                # 0.25 or more on a truncated (free-surface) support, < 0.15 inside even on
                # jittered sets
                c1 = np.stack([g.rowsum(wk * g.rji[:, a]) for a in range(d)], axis=1)
                self.support_offset[s:e] = np.linalg.norm(c1, axis=1) / (
                    particles.h[s:e] * self.dsurf[s:e])
                t_kernel += time.perf_counter() - tk
                counts[s:e] = np.diff(g.indptr)
                if whole:
                    whole_geom = g
                else:  # r_ji is recomputed from the coordinates in pass 2 (bitwise the same)
                    store_col.append(g.col)
                del g, wk, c1
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if not whole:
            col_store = np.concatenate(store_col) if store_col else np.zeros(0, np.int32)
            del store_col
        n_pairs = int(indptr[-1])
        release_freed_memory()  # the blocks' temporaries (see release_freed_memory)
        t1 = time.perf_counter()

        with _EV_WEIGHTS:
            # ---- free surface (eq. 68/72) and the surface band: exchanged flags -------------
            self.free_surface = self.dsurf < surface_threshold
            if surface_offset is not None:
                # eq. (68) alone flags interior particles of disordered sets, whose D_surf
                # fluctuates (measured: unrelaxed random points, most of the set), and they
                # then get eq. (72)'s uncorrected weights: a truncated support is also
                # one-sided
                self.free_surface &= self.support_offset > surface_offset
            pair_row = np.repeat(np.arange(n, dtype=np.int32), counts)
            pair_col = whole_geom.col if whole else col_store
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
                near = _row_any(tf_all[pair_col], indptr)
                self.free_surface &= movable | near
            # the surface band: free-surface particles and their neighbours
            surf_all = np.concatenate(
                [self.free_surface, particles.ghost_values(self.free_surface.astype(float)) > 0.5])
            band = self.free_surface | (
                _row_any(surf_all[pair_col], indptr))
            band_all = np.concatenate([band, particles.ghost_values(band.astype(float)) > 0.5])
            on_pairs = band_all[pair_row] | band_all[pair_col]
            del surf_all, band_all, pair_row
            plain_band = surface_weights == "plain" and bool(
                self.comm.allreduce(int(on_pairs.any())))
            touched = _row_any(on_pairs, indptr) if plain_band else np.zeros(n, bool)
            self.uncorrected = touched if plain_band else None

            # ---- the Mats: the shared pattern, preallocated; values filled block by block -----
            tp = time.perf_counter()
            comps = self.components
            indptr_d, cols_d = _pattern(indptr, pair_col, particles.row_all, n, extra_entries)
            mats = [_preallocated(self.comm, indptr_d, cols_d, n, N)
                    for _ in range(d + len(comps))]
            del indptr_d, cols_d
            t_alloc = time.perf_counter() - tp

            # ---- pass 2: weights, one block at a time, straight into the Mats ---------------
            self.report = ops.NormalisationReport()
            wanted = all_comps[:d] if self.laplacian_only else comps
            rowsum = [np.zeros(n) for _ in comps]
            corr = [None for _ in comps]
            singular, fallback = [], []
            blocks = [(0, n)] if whole else [(s, min(s + rows_per_block, n))
                                             for s in range(0, n, rows_per_block)]
            rows_global = particles.rows.astype(PETSc.IntType)
            for s, e in blocks:
                ps, pe = int(indptr[s]), int(indptr[e])
                if whole:
                    g = whole_geom
                else:
                    g = ops.make_geometry(x_all, v_all, h_all, s, e,
                                          np.repeat(np.arange(e - s), counts[s:e]),
                                          col_store[ps:pe])
                on = on_pairs[ps:pe] if plain_band else None
                gws, sws, L, gw, rep = _block_weights(g, self.kernel, scheme, wanted, on,
                                                      touched[s:e] if plain_band else None)
                singular.append(rep.singular + s)
                fallback.append(rep.moment_fallback + s)
                if self.laplacian_only:  # W = sum_m W^mm, corr = sum_m corr^mm
                    sws = [_summed(sws)]
                if conservative:
                    # symmetric pair coefficients closest to the (band-adjusted) eq. (52)
                    # ones that keep every fully supported moving row exact for quadratics
                    # (sphpetsc.sph.conservative); the surface band's eq. (39) pairs start
                    # symmetric
                    movable = (np.ones(n, bool) if surface_candidates is None
                               else np.asarray(surface_candidates, bool))
                    self.constrained = movable & (self.support_offset < CONSERVATIVE_OFFSET_MAX)
                    sws = conservative_weights(
                        particles, g, self.kernel, sws, L, gw, comps,
                        symmetric_pairs=on if plain_band else None,
                        constrained=self.constrained, report=self.report)
                # block CSR with the diagonal first in each row (the pattern's layout)
                bi = (indptr[s:e + 1] - ps) + np.arange(e - s + 1)
                bj = np.empty(pe - ps + (e - s), dtype=PETSc.IntType)
                diag = bi[:-1]
                offd = np.ones(len(bj), bool)
                offd[diag] = False
                bj[diag] = rows_global[s:e]
                bj[offd] = particles.row_all[g.col]
                bi = bi.astype(PETSc.IntType)
                bv = np.empty(len(bj))
                for m in range(d):  # G: w on the pairs, -sum_j w_ij on the diagonal
                    bv[offd] = gws[m].w
                    bv[diag] = -g.rowsum(gws[m].w)
                    mats[m].setValuesIJV(bi, bj, bv, rowmap=rows_global[s:e])
                fpair = 1.0
                if s_all is not None:
                    si, sj = s_all[s + g.row], s_all[g.col]
                    with np.errstate(invalid="ignore", divide="ignore"):
                        fpair = np.where(np.isfinite(si) & np.isfinite(sj) & (si + sj > 0),
                                         4.0 * si * sj / (si + sj) ** 2, 1.0)
                for k, ow in enumerate(sws):  # W: w on the pairs, an explicit zero diagonal
                    wk_ = ow.w * fpair
                    bv[offd] = wk_
                    bv[diag] = 0.0
                    mats[d + k].setValuesIJV(bi, bj, bv, rowmap=rows_global[s:e])
                    rowsum[k][s:e] = g.rowsum(wk_)
                    if ow.corr is not None:
                        if corr[k] is None:
                            corr[k] = np.zeros((n, d))
                        corr[k][s:e] = ow.corr
                del gws, sws, L, gw, g, bi, bj, bv
            if not conservative:
                self.constrained = None
            self.report.singular = np.concatenate(singular) if singular else np.zeros(0, int)
            self.report.moment_fallback = (np.concatenate(fallback) if fallback
                                           else np.zeros(0, int))
            self.geom = whole_geom if keep_geometry else None
            del on_pairs, pair_col
            if not whole:
                del col_store
        t2 = time.perf_counter()

        release_freed_memory()
        with _EV_ASSEMBLY:
            for A in mats:
                A.assemble()
            self.G = mats[:d]
            # W, G and the implicit solver's Jacobian share one nonzero pattern (W stores an
            # explicit zero diagonal), so MatAXPY between them is SAME_NONZERO_PATTERN
            self.W = dict(zip(comps, mats[d:]))
            self.rowsum, self.corr = {}, {}
            for k, c in enumerate(comps):
                self.rowsum[c] = particles.global_vector(rowsum[k])
                # whether the scheme has a correction term is a global fact: a rank whose
                # rows all fell back (or that owns no row) must still create the Vecs
                has_corr = self.comm.allreduce(int(corr[k] is not None), op=MPI.MAX)
                ck = corr[k] if corr[k] is not None else np.zeros((n, d))
                self.corr[c] = (None if not has_corr
                                else [particles.global_vector(ck[:, m]) for m in range(d)])
            del corr, rowsum
        t3 = time.perf_counter()
        self.timings = {"neighbours": t1 - t0 - t_kernel,
                        "weights": t2 - t1 + t_kernel - t_alloc,
                        "assembly": t3 - t2 + t_alloc}
        self._work = [particles.global_vector() for _ in range(5)]
        self._b = [particles.global_vector() for _ in range(d)]
        self._dense = None  # see _fused
        self.n_pairs = self.comm.allreduce(n_pairs)
        # what a streamed gradient (release_gradients) recomputes the pairs from
        self._cut, self._block_rows = cut, rows_per_block
        self._can_stream = self.laplacian_only and not whole

    @property
    def gradients_held(self) -> bool:
        """Whether the gradient Mats ``G`` of eq. (36) are assembled (see :meth:`release_gradients`)."""
        return self.G is not None

    def release_gradients(self, correct: np.ndarray) -> None:
        r"""Build :meth:`laplacian_head_operator` and free the gradient Mats (collective).

        An isotropic scene's fluxes need ``G`` only inside the constant :math:`W_H`; after it
        is built, G serves the discharge of an output alone, which :meth:`gradients` then
        recomputes from the particles block by block. This frees d of the d + 1 operator Mats
        (2D: 504 of 756 bytes per particle at 21 nonzeros per row), at the price of a pair
        search and the eq. (36) normalisation per output. G is scaled in place into
        :math:`W_H` as it goes (no work Mat at this peak).
        """
        if not self._can_stream:
            raise InputError("release_gradients needs an isotropic scene built block by block "
                             "(laplacian_only=True, no kept geometry)")
        if self.G is None:
            return
        self.laplacian_head_operator(correct, consume_gradients=True)
        for A in self.G:
            A.destroy()
        self.G = None
        release_freed_memory()

    def gradients(self, fields: list) -> list:
        r"""The normalised gradients eq. (36) :math:`\tilde\nabla f` of several owned-particle
        arrays, each (n_local, d) (collective).

        With ``G`` held, d MatMults per field; after :meth:`release_gradients`, one pass over
        the pairs recomputed block by block (the pair search and eq. 36 weights of the
        set-up, so the same pairs and weights), :math:`(\tilde\nabla f)_i = \sum_j
        w^m_{ij}(f_j - f_i)`, equal to G's rows to round-off.
        """
        p, d = self.p, self.p.dim
        n = p.n_local
        out = [np.zeros((n, d)) for _ in fields]
        if self.G is not None:
            fv, gv = p.global_vector(), self._work[0]
            for k, f in enumerate(fields):
                fv.getArray()[:] = f
                for m, Gm in enumerate(self.G):
                    Gm.mult(fv, gv)
                    out[k][:, m] = gv.getArray(readonly=True)
            fv.destroy()
            return out
        f_all = [np.concatenate([np.asarray(f, float), p.ghost_values(np.asarray(f, float))])
                 for f in fields]  # collective, before the local loop
        rep = ops.NormalisationReport()
        with _EV_STREAM:
            for s, g in ops.iter_pair_blocks(p.x_all, p.volume_all, p.h_all, n,
                                             support=self.kernel.support, order=p.gid_all,
                                             block=self._block_rows):
                if self._cut is not None:
                    g = _remove_pairs(g, self._cut(_Absolute(g, s), p.x_all))
                L, gw = ops.normalisation_matrices(g, self.kernel, rep)
                gws = ops.gradient_weights(g, L, gw)
                e = s + g.n_rows
                for k, fa in enumerate(f_all):
                    df = fa[g.col] - fa[s + g.row]
                    for m in range(d):
                        out[k][s:e, m] = g.rowsum(gws[m].w * df)
                del L, gw, gws, g
        return out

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
        """Component ``m`` of the normalised gradient, eq. (36) (collective)."""
        if self.G is None:
            out.getArray()[:] = self.gradients([f.getArray(readonly=True)])[0][:, m]
            return out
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

    def laplacian_head_operator(self, correct: np.ndarray, *,
                                consume_gradients: bool = False) -> PETSc.Mat:
        r"""The constant Mat :math:`W_H = \tfrac12 W - \tfrac12\mathrm{diag}(W\mathbf 1)
        - \sum_{m'} \mathrm{diag}(\chi\,c^{m'}) G^{m'}` of an isotropic scene (collective;
        built once and kept).

        With a scalar permeability the correction term of eq. (57),
        :math:`-\sum_{m'} k_i c_i^{m'} (\tilde\nabla^{m'} H)_i`, is :math:`-k_i (C H)_i` for a
        constant C (``correct`` = χ is 0 on the eq. 72 free-surface rows), so it joins the
        :math:`\tfrac12 k\circ(WH - H\circ W\mathbf 1)` term:
        :math:`\nabla\cdot(k\nabla H) = k\circ(W_H H) + \tfrac12 W(kH) - \tfrac12 H\circ(Wk)`.
        One MatMult of :math:`W_H` and one MatMatMult of W with [kH, k] replace a MatMatMult
        with three columns and d gradient MatMults; W's stored (zero) diagonal takes the
        :math:`-\tfrac12 W\mathbf 1` shift without a new nonzero. ``consume_gradients``:
        scale the G in place instead of copies (they are freed next: :meth:`release_gradients`).
        """
        if not self.laplacian_only:
            raise InputError("laplacian_head_operator needs laplacian_only=True")
        if getattr(self, "_WH", None) is None:
            c = self.components[0]
            WH = self.W[c].duplicate(copy=True)
            WH.scale(0.5)
            s = self.p.global_vector()
            if self.corr[c] is not None:
                T = None if consume_gradients else self.G[0].duplicate(copy=False)
                for m, Gm in enumerate(self.G):
                    if consume_gradients:
                        T = Gm
                    else:
                        Gm.copy(T, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                    s.getArray()[:] = np.asarray(correct, float) * self.corr[c][m].getArray(
                        readonly=True)
                    T.diagonalScale(s, None)
                    WH.axpy(-1.0, T, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                if not consume_gradients:
                    T.destroy()
            s.getArray()[:] = -0.5 * self.rowsum[c].getArray(readonly=True)
            WH.setDiagonal(s, addv=PETSc.InsertMode.ADD_VALUES)
            WH.assemble()
            s.destroy()
            self._WH = WH
        return self._WH

    def div_k_grad_isotropic(self, k: PETSc.Vec, H: PETSc.Vec, out: PETSc.Vec,
                             correct: np.ndarray) -> PETSc.Vec:
        r""":math:`\nabla\cdot(k\nabla H)` of an isotropic scene (eq. 57/72) with
        :meth:`laplacian_head_operator`: one MatMult and one two-column MatMatMult (collective).
        Same numbers as :meth:`div_k_grad` to round-off.

        ``k`` may be :meth:`isotropic_k_vector` (it then already is X's second column). The
        products :math:`W_H H` and :math:`Wk` stay readable as :attr:`last_products` until the
        next call (the implicit Jacobian reuses them at the same iterate).
        """
        with _EV_DIVKGRAD:
            WH = self.laplacian_head_operator(correct)
            X, xk_vec, Y, whh = self._fused2()
            c = self.components[0]
            kk = k.getArray(readonly=True)
            hh = H.getArray(readonly=True)
            xa = X.getDenseArray()
            np.multiply(kk, hh, out=xa[:, 0])
            if k is not xk_vec:
                xa[:, 1] = kk
            self.W[c].matMult(X, result=Y)  # [W (k H), W k]
            WH.mult(H, whh)
            self.div_calls += 1
            ya = Y.getDenseArray()
            o = out.getArray()
            tmp = self._iso_buffers()
            # k (W_H H) + 0.5 (W(kH) - H (Wk)), in place
            np.multiply(kk, whh.getArray(readonly=True), out=o)
            np.multiply(hh, ya[:, 1], out=tmp)
            np.subtract(ya[:, 0], tmp, out=tmp)
            tmp *= 0.5
            o += tmp
        return out

    @property
    def last_products(self):
        """(W_H H, W k) of the last :meth:`div_k_grad_isotropic` as local arrays (views)."""
        X, xk_vec, Y, whh = self._fused2()
        return whh.getArray(readonly=True), Y.getDenseArray()[:, 1]

    def isotropic_k_vector(self) -> PETSc.Vec:
        """A Vec that is the k column of :meth:`div_k_grad_isotropic`'s dense block: writing k
        there saves a copy per evaluation (collective on first use)."""
        return self._fused2()[1]

    def _iso_buffers(self):
        if getattr(self, "_iso_buf", None) is None:
            self._iso_buf = np.empty(self.p.n_local)
        return self._iso_buf

    def _fused2(self):
        """Dense N×2 blocks X = [kH, k] and Y = W X for :meth:`div_k_grad_isotropic`, a Vec
        aliasing X's k column, and the Vec of W_H H."""
        if getattr(self, "_dense2", None) is None:
            p = self.p
            n, N = p.n_local, p.n_global
            X = PETSc.Mat().createDense(((n, N), (PETSc.DECIDE, 2)), comm=self.comm)
            X.setUp()
            X.assemble()
            xk = PETSc.Vec().createWithArray(X.getDenseArray()[:, 1], size=(n, N),
                                              comm=self.comm)
            Y = self.W[self.components[0]].matMult(X)
            self._dense2 = (X, xk, Y, p.global_vector())
        return self._dense2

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
        for A in (self.G or []) + list(self.W.values()):
            A.destroy()
        if getattr(self, "_WH", None) is not None:
            self._WH.destroy()
        if getattr(self, "_dense2", None) is not None:
            self._dense2[0].destroy()
            self._dense2[2].destroy()
        if self._dense is not None:
            X, xcols, Y, ycols = self._dense
            for v in xcols + [v for vs in ycols.values() for v in vs]:
                v.destroy()
            for A in [X, *Y.values()]:
                A.destroy()
            self._dense = None


class _Absolute:
    """A block geometry seen with absolute row numbers (what an interface ``cut`` expects)."""

    def __init__(self, geom, start):
        self.row = geom.row + start
        self.col = geom.col


def _summed(weights: list) -> "ops.OperatorWeights":
    """The sum of several components' weights (the Laplacian = sum of W^mm)."""
    w = sum(ow.w for ow in weights)
    corrs = [ow.corr for ow in weights if ow.corr is not None]
    return ops.OperatorWeights(w, sum(corrs) if corrs else None)


def _block_weights(g, kernel, scheme, components, on, touched):
    """Gradient (eq. 36) and second-derivative weights of one block of rows.

    ``on``/``touched``: the pairs of the surface band and the rows that have one (eq. 72 with
    the plain kernel gradient both ways on band pairs, no correction on touched rows), or None.
    Returns (gradient weights, second-derivative weights, L, gw, report).
    """
    rep = ops.NormalisationReport()
    conservative = scheme == "conservative"
    L, gw = ops.normalisation_matrices(g, kernel, rep)
    plain = None
    if on is not None:  # eq. (39) weights (plain kernel gradient)
        plain = ops.second_derivative_weights(g, kernel, "espanol-revenga", gw=gw,
                                              components=components)
    gt = ops.normalised_gradients(g, L, gw)
    gws = ops.gradient_weights(g, L, None, gt=gt)
    sws = ops.second_derivative_weights(g, kernel, "lian2021" if conservative else scheme,
                                        L=L, gt=gt, report=rep, components=components)
    del gt
    if on is not None:
        # eq. (72) on free-surface particles, with the plain kernel gradient (eq. 39 weights)
        # on every pair that touches the surface band (free-surface particles and their
        # neighbours, whose normalisations L differ), both ways: V_i w_ij = V_j w_ji there, so
        # the truncated surface neither gains nor loses water its neighbours do not see. Rows
        # with such a pair carry no correction term (it is not pairwise antisymmetric), like
        # eq. (72).
        for k, ow in enumerate(sws):
            ow.w = np.where(on, plain[k].w, ow.w)
            if ow.corr is not None:
                ow.corr = np.where(touched[:, None], 0.0, ow.corr)
    return gws, sws, L, gw, rep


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
