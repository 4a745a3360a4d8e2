"""The flux terms: div(k grad H) of eq. (57) (eq. 72 on free-surface particles)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from petsc4py import PETSc

from ..errors import InputError
from .state import State

if TYPE_CHECKING:
    from .problem import SeepageProblem

__all__ = ["FluxTerm", "HarmonicFluxTerm"]


class FluxTerm:
    """∇·(k∇H) of eq. (57) with arithmetic-mean k (isotropic or anisotropic), eq. (72) on
    free-surface particles. The anisotropic form uses one Mat per built component."""

    def __init__(self, problem: "SeepageProblem"):
        self.pb = problem
        self.name = "anisotropic_flux" if problem.anisotropic else "isotropic_flux"
        p = problem.p
        if problem.ops.laplacian_only:  # k is written straight into the operator's block
            self.kvec = {problem.ops.components[0]: problem.ops.isotropic_k_vector()}
        else:
            self.kvec = {c: p.global_vector() for c in problem.ops.components}

    def k_components(self, kr: np.ndarray) -> dict:
        for c, kv in self.kvec.items():
            kv.getArray()[:] = kr * self.pb.ksat[:, c[0], c[1]]
        return self.kvec

    def apply(self, st: State, Hvec: PETSc.Vec, out: PETSc.Vec):
        pb = self.pb
        if pb.ops.laplacian_only:  # isotropic: W_H H + W [kH, k] (see SPHOperators)
            kv = self.k_components(st.kr)[pb.ops.components[0]]
            pb.ops.div_k_grad_isotropic(kv, Hvec, out, pb.correct.getArray(readonly=True))
            return
        pb.ops.div_k_grad(self.k_components(st.kr), Hvec, out, correct=pb.correct)


class HarmonicFluxTerm(FluxTerm):
    """Eq. (57) with the harmonic mean :math:`2k_ik_j/(k_i+k_j)` (pairwise; Section 3.3 notes
    it misbehaves for unsaturated flow — kept for comparison)."""

    def __init__(self, problem):
        super().__init__(problem)
        self.name = "harmonic_mean"
        ops_ = problem.ops
        if ops_.geom is None:
            raise InputError("harmonic averaging needs the pair geometry (keep_geometry=True)")

    def apply(self, st, Hvec, out):
        pb = self.pb
        p = pb.p
        g = pb.ops.geom
        H = Hvec.getArray(readonly=True)
        H_all = np.concatenate([H, p.ghost_values(H)])
        res = np.zeros(p.n_local)
        for c in pb.ops.components:
            kc = st.kr * pb.ksat[:, c[0], c[1]]
            k_all = np.concatenate([kc, p.ghost_values(kc)])
            ki, kj = k_all[g.row], k_all[g.col]
            with np.errstate(invalid="ignore", divide="ignore"):
                kbar = np.where(ki + kj > 0, 2 * ki * kj / (ki + kj), 0.0)
            W = pb.ops.W[c]
            indptr, indices, data = W.getValuesCSR()
            # W's local CSR rows follow the pair order of g (same pattern, sorted columns):
            # rebuild the per-pair weight by matching (row, global column)
            wmap = _csr_pair_values(indptr, indices, data, g, p.row_all)
            fac = 1.0 if c[0] == c[1] else 2.0
            res += fac * np.bincount(g.row, weights=wmap * kbar * (H_all[g.col] - H_all[g.row]),
                                     minlength=p.n_local)
            if pb.ops.corr[c] is not None:
                grad = [pb.gradient(Hvec, m) for m in range(p.dim)]
                b = sum(pb.ops.corr[c][m].getArray(readonly=True) * grad[m]
                        for m in range(p.dim))
                res -= fac * kc * b * pb.correct.getArray(readonly=True)
        out.getArray()[:] = res


def _csr_pair_values(indptr, indices, data, g, row_all):
    """Values of a local CSR (global columns) at the pairs (g.row, row_all[g.col])."""
    n = len(indptr) - 1
    rows = np.repeat(np.arange(n), np.diff(indptr))
    base = int(row_all.max(initial=0)) + 1  # a rank may own no particles
    key_csr = rows.astype(np.int64) * base + indices
    key_pair = g.row.astype(np.int64) * base + row_all[g.col]
    order = np.argsort(key_csr)
    pos = np.searchsorted(key_csr[order], key_pair)
    return data[order][pos]

