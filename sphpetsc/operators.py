"""SPH gradient and second-derivative operators as sparse pair weights.

Everything here works on *pair geometry*: for each row particle *i* the list of neighbours *j*
with :math:`\\mathbf{r}_{ji} = \\mathbf{x}_j - \\mathbf{x}_i`, the neighbour volume :math:`V_j`
and the pair smoothing length :math:`h_{ij} = (h_i + h_j)/2`. The same code builds the
operators of one process (serial convenience calls below) and the rows a rank owns in a
distributed run (:mod:`sphpetsc.assembly`), so there is one code path for 1 and N ranks.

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
    gradient and all second derivatives at once; exact for every quadratic field.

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

from .errors import InputError
from .kernels import Kernel, get_kernel

__all__ = [
    "LAPLACIAN_SCHEMES",
    "SECOND_DERIVATIVE_SCHEMES",
    "PairGeometry",
    "OperatorWeights",
    "components",
    "validate_particles",
    "find_pairs",
    "normalisation_matrices",
    "gradient_weights",
    "laplacian_weights",
    "second_derivative_weights",
    "gradient",
    "laplacian",
    "second_derivatives",
]

log = logging.getLogger(__name__)

LAPLACIAN_SCHEMES = ("brookshaw", "bui-nguyen")
SECOND_DERIVATIVE_SCHEMES = ("espanol-revenga", "lian2021", "consistent")

#: condition number above which a particle's normalisation matrix L (eq. 36) is not inverted
L_COND_MAX = 1.0e8
#: condition number above which the consistent moment system falls back to eq. (52)
MOMENT_COND_MAX = 1.0e10


def components(dim: int) -> list[tuple[int, int]]:
    """Second-derivative components (m, n), ordered xx, yy[, zz], xy[, xz, yz]."""
    diag = [(m, m) for m in range(dim)]
    off = [(m, n) for m in range(dim) for n in range(m + 1, dim)]
    return diag + off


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
        Row particle *i* (0..n_rows-1) and neighbour *j* (index into the "all" set, whose
        first ``n_rows`` entries are the rows themselves). Sorted by row.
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

    @property
    def indptr(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(np.bincount(self.row, minlength=self.n_rows))])

    def rowsum(self, values: np.ndarray) -> np.ndarray:
        """:math:`\\sum_j` of a per-pair quantity (P,) or (P, k) for each row."""
        if values.ndim == 1:
            return np.bincount(self.row, weights=values, minlength=self.n_rows)
        return np.stack(
            [np.bincount(self.row, weights=values[:, k], minlength=self.n_rows)
             for k in range(values.shape[1])],
            axis=1,
        )


def find_pairs(
    x_all: np.ndarray,
    v_all: np.ndarray,
    h_all: np.ndarray,
    n_rows: int,
    *,
    support: float = 2.0,
    order: np.ndarray | None = None,
) -> PairGeometry:
    """Neighbour pairs of the first ``n_rows`` particles of ``x_all`` (cKDTree).

    A pair (i, j), j ≠ i, is kept when :math:`r_{ij} < \\text{support} \\cdot h_{ij}` with
    :math:`h_{ij} = (h_i + h_j)/2`.

    Parameters
    ----------
    order : (n_all,) int, optional
        A global key (e.g. the particle's global id) used to sort each row's neighbours, so
        sums over j run in the same order whatever the partition (bitwise-stable weights).
    """
    x_all = np.asarray(x_all, dtype=float)
    dim = x_all.shape[1]
    rmax = support * float(h_all.max()) if len(h_all) else 0.0
    t_rows = cKDTree(x_all[:n_rows])
    t_all = t_rows if n_rows == len(x_all) else cKDTree(x_all)
    rec = t_rows.sparse_distance_matrix(t_all, rmax, output_type="ndarray")
    i, j, r = rec["i"].astype(np.int64), rec["j"].astype(np.int64), rec["v"]
    hij = 0.5 * (h_all[i] + h_all[j])
    keep = (i != j) & (r < support * hij)
    i, j, r, hij = i[keep], j[keep], r[keep], hij[keep]
    key2 = j if order is None else np.asarray(order)[j]
    perm = np.lexsort((key2, i))
    i, j, r, hij = i[perm], j[perm], r[perm], hij[perm]
    return PairGeometry(
        dim=dim,
        n_rows=n_rows,
        n_all=len(x_all),
        row=i,
        col=j,
        rji=x_all[j] - x_all[i],
        r=r,
        Vj=np.asarray(v_all, dtype=float)[j],
        hij=hij,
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


def _grad_w(geom: PairGeometry, kernel: Kernel) -> np.ndarray:
    """:math:`\\nabla_i W_{ij}` per pair."""
    return kernel.gradient(-geom.rji, geom.hij)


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
    vg = geom.Vj[:, None] * gw
    M = np.empty((geom.n_rows, d, d))
    for a in range(d):
        for b in range(d):
            M[:, a, b] = geom.rowsum(vg[:, a] * geom.rji[:, b])
    L = np.empty_like(M)
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(M)
    ok = np.isfinite(cond) & (cond < L_COND_MAX)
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


def gradient_weights(geom: PairGeometry, L: np.ndarray, gw: np.ndarray) -> list[OperatorWeights]:
    """Normalised gradient eq. (36): :math:`w^m_{ij} = V_j (\\mathbf{L}_i \\nabla_i W_{ij})^m`."""
    gt = np.einsum("pab,pb->pa", L[geom.row], gw)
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
    """
    if scheme not in SECOND_DERIVATIVE_SCHEMES:
        raise InputError(
            f"unknown second-derivative scheme {scheme!r}; valid schemes: "
            f"{', '.join(SECOND_DERIVATIVE_SCHEMES)}"
        )
    comps = components(geom.dim)
    if scheme == "espanol-revenga":
        F = _F_hat(geom, _grad_w(geom, kernel))
        return [OperatorWeights(geom.Vj * _D(geom, m, n) * F) for m, n in comps]
    if L is None or gw is None:
        L, gw = normalisation_matrices(geom, kernel, report)
    gt = np.einsum("pab,pb->pa", L[geom.row], gw)
    Ft = np.einsum("pa,pa->p", geom.rji, gt) / geom.r**2
    lian = []
    for m, n in comps:
        wmn = geom.Vj * _D(geom, m, n) * Ft
        lian.append(OperatorWeights(wmn, geom.rowsum(wmn[:, None] * geom.rji)))
    if scheme == "lian2021":
        return lian
    return _consistent(geom, gt, Ft, comps, lian, report)


def _consistent(geom, gt, Ft, comps, lian, report):
    """Solve the per-particle moment system (see :func:`second_derivative_weights`)."""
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
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(A)
    ok = np.isfinite(cond) & (cond < MOMENT_COND_MAX)
    Ainv = np.zeros_like(A)
    if ok.any():
        Ainv[ok] = np.linalg.inv(A[ok])
    omega = np.einsum("pab,pb->pa", Ainv[geom.row], psi)  # rows of A^-1 psi per pair
    out = []
    okp = ok[geom.row]
    for k, (m, n) in enumerate(comps):
        w = omega[:, d + k] / geom.h_row[geom.row] ** 2
        w = np.where(okp, w, lian[k].w)
        corr = np.where(ok[:, None], 0.0, lian[k].corr)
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
    x, geom, k = _setup(points, volumes, h, kernel)
    f = _field(f, len(x))
    L = gw = None
    grads = []
    if scheme != "espanol-revenga":
        L, gw = normalisation_matrices(geom, k)
        grads = [g.csr(geom) for g in gradient_weights(geom, L, gw)]
    ws = second_derivative_weights(geom, k, scheme, L=L, gw=gw)
    return np.stack([_apply(geom, ow, f, grads) for ow in ws], axis=1)
