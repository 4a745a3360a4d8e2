r"""The off-diagonal part of the implicit Jacobian of an isotropic scene, in place in one Mat.

With the constant :math:`W_H` of the residual (see
:meth:`sphpetsc.sph.assembly.SPHOperators.laplacian_head_operator`),
:math:`\mathrm{div} = k\circ(W_H H) + \tfrac12 W(kH) - \tfrac12 H\circ(Wk)` (eq. 57) and

.. math::
    \partial\,\mathrm{div}/\partial H = \mathrm{diag}(k) W_H
        + \tfrac12 W \mathrm{diag}(k) - \tfrac12\mathrm{diag}(Wk), \\
    \partial\,\mathrm{div}/\partial k = \mathrm{diag}(W_H H)
        + \tfrac12 W\mathrm{diag}(H) - \tfrac12 \mathrm{diag}(H) W,

the second times :math:`k' = dk/dh` (Newton). Without the diagonals (which the caller adds),
minus the sum is

.. math::
    P = -\mathrm{diag}(k) W_H - \tfrac12 W \mathrm{diag}(k + H k')
        + \tfrac12 \mathrm{diag}(H) W \mathrm{diag}(k'),

three terms with three different pairs of diagonal scalings. Each as a scaled copy of W needs
a work Mat (a fresh ``MatDuplicate`` at every Jacobian: measured at 10^6 particles on 2 ranks,
39 ms of a 131 ms Jacobian, mostly page faults on its new memory) and 8 passes over the values.
:func:`isotropic_offdiagonal` builds P in P alone, in 6 passes, from
:math:`W \to \mathrm{diag}(l_1) W \mathrm{diag}(k') \to {} + W_H \to \mathrm{diag}(-k)\,\cdot\,
\mathrm{diag}(1/a) \to {} - \tfrac12 W \to \cdot\,\mathrm{diag}(a)` with
:math:`a = k + H_s k'` and :math:`l_1 = -H_s / (2k)`. The off-diagonal entries
:math:`-\tfrac12 W_{ij}\,[k_j + (H_j - H_i) k'_j]` of the last two terms depend only on head
differences, so H is shifted by a constant to :math:`H_s > 0` (then :math:`a \ge k \ge 0`, and
the shift also removes the cancellation of large elevations); k and a are floored at
:data:`TINY` (the row scalings of :math:`-\mathrm{diag}(k) W_H` and of the third term use the
same floored k, so that they cancel on every row, dry or not: the change of the first term,
:math:`10^{-250}\,W_H`, is far below round-off).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

__all__ = ["isotropic_offdiagonal", "TINY"]

#: Floor of k and of a = k + H_s k' in the divisions of :func:`isotropic_offdiagonal`.
TINY = 1e-250

_SAME = PETSc.Mat.Structure.SAME_NONZERO_PATTERN


def isotropic_offdiagonal(P: PETSc.Mat, W: PETSc.Mat, WH: PETSc.Mat, k: np.ndarray,
                          dk: np.ndarray | None, H: np.ndarray, left: PETSc.Vec,
                          right: PETSc.Vec, comm) -> None:
    """Overwrite P (the pattern of W and W_H) with the P of the module docstring.

    ``dk`` None: the Picard matrix :math:`-\\mathrm{diag}(k)W_H - \\tfrac12 W\\mathrm{diag}(k)`.
    ``left``, ``right``: work Vecs of the row layout. Collective (the shift of H is a global
    minimum and maximum; every rank calls this at every Jacobian).
    """
    kf = np.maximum(k, TINY)  # both row scalings use it: diag(k) diag(1/k) is 1 on every row
    if dk is None:  # -diag(k) W_H - W diag(k) / 2
        WH.copy(P, structure=_SAME)
        _scale_add_scale(P, W, kf, kf, left, right)
        return
    ext = np.array([np.min(H, initial=np.inf), -np.max(H, initial=-np.inf)])
    comm.Allreduce(MPI.IN_PLACE, ext, op=MPI.MIN)  # one reduction: min H, -max H
    lo, hi = float(ext[0]), -float(ext[1])
    Hs = H - (lo - max(hi - lo, 1.0))  # in [span, 2 span], span >= 1 (length unit)
    a = Hs * dk
    a += k
    np.maximum(a, TINY, out=a)
    W.copy(P, structure=_SAME)
    np.divide(Hs, kf, out=left.getArray())
    left.getArray()[:] *= -0.5
    right.getArray()[:] = dk
    P.diagonalScale(left, right)  # diag(-H_s / 2k) W diag(k')
    P.axpy(1.0, WH, structure=_SAME)
    _scale_add_scale(P, W, kf, a, left, right)


def _scale_add_scale(P, W, kf, a, left, right) -> None:
    """P <- (diag(-k_f) P diag(1/a) - W/2) diag(a)."""
    np.negative(kf, out=left.getArray())
    np.divide(1.0, a, out=right.getArray())
    P.diagonalScale(left, right)
    P.axpy(-0.5, W, structure=_SAME)
    right.getArray()[:] = a
    P.diagonalScale(None, right)
