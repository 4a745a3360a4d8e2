"""SPH gradient and second-derivative operators as sparse pair weights.

Everything here works on *pair geometry*: for each row particle *i* the list of neighbours *j*
with :math:`\\mathbf{r}_{ji} = \\mathbf{x}_j - \\mathbf{x}_i`, the neighbour volume :math:`V_j`
and the pair smoothing length :math:`h_{ij} = (h_i + h_j)/2`. The same code builds the
operators of one process (serial convenience calls below) and the rows a rank owns in a
distributed run (:mod:`sphpetsc.sph.assembly`), so there is one code path for 1 and N ranks.

Every operator is linear and has the form

.. math::
    \\mathcal{L} f_i = \\sum_j w_{ij} (f_j - f_i)
                     - \\sum_{m'} c_i^{m'} \\, \\tilde\\nabla^{m'} f_i ,

with constant pair weights :math:`w_{ij}` and per-particle correction moments :math:`c_i^{m'}`
multiplying the normalised gradient of eq. (36). Particles do not move, so these are computed
once and stored as sparse matrices.

Schemes
-------
Laplacian (``laplacian``):
    ``"brookshaw"``  eq. (37) (Brookshaw; Cleary & Monaghan),
    ``"bui-nguyen"`` eq. (38) (Bui & Nguyen 2021).
Second derivatives (``second_derivatives``), components ordered xx, yy[, zz], xy[, xz, yz]:
    ``"espanol-revenga"`` eq. (39),
    ``"lian2021"``        eq. (52) (the paper's corrected operator),
    ``"consistent"``      the local moment system of eq. (42), solved per particle for the
    gradient and all second derivatives at once; exact for every quadratic field;
    ``"conservative"``    symmetric pair coefficients (V_i w_ij = V_j w_ji, a pure pair flux)
    closest to the symmetrised eq. (52) weights under the moment conditions of quadratic
    exactness, found by one global solve (:mod:`sphpetsc.sph.conservative`).

Notes
-----
The paper writes :math:`\\mathcal{D}^{mn} = 4 r^m r^n / r^2 - \\delta^{mn}` for 2D. The factor 4
is :math:`d + 2` (it makes :math:`\\sum_j V_j r^a r^b \\mathcal{D}^{mn} F_{ij} = 2 \\delta^{am}
\\delta^{bn}` sym. for an isotropic kernel in *d* dimensions); we use :math:`d + 2`, so 1D gives
eq. (37) and 3D the usual :math:`5 e^m e^n - \\delta^{mn}`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..errors import InputError
from .kernels import Kernel, get_kernel

__all__ = [
    "LAPLACIAN_SCHEMES",
    "SECOND_DERIVATIVE_SCHEMES",
    "LOCAL_SECOND_DERIVATIVE_SCHEMES",
    "PairGeometry",
    "OperatorWeights",
    "components",
    "validate_particles",
    "find_pairs",
    "iter_pair_blocks",
    "make_geometry",
    "normalisation_matrices",
    "normalised_gradients",
    "gradient_weights",
    "laplacian_weights",
    "second_derivative_weights",
    "gradient",
    "laplacian",
    "second_derivatives",
]

log = logging.getLogger(__name__)

LAPLACIAN_SCHEMES = ("brookshaw", "bui-nguyen")
SECOND_DERIVATIVE_SCHEMES = ("espanol-revenga", "lian2021", "consistent", "conservative")
#: the schemes whose pair weights are local (per row); "conservative" needs a global solve
LOCAL_SECOND_DERIVATIVE_SCHEMES = SECOND_DERIVATIVE_SCHEMES[:3]

#: condition number above which a particle's normalisation matrix L (eq. 36) is not inverted
L_COND_MAX = 1.0e8
#: condition number above which the consistent moment system falls back to eq. (52)
MOMENT_COND_MAX = 1.0e10
#: rows per block of the neighbour search (bounds its temporaries)
ROW_BLOCK = 1 << 14


def components(dim: int) -> list[tuple[int, int]]:
    """Second-derivative components (m, n), ordered xx, yy[, zz], xy[, xz, yz]."""
    diag = [(m, m) for m in range(dim)]
    off = [(m, n) for m in range(dim) for n in range(m + 1, dim)]
    return diag + off


_all_components = components  # (second_derivative_weights has an argument of that name)


# --------------------------------------------------------------------------------------------
# input checks and neighbour search
# --------------------------------------------------------------------------------------------
def validate_particles(points, volumes, h, *, offset: int = 0):
    """Check a particle set and return (points, volumes, h) as float arrays.

    Raises
    ------
    InputError
        On NaN/inf coordinates, non-positive volumes or smoothing lengths, or duplicate
        points; the message names the first offending particle (index + ``offset``).
    """
    x = np.asarray(points, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] not in (1, 2, 3):
        raise InputError(f"points must have shape (N, d) with d in 1..3, got {x.shape}")
    n = x.shape[0]
    v = np.broadcast_to(np.asarray(volumes, dtype=float), (n,)).copy()
    hh = np.broadcast_to(np.asarray(h, dtype=float), (n,)).copy()
    for name, arr in (("coordinate", x), ("volume", v), ("smoothing length", hh)):
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise InputError(f"particle {i + offset}: non-finite {name} ({arr[i]})")
    for name, arr in (("volume", v), ("smoothing length h", hh)):
        bad = arr <= 0
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"particle {i + offset}: {name} must be > 0, got {arr[i]}")
    if n > 1:
        dist, idx = cKDTree(x).query(x, k=2)
        dup = dist[:, 1] <= 1e-12 * np.maximum(hh, np.abs(x).max(axis=1))
        if dup.any():
            i = int(np.argmax(dup))
            j = int(idx[i, 1] if idx[i, 0] == i else idx[i, 0])
            i, j = min(i, j), max(i, j)
            raise InputError(
                f"particles {i + offset} and {j + offset} are duplicates "
                f"(both at {x[i].tolist()})"
            )
    return x, v, hh


@dataclass
class PairGeometry:
    """Neighbour pairs of ``n_rows`` row particles.

    Attributes
    ----------
    row, col : (P,) int
        Row particle *i* (0..n_rows-1, int64: ``np.bincount`` casts anything else to int64
        on every call) and neighbour *j* (index into the "all" set, whose first ``n_rows``
        entries are the rows themselves; int32 when the set has fewer than 2³¹ particles).
        Sorted by row, each row's neighbours by the ``order`` key of :func:`find_pairs`.
    rji : (P, d) float
        :math:`\\mathbf{x}_j - \\mathbf{x}_i`.
    r, Vj, hij : (P,) float
        Distance, neighbour volume and pair smoothing length :math:`(h_i + h_j)/2`.
    h_row : (n_rows,) float
        Smoothing length of the row particles (scales the consistent moment system).
    """

    dim: int
    n_rows: int
    n_all: int
    row: np.ndarray
    col: np.ndarray
    rji: np.ndarray
    r: np.ndarray
    Vj: np.ndarray
    hij: np.ndarray
    h_row: np.ndarray
    _indptr: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def indptr(self) -> np.ndarray:
        """CSR row pointers (n_rows + 1,) int64, computed once."""
        if self._indptr is None or len(self._indptr) != self.n_rows + 1:
            self._indptr = np.concatenate(
                [[0], np.cumsum(np.bincount(self.row, minlength=self.n_rows))])
        return self._indptr

    def rowsum(self, values: np.ndarray) -> np.ndarray:
        """:math:`\\sum_j` of a per-pair quantity (P,) or (P, k) for each row."""
        if values.ndim == 1:
            return np.bincount(self.row, weights=values, minlength=self.n_rows)
        return np.stack(
            [np.bincount(self.row, weights=values[:, k], minlength=self.n_rows)
             for k in range(values.shape[1])],
            axis=1,
        )


def iter_pair_blocks(
    x_all: np.ndarray,
    v_all: np.ndarray,
    h_all: np.ndarray,
    n_rows: int,
    *,
    support: float = 2.0,
    order: np.ndarray | None = None,
    block: int = ROW_BLOCK,
):
    r"""Neighbour pairs of the first ``n_rows`` particles, one block of rows at a time.

    Yields ``(start, geom)``: the pairs of rows ``start .. start + geom.n_rows - 1`` as a
    :class:`PairGeometry` whose ``row`` is relative to ``start`` (``col`` indexes ``x_all``).
    A pair (i, j), j ≠ i, is kept when :math:`r_{ij} < \text{support} \cdot h_{ij}`,
    :math:`h_{ij} = (h_i + h_j)/2`; each row's neighbours are sorted by the ``order`` key (e.g.
    the global id), so sums over j run in the same order whatever the partition.
    Only one block's candidates exist at a time (with the tree of all points).
    """
    x_all = np.asarray(x_all, dtype=float)
    dim = x_all.shape[1]
    n_all = len(x_all)
    v_all = np.asarray(v_all, dtype=float)
    h_all = np.asarray(h_all, dtype=float)
    idx_t = np.int32 if n_all < 2**31 else np.int64
    if n_rows == 0:  # a rank without particles still yields one (empty) block
        yield 0, make_geometry(x_all, v_all, h_all, 0, 0, np.zeros(0, np.int64),
                               np.zeros(0, idx_t), rji=np.zeros((0, dim)))
        return
    rmax = support * float(h_all.max()) if len(h_all) else 0.0
    t_all = cKDTree(x_all)
    key_all = np.arange(n_all, dtype=np.int64) if order is None else np.asarray(order)
    block = max(1, int(block))
    for s in range(0, max(n_rows, 1), block):
        e = min(s + block, n_rows)
        if e <= s:
            break
        t_rows = t_all if (s, e) == (0, n_all) else cKDTree(x_all[s:e])
        rec = t_rows.sparse_distance_matrix(t_all, rmax, output_type="ndarray")
        i, j = rec["i"] + s, rec["j"]
        hij = 0.5 * (h_all[i] + h_all[j])
        keep = np.flatnonzero((i != j) & (rec["v"] < support * hij))
        ii = i[keep]
        key2 = key_all[j[keep]]
        perm = None
        if len(keep):
            k2 = key2.astype(np.int64, copy=False)
            lo, hi = int(k2.min()), int(k2.max())
            span = hi - lo + 1
            if (e - s) * span < 2**62:
                key = (ii - s) * span
                key += k2 - lo if lo else k2
                del k2
                perm = np.argsort(key, kind="stable")
                del key
        if perm is None:
            perm = np.lexsort((key2, ii))
        del key2
        sel = keep[perm]
        row = ii[perm] - s
        col = j[sel].astype(idx_t)
        r = rec["v"][sel]
        del rec, i, j, ii, perm, keep
        yield s, make_geometry(x_all, v_all, h_all, s, e, row, col, r=r, hij=hij[sel])


def make_geometry(x_all, v_all, h_all, start: int, stop: int, row, col, *, r=None, hij=None,
                  rji=None) -> "PairGeometry":
    """A :class:`PairGeometry` of rows ``start..stop-1`` from (row relative, col) arrays.

    The derived per-pair quantities (r_ji, r, V_j, h_ij) are recomputed from the particle
    arrays when not given, so a compact (col, r_ji) store is enough to rebuild a block.
    """
    dim = x_all.shape[1]
    row = np.asarray(row, dtype=np.int64)
    if rji is None:
        rji = np.empty((len(row), dim))
        for a in range(dim):
            xa = np.ascontiguousarray(x_all[:, a])
            rji[:, a] = xa[col] - xa[row + start]
    if r is None:
        r = np.sqrt(np.einsum("pa,pa->p", rji, rji))
    h_row = h_all[start:stop]
    if hij is None:
        hij = 0.5 * (h_row[row] + h_all[col])
    return PairGeometry(dim=dim, n_rows=stop - start, n_all=len(x_all), row=row, col=col,
                        rji=rji, r=r, Vj=v_all[col], hij=hij, h_row=h_row)


def find_pairs(
    x_all: np.ndarray,
    v_all: np.ndarray,
    h_all: np.ndarray,
    n_rows: int,
    *,
    support: float = 2.0,
    order: np.ndarray | None = None,
) -> PairGeometry:
    """Neighbour pairs of the first ``n_rows`` particles of ``x_all`` (cKDTree), all at once.

    See :func:`iter_pair_blocks`; this concatenates its blocks.
    """
    x_all = np.asarray(x_all, dtype=float)
    parts: dict[str, list] = {"row": [], "col": [], "r": [], "hij": [], "rji": []}
    for s, g in iter_pair_blocks(x_all, v_all, h_all, n_rows, support=support, order=order):
        parts["row"].append(g.row + s)
        parts["col"].append(g.col)
        parts["r"].append(g.r)
        parts["hij"].append(g.hij)
        parts["rji"].append(g.rji)
    dim = x_all.shape[1]
    idx_t = np.int32 if len(x_all) < 2**31 else np.int64

    def joined(name, dtype, shape=(0,)):
        chunks = parts.pop(name)
        return np.concatenate(chunks) if chunks else np.zeros(shape, dtype)

    row = joined("row", np.int64)
    col = joined("col", idx_t)
    return PairGeometry(
        dim=dim, n_rows=n_rows, n_all=len(x_all), row=row, col=col,
        rji=joined("rji", float, (0, dim)), r=joined("r", float),
        Vj=np.asarray(v_all, dtype=float)[col], hij=joined("hij", float),
        h_row=np.asarray(h_all, dtype=float)[:n_rows],
    )


# --------------------------------------------------------------------------------------------
# weights
# --------------------------------------------------------------------------------------------
@dataclass
class OperatorWeights:
    """Pair weights and correction moments of one linear operator (one component).

    ``L f_i = sum_j w_ij (f_j - f_i) - sum_m' corr[i, m'] * (grad~ f)_i^m'``.
    """

    w: np.ndarray  # (P,)
    corr: np.ndarray | None = None  # (n_rows, d) or None

    def csr(self, geom: PairGeometry, *, with_diagonal: bool = True) -> sp.csr_matrix:
        """The weights as an (n_rows, n_all) CSR matrix.

        With ``with_diagonal`` the diagonal holds :math:`-\\sum_j w_{ij}` so the matrix applies
        :math:`\\sum_j w_{ij}(f_j - f_i)`; otherwise it is the zero-diagonal pair-weight matrix
        of the seepage decomposition (DESIGN.md).
        """
        n, m = geom.n_rows, geom.n_all
        a = sp.csr_matrix((self.w, geom.col, geom.indptr), shape=(n, m))
        if with_diagonal:
            d = sp.csr_matrix(
                (-geom.rowsum(self.w), np.arange(n), np.arange(n + 1)), shape=(n, m)
            )
            a = (a + d).tocsr()
        return a


@dataclass
class NormalisationReport:
    """Particles whose normalisation could not be inverted, and what was done instead."""

    singular: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    moment_fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


#: pairs per chunk of the per-pair temporaries (kernel evaluations, L_i gathers)
CHUNK = 1 << 16


def _chunks(n: int, size: int = CHUNK):
    for s in range(0, n, size):
        yield slice(s, min(s + size, n))


def _grad_w(geom: PairGeometry, kernel: Kernel) -> np.ndarray:
    """:math:`\\nabla_i W_{ij}` per pair (in chunks: the kernel's temporaries stay small)."""
    out = np.empty((len(geom.r), geom.dim))
    for c in _chunks(len(geom.r)):
        out[c] = kernel.gradient(-geom.rji[c], geom.hij[c])
    return out


def _kernel_values(geom: PairGeometry, kernel: Kernel) -> np.ndarray:
    """:math:`W_{ij}` per pair, in chunks."""
    out = np.empty(len(geom.r))
    for c in _chunks(len(geom.r)):
        out[c] = kernel.value(geom.r[c], geom.hij[c])
    return out


def _rowsum_cols(geom: PairGeometry, w: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``geom.rowsum(w[:, None] * X)`` column by column (no (P, k) temporary)."""
    return np.stack([geom.rowsum(w * X[:, k]) for k in range(X.shape[1])], axis=1)


def _cond_ok(M: np.ndarray, cmax: float) -> np.ndarray:
    """``isfinite(cond(M)) & (cond(M) < cmax)`` for a stack of square matrices.

    ``np.linalg.cond`` (2-norm, an SVD per matrix) is the reference; closed forms decide the
    matrices that are clearly on one side and only those near ``cmax`` (or non-finite) get the
    SVD, so the decision is the same as the reference's.

    * d = 1: cond = 1 for a nonzero entry.
    * d = 2: :math:`\\sigma_1 = \\sqrt{E^2+H^2} + \\sqrt{F^2+G^2}` and
      :math:`\\kappa_2 = \\sigma_1^2/|\\det M|` (rounding error ~ eps·κ, far below the margin).
    * d = 3: :math:`\\kappa_F = \\|M\\|_F \\|\\operatorname{adj} M\\|_F / |\\det M|` bounds
      :math:`\\kappa_2 \\le \\kappa_F \\le 3\\kappa_2`.
    """
    n, d = M.shape[0], M.shape[-1]
    if n == 0:
        return np.zeros(0, dtype=bool)
    margin = 1e-6
    with np.errstate(all="ignore"):
        if d == 1:
            m = M[:, 0, 0]
            return np.isfinite(m) & (m != 0) & (1.0 < cmax)
        if d == 2:
            a, b, c, e = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
            s1 = np.hypot(0.5 * (a + e), 0.5 * (c - b)) + np.hypot(0.5 * (a - e), 0.5 * (c + b))
            det = np.abs(a * e - b * c)
            lo = hi = s1 * s1 / det
        elif d == 3:
            adj = np.empty_like(M)
            for i in range(3):
                for j in range(3):
                    r = [k for k in range(3) if k != j]
                    q = [k for k in range(3) if k != i]
                    adj[:, i, j] = (-1.0) ** (i + j) * (
                        M[:, r[0], q[0]] * M[:, r[1], q[1]] - M[:, r[0], q[1]] * M[:, r[1], q[0]])
            det = np.abs(np.einsum("pj,pj->p", M[:, 0, :], adj[:, :, 0]))
            fro = np.sqrt(np.einsum("pab,pab->p", M, M) * np.einsum("pab,pab->p", adj, adj))
            hi = fro / det  # >= cond_2
            lo = hi / 3.0  # <= cond_2
        else:
            cond = np.linalg.cond(M)
            return np.isfinite(cond) & (cond < cmax)
        ok = np.isfinite(hi) & (hi * (1.0 + margin) < cmax)
        sure_bad = np.isfinite(lo) & (lo * (1.0 - margin) >= cmax)
        unsure = np.flatnonzero(~ok & ~sure_bad)
        if unsure.size:
            cond = np.linalg.cond(M[unsure])
            ok[unsure] = np.isfinite(cond) & (cond < cmax)
    return ok


def normalisation_matrices(
    geom: PairGeometry, kernel: Kernel, report: NormalisationReport | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-particle normalisation :math:`\\mathbf{L}_i` of eq. (36) and the kernel gradients.

    .. math::
        \\mathbf{L}_i = \\Big[\\sum_j V_j \\nabla_i W_{ij} \\otimes \\mathbf{r}_{ji}\\Big]^{-1},
        \\qquad \\tilde\\nabla_i W_{ij} = \\mathbf{L}_i \\nabla_i W_{ij}

    so that :math:`\\tilde\\nabla f` is exact for every linear field.

    Notes
    -----
    Fallback: where the moment matrix has condition number above ``L_COND_MAX`` (too few or
    collinear neighbours, an isolated particle), :math:`\\mathbf{L}_i` is replaced by the
    isotropic :math:`(d/\\operatorname{tr} M_i)\\,\\mathbf{I}` when the trace is positive, or by
    :math:`\\mathbf{I}` otherwise; those particles are listed in ``report.singular`` and logged.
    """
    d = geom.dim
    gw = _grad_w(geom, kernel)
    M = np.empty((geom.n_rows, d, d))
    for a in range(d):
        vga = geom.Vj * gw[:, a]
        for b in range(d):
            M[:, a, b] = geom.rowsum(vga * geom.rji[:, b])
    del vga
    L = np.empty_like(M)
    ok = _cond_ok(M, L_COND_MAX)
    if ok.any():
        L[ok] = np.linalg.inv(M[ok])
    bad = np.flatnonzero(~ok)
    if bad.size:
        tr = np.trace(M[bad], axis1=1, axis2=2)
        scale = np.where(tr > 0, d / np.where(tr > 0, tr, 1.0), 1.0)
        L[bad] = scale[:, None, None] * np.eye(d)[None]
        log.warning(
            "normalisation matrix L (eq. 36) ill-conditioned at %d particle(s) (first: %s); "
            "using the isotropic fallback", bad.size, bad[:5].tolist(),
        )
    if report is not None:
        report.singular = bad
    return L, gw


def normalised_gradients(geom: PairGeometry, L: np.ndarray, gw: np.ndarray) -> np.ndarray:
    """:math:`\\tilde\\nabla_i W_{ij} = \\mathbf{L}_i \\nabla_i W_{ij}` per pair, (P, d).

    Computed in chunks, so the (P, d, d) gather of :math:`\\mathbf{L}_i` never exists whole.
    Pass the result as ``gt=`` to :func:`gradient_weights` and
    :func:`second_derivative_weights` to compute it once.
    """
    gt = np.empty_like(gw)
    for c in _chunks(len(gw)):
        gt[c] = np.einsum("pab,pb->pa", L[geom.row[c]], gw[c])
    return gt


def gradient_weights(
    geom: PairGeometry, L: np.ndarray, gw: np.ndarray, *, gt: np.ndarray | None = None
) -> list[OperatorWeights]:
    """Normalised gradient eq. (36): :math:`w^m_{ij} = V_j (\\mathbf{L}_i \\nabla_i W_{ij})^m`.

    ``gt``: :func:`normalised_gradients` of (L, gw) when already computed.
    """
    if gt is None:
        gt = normalised_gradients(geom, L, gw)
    return [OperatorWeights(geom.Vj * gt[:, m]) for m in range(geom.dim)]


def _F_hat(geom: PairGeometry, grad: np.ndarray) -> np.ndarray:
    """Scalar kernel-gradient part :math:`F_{ij} = \\mathbf{r}_{ji}\\cdot\\nabla W / r^2`."""
    return np.einsum("pa,pa->p", geom.rji, grad) / geom.r**2


def _D(geom: PairGeometry, m: int, n: int) -> np.ndarray:
    """:math:`\\mathcal{D}^{mn} = (d+2) r^m r^n / r^2 - \\delta^{mn}` (eq. 52, d-dimensional)."""
    e = geom.rji[:, m] * geom.rji[:, n] / geom.r**2
    return (geom.dim + 2.0) * e - (1.0 if m == n else 0.0)


def laplacian_weights(geom: PairGeometry, kernel: Kernel, scheme: str) -> OperatorWeights:
    """Pair weights of a Laplacian scheme.

    ``"brookshaw"``, eq. (37):
    :math:`\\nabla^2 f_i = 2 \\sum_j V_j (f_j - f_i) \\hat F_{ij}`.

    ``"bui-nguyen"``, eq. (38):
    :math:`\\nabla^2 f_i = \\frac{2}{K_i}\\big[\\sum_j V_j (f_j - f_i) \\hat F_{ij}
    - \\tilde\\nabla f_i \\cdot \\sum_j V_j \\mathbf{r}_{ji} \\hat F_{ij}\\big]`,
    :math:`K_i = \\frac{2}{d} \\sum_j V_j |\\mathbf{r}_{ji}|^2 \\hat F_{ij}` (the paper's
    :math:`\\tfrac12\\sum V (x^2+y^2) \\hat F` in 2D, which is 1 for a full isotropic support).
    """
    if scheme not in LAPLACIAN_SCHEMES:
        raise InputError(
            f"unknown Laplacian scheme {scheme!r}; valid schemes: {', '.join(LAPLACIAN_SCHEMES)}"
        )
    F = _F_hat(geom, _grad_w(geom, kernel))
    vf = geom.Vj * F
    if scheme == "brookshaw":
        return OperatorWeights(2.0 * vf)
    K = geom.rowsum(vf * geom.r**2) / geom.dim
    K = np.where(K > 0, K, 1.0)
    corr = geom.rowsum(vf[:, None] * geom.rji) * (2.0 / K)[:, None]
    return OperatorWeights(2.0 * vf / K[geom.row], corr)


def second_derivative_weights(
    geom: PairGeometry,
    kernel: Kernel,
    scheme: str,
    *,
    L: np.ndarray | None = None,
    gw: np.ndarray | None = None,
    report: NormalisationReport | None = None,
    components: Sequence[tuple[int, int]] | None = None,
    gt: np.ndarray | None = None,
) -> list[OperatorWeights]:
    """Pair weights of :math:`\\partial^2/\\partial x^m \\partial x^n` for each component.

    ``"espanol-revenga"``, eq. (39):
    :math:`\\sum_j V_j (f_j - f_i)\\, \\mathcal{D}^{mn} \\hat F_{ij}` (plain kernel gradient).

    ``"lian2021"``, eq. (52):

    .. math::
        \\frac{\\partial^2 f_i}{\\partial x^m \\partial x^n} =
        \\sum_j V_j (f_j - f_i) \\mathcal{D}^{mn} \\tilde F_{ij}
        - \\frac{\\partial f_i}{\\partial r^{m'}} \\sum_j V_j r^{m'}_{ji} \\mathcal{D}^{mn}
          \\tilde F_{ij}

    with :math:`\\tilde F_{ij} = \\mathbf{r}_{ji} \\cdot \\tilde\\nabla_i W_{ij}/|\\mathbf{r}_{ji}|^2`
    and the gradient from eq. (36).

    ``"consistent"``: with test functions
    :math:`\\psi_{ij} = V_j [\\tilde\\nabla_i W_{ij},\\ \\mathcal{D}^{mn}\\tilde F_{ij}]` and monomials
    :math:`P_{ij} = [r^a_{ji},\\ \\tfrac12 r^a r^b (a=b) \\text{ or } r^a r^b (a<b)]`, the Taylor
    series :math:`f_j - f_i = P_{ij}\\cdot u_i + O(r^3)` with
    :math:`u_i = [\\nabla f_i, \\partial^2 f_i]` gives the moment system
    :math:`A_i u_i = \\sum_j \\psi_{ij}(f_j - f_i)`, :math:`A_i = \\sum_j \\psi_{ij} P_{ij}^T`
    (the route of eq. 42). Its solution reproduces every quadratic field exactly. Where
    :math:`A_i` is ill-conditioned (fewer neighbours than unknowns, degenerate sets) the particle
    falls back to eq. (52); see ``report.moment_fallback``.

    Parameters
    ----------
    components : the (m, n) components to return, in this order (default: all of
        :func:`components`). The consistent scheme still solves the full moment system.
    L, gw : from :func:`normalisation_matrices` (computed here when not given); for
        ``"espanol-revenga"`` a given ``gw`` is used as the plain kernel gradient.
    gt : :func:`normalised_gradients` of (L, gw) when already computed.
    """
    if scheme not in SECOND_DERIVATIVE_SCHEMES:
        raise InputError(
            f"unknown second-derivative scheme {scheme!r}; valid schemes: "
            f"{', '.join(SECOND_DERIVATIVE_SCHEMES)}"
        )
    all_comps = _all_components(geom.dim)
    comps = all_comps if components is None else [tuple(c) for c in components]
    for c in comps:
        if c not in all_comps:
            raise InputError(f"unknown component {c!r}; valid: {all_comps}")
    if scheme == "conservative":
        raise InputError(
            "the 'conservative' weights need a global solve over all particles: build them "
            "with sphpetsc.sph.assembly.SPHOperators (or call operators.second_derivatives)")
    if scheme == "espanol-revenga":
        F = _F_hat(geom, _grad_w(geom, kernel) if gw is None else gw)
        return [OperatorWeights(geom.Vj * _D(geom, m, n) * F) for m, n in comps]
    if gt is None:
        if L is None or gw is None:
            L, gw = normalisation_matrices(geom, kernel, report)
        gt = normalised_gradients(geom, L, gw)
    r2 = geom.r**2
    Ft = np.einsum("pa,pa->p", geom.rji, gt) / r2
    # eq. (52) weights of the requested components (the consistent scheme falls back to them):
    # V_j D^mn F~ evaluated in place, in the operation order of _D
    lian = []
    for m, n in comps:
        wmn = geom.rji[:, m] * geom.rji[:, n]
        wmn /= r2
        wmn *= geom.dim + 2.0
        if m == n:
            wmn -= 1.0
        np.multiply(geom.Vj, wmn, out=wmn)
        wmn *= Ft
        lian.append(OperatorWeights(wmn, _rowsum_cols(geom, wmn, geom.rji)))
    del r2
    if scheme == "lian2021":
        return lian
    return _consistent(geom, gt, Ft, all_comps, [all_comps.index(c) for c in comps], lian,
                       report)


def _consistent(geom, gt, Ft, comps, want, lian, report):
    """Solve the per-particle moment system (see :func:`second_derivative_weights`).

    ``comps``: all components (the unknowns); ``want``: indices into ``comps`` of the
    components to return, with ``lian`` their eq. (52) weights (the fallback).
    """
    d = geom.dim
    K = d + len(comps)
    s = geom.h_row[geom.row]  # scale monomials by h_i for conditioning
    psi = np.empty((len(geom.r), K))
    psi[:, :d] = geom.Vj[:, None] * gt * s[:, None]
    P = np.empty((len(geom.r), K))
    P[:, :d] = geom.rji / s[:, None]
    for k, (m, n) in enumerate(comps):
        psi[:, d + k] = geom.Vj * _D(geom, m, n) * Ft * s**2
        fac = 0.5 if m == n else 1.0
        P[:, d + k] = fac * geom.rji[:, m] * geom.rji[:, n] / s**2
    A = np.empty((geom.n_rows, K, K))
    for a in range(K):
        A[:, a, :] = geom.rowsum(psi[:, a : a + 1] * P)
    del P, s
    ok = _cond_ok(A, MOMENT_COND_MAX)
    Ainv = np.zeros_like(A)
    if ok.any():
        Ainv[ok] = np.linalg.inv(A[ok])
    # rows of A^-1 psi per pair, in chunks (no (P, K, K) gather of A^-1); only the wanted ones
    cols = [d + k for k in want]
    omega = np.empty((len(geom.r), len(cols)))
    for c in _chunks(len(geom.r)):
        omega[c] = np.einsum("pab,pb->pa", Ainv[geom.row[c]], psi[c])[:, cols]
    del psi
    out = []
    okp = ok[geom.row]
    h2 = geom.h_row[geom.row] ** 2
    for q, k in enumerate(want):
        w = omega[:, q] / h2
        w = np.where(okp, w, lian[q].w)
        corr = np.where(ok[:, None], 0.0, lian[q].corr)
        out.append(OperatorWeights(w, corr if (~ok).any() else None))
    bad = np.flatnonzero(~ok)
    if bad.size:
        log.warning(
            "consistent moment system ill-conditioned at %d particle(s) (first: %s); "
            "using eq. (52) there", bad.size, bad[:5].tolist(),
        )
    if report is not None:
        report.moment_fallback = bad
    return out


# --------------------------------------------------------------------------------------------
# serial numpy-in / numpy-out convenience calls (public contract)
# --------------------------------------------------------------------------------------------
def _setup(points, volumes, h, kernel):
    x, v, hh = validate_particles(points, volumes, h)
    k = get_kernel(kernel, x.shape[1])
    geom = find_pairs(x, v, hh, len(x), support=k.support)
    return x, geom, k


def _field(f, n) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    if f.shape != (n,):
        raise InputError(f"field must have shape ({n},), got {f.shape}")
    if not np.isfinite(f).all():
        i = int(np.argmax(~np.isfinite(f)))
        raise InputError(f"field value at particle {i} is not finite ({f[i]})")
    return f


def _apply(geom: PairGeometry, ow: OperatorWeights, f, grad_csr: Sequence[sp.csr_matrix]):
    out = ow.csr(geom) @ f
    if ow.corr is not None:
        for m, G in enumerate(grad_csr):
            out -= ow.corr[:, m] * (G @ f)
    return out


def gradient(points, volumes, h, f, kernel: str = "cubic") -> np.ndarray:
    """Normalised SPH gradient, eq. (36), of ``f`` at every particle.

    Parameters
    ----------
    points : (N, d) array
    volumes : (N,) array or scalar
    h : scalar or (N,) array, smoothing length
    f : (N,) array
    kernel : ``"cubic"`` or ``"wendland"``

    Returns
    -------
    (N, d) array
    """
    x, geom, k = _setup(points, volumes, h, kernel)
    f = _field(f, len(x))
    L, gw = normalisation_matrices(geom, k)
    return np.stack([ow.csr(geom) @ f for ow in gradient_weights(geom, L, gw)], axis=1)


def laplacian(points, volumes, h, f, scheme: str = "bui-nguyen", kernel: str = "cubic"):
    """SPH Laplacian of ``f``, eq. (37) ``"brookshaw"`` or eq. (38) ``"bui-nguyen"``.

    Returns
    -------
    (N,) array
    """
    if scheme not in LAPLACIAN_SCHEMES:
        raise InputError(
            f"unknown Laplacian scheme {scheme!r}; valid schemes: {', '.join(LAPLACIAN_SCHEMES)}"
        )
    x, geom, k = _setup(points, volumes, h, kernel)
    f = _field(f, len(x))
    ow = laplacian_weights(geom, k, scheme)
    grads = []
    if ow.corr is not None:
        L, gw = normalisation_matrices(geom, k)
        grads = [g.csr(geom) for g in gradient_weights(geom, L, gw)]
    return _apply(geom, ow, f, grads)


def second_derivatives(points, volumes, h, f, scheme: str = "lian2021", kernel: str = "cubic"):
    """All second derivatives of ``f``: eq. (39), eq. (52) or the consistent variant.

    Returns
    -------
    (N, d(d+1)/2) array, columns ordered xx, yy[, zz], xy[, xz, yz].
    """
    if scheme not in SECOND_DERIVATIVE_SCHEMES:
        raise InputError(
            f"unknown second-derivative scheme {scheme!r}; valid schemes: "
            f"{', '.join(SECOND_DERIVATIVE_SCHEMES)}"
        )
    if scheme == "conservative":
        return _conservative_serial(points, volumes, h, f, kernel)
    x, geom, k = _setup(points, volumes, h, kernel)
    f = _field(f, len(x))
    L = gw = None
    grads = []
    if scheme != "espanol-revenga":
        L, gw = normalisation_matrices(geom, k)
        grads = [g.csr(geom) for g in gradient_weights(geom, L, gw)]
    ws = second_derivative_weights(geom, k, scheme, L=L, gw=gw)
    return np.stack([_apply(geom, ow, f, grads) for ow in ws], axis=1)


def _conservative_serial(points, volumes, h, f, kernel):
    """``second_derivatives(scheme="conservative")``: the Mats of
    :class:`~sphpetsc.sph.assembly.SPHOperators` on one rank (the weights need a global solve)."""
    from mpi4py import MPI

    from .assembly import SPHOperators
    from .particles import DistributedParticles

    x, v, hh = validate_particles(points, volumes, h)
    f = _field(f, len(x))
    p = DistributedParticles(MPI.COMM_SELF, x, v, hh, partition="none")
    try:
        o = SPHOperators(p, scheme="conservative", kernel=kernel, anisotropic=True)
        fv = p.global_vector(f[p.gid])
        out = np.empty((len(x), len(o.components)))
        t = o.new_vector()
        for q, c in enumerate(o.components):
            o.second_derivative(c, fv, t)
            out[p.gid, q] = t.getArray(readonly=True)
        o.destroy()
    finally:
        p.destroy()
    return out
