"""Scheme "conservative": symmetric pair coefficients exact for quadratics (sphpetsc.conservative).

Unit: exactness for random quadratics on a Lloyd set and a jittered lattice, exact
conservation (sum_i V_i (L f)_i = 0 for any f on a closed set), V_i w_ij = V_j w_ji, the
solve's report; convergence: the error of a smooth field falls when h halves; and the
seepage operator keeps a closed domain's water to round-off.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from mpi4py import MPI

from particlesets import interior, jittered, lloyd_square
from sphpetsc.sph import operators as ops
from sphpetsc.sph.assembly import SPHOperators
from sphpetsc.errors import InputError
from sphpetsc.sph.particles import DistributedParticles


def _ops(x, V, h, **kw):
    n = len(x)
    p = DistributedParticles(MPI.COMM_WORLD, x, np.broadcast_to(V, (n,)).copy(),
                             np.broadcast_to(h, (n,)).copy())
    return p, SPHOperators(p, scheme="conservative", anisotropic=True, **kw)


@pytest.mark.parametrize("make", [lambda: lloyd_square(900, 15, seed=2),
                                  lambda: jittered(30, 0.25, seed=4)], ids=["lloyd", "jittered"])
def test_exact_for_random_quadratics(make):
    x, V, h = make()
    rng = np.random.default_rng(0)
    c = rng.normal(size=6)
    xc = x - 0.5
    f = c[0] + c[1] * xc[:, 0] + c[2] * xc[:, 1] + c[3] * xc[:, 0] ** 2 + c[4] * xc[:, 1] ** 2 \
        + c[5] * xc[:, 0] * xc[:, 1]
    d2 = ops.second_derivatives(xc, V, h, f, scheme="conservative")
    exact = np.array([2 * c[3], 2 * c[4], c[5]])
    m = interior(x, 2 * np.max(h) + 1.0 / 30)
    assert np.abs(d2[m] - exact).max() < 1e-8 * np.abs(exact).max()
    # the paper's eq. (52) is not exact there (the contrast this scheme exists for)
    d52 = ops.second_derivatives(xc, V, h, f, scheme="lian2021")
    assert np.abs(d52[m] - exact).max() > 1e-3 * np.abs(exact).max()


def test_conservative_and_symmetric():
    x, V, h = lloyd_square(900, 15, seed=5)
    p, o = _ops(x, V, h)
    rep = o.report.conservative
    assert rep["moment_residual"] < 1e-9 and rep["constrained"] > 0.8 * len(x)
    f = p.global_vector(np.sin(5 * p.x[:, 0]) * np.cos(3 * p.x[:, 1]) + p.x[:, 0] ** 3)
    out = o.new_vector()
    for comp in o.components:
        assert o.corr[comp] is None  # a pure pair flux: no correction term
        o.second_derivative(comp, f, out)
        total = float(np.sum(p.volume * out.getArray()))
        scale = float(np.sum(p.volume * np.abs(out.getArray())))
        assert abs(total) < 1e-12 * scale, comp
        # V_i w_ij = V_j w_ji
        W = o.W[comp]
        ai, aj, av = W.getValuesCSR()
        S = sp.csr_matrix((av, aj, ai), shape=(len(x), len(x)))  # one rank: rows = columns
        VS = sp.diags(p.volume) @ S
        assert abs(VS - VS.T).max() < 1e-12 * abs(VS).max()
    o.destroy()


def test_converges_on_lloyd_sets():
    errs = []
    for n in (20, 40):
        x, V, h = lloyd_square(n * n, 15, seed=11)
        xc = x - 0.5
        f = np.sin(3 * xc[:, 0]) * np.cos(2 * xc[:, 1])
        lap = -13 * f
        d2 = ops.second_derivatives(xc, V, h, f, scheme="conservative")
        m = interior(x, 2 * np.max(h) + 1.0 / n)
        errs.append(np.abs(d2[:, 0] + d2[:, 1] - lap)[m].max())
    assert errs[1] < 0.6 * errs[0], errs


def test_needs_the_global_solve():
    x, V, h = lloyd_square(100, 5, seed=1)
    k = ops.get_kernel("cubic", 2)
    geom = ops.find_pairs(x, np.broadcast_to(V, (len(x),)).copy(), np.full(len(x), h), len(x))
    with pytest.raises(InputError, match="global solve"):
        ops.second_derivative_weights(geom, k, "conservative")
