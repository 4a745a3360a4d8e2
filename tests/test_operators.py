"""Operator accuracy: the paper's Figs. 3-5, consistency, convergence order, reference sums."""

import numpy as np
import pytest

import reference
from particlesets import interior, jittered, lattice, lloyd_square
from sphpetsc.sph import operators as ops
from sphpetsc.errors import InputError


def quad_field(x):
    return x[:, 0] ** 2 + x[:, 1] ** 2


@pytest.fixture(scope="module")
def lloyd_set():
    return lloyd_square(1600, iterations=15, seed=3)


# ---- paper Figs. 3-5 on a uniform lattice ------------------------------------------------------
def test_lattice_eq52_and_eq38_exact_for_x2_plus_y2():
    x, V, h = lattice(40)
    x = x - 0.5
    m = interior(x + 0.5, 2 * h + 1 / 40)
    f = quad_field(x)
    d2 = ops.second_derivatives(x, V, h, f, scheme="lian2021")
    assert np.abs(d2[m, 0] + d2[m, 1] - 4.0).max() < 1e-10  # Fig. 4c
    assert np.abs(d2[m, 2]).max() < 1e-10  # Fig. 5c
    lap = ops.laplacian(x, V, h, f, scheme="bui-nguyen")
    assert np.abs(lap[m] - 4.0).max() < 1e-10  # Fig. 3c
    # eq. (37) and eq. (39) show the paper's "minor errors" on the lattice (Figs. 3a, 4a)
    for lap_std in (ops.laplacian(x, V, h, f, scheme="brookshaw"),
                    ops.second_derivatives(x, V, h, f, scheme="espanol-revenga")[:, :2].sum(1)):
        err = np.abs(lap_std[m] - 4.0).max() / 4.0
        assert 1e-3 < err < 0.05


# ---- disordered particles --------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["jittered", "lloyd"])
def test_eq52_far_better_than_eq39_on_disordered(kind, lloyd_set):
    x, V, h = jittered(40, 0.2, seed=1) if kind == "jittered" else lloyd_set
    m = interior(x, 2 * np.max(h) + 0.02)
    x = x - 0.5
    f = quad_field(x)
    er = ops.second_derivatives(x, V, h, f, scheme="espanol-revenga")
    li = ops.second_derivatives(x, V, h, f, scheme="lian2021")
    e_er = np.abs(er[m, 0] + er[m, 1] - 4).max()
    e_li = np.abs(li[m, 0] + li[m, 1] - 4).max()
    # jittered lattice with volumes dx^2 (inconsistent volumes): ~100x measured; Lloyd-relaxed
    # Voronoi sets (the paper's Fig. 4d, "four orders of magnitude"): 470x-1900x measured
    # over seeds
    assert e_li < e_er / (30.0 if kind == "jittered" else 200.0)
    if kind == "lloyd":
        assert e_li / 4.0 < 1e-3
        # mixed derivative within the paper's 2 % (Fig. 5d), relative to |f_xx| = 2
        assert np.abs(li[m, 2]).max() / 2.0 < 0.02


def test_consistent_exact_for_random_quadratics_on_random_particles():
    rng = np.random.default_rng(7)
    for trial in range(3):
        x = rng.uniform(-1, 1, (500, 2))
        V = np.full(len(x), 4.0 / len(x))
        h = 1.3 * np.sqrt(V.max()) * rng.uniform(1.0, 1.6, len(x))  # per-particle h
        c = rng.normal(size=6)
        f = c[0] + c[1] * x[:, 0] + c[2] * x[:, 1] + c[3] * x[:, 0] ** 2 + c[4] * x[:, 1] ** 2 \
            + c[5] * x[:, 0] * x[:, 1]
        d2 = ops.second_derivatives(x, V, h, f, scheme="consistent")
        exact = np.array([2 * c[3], 2 * c[4], c[5]])
        # every particle, boundary included: no kernel-truncation error for quadratics
        assert np.abs(d2 - exact).max() < 1e-8 * np.abs(c).max()


def test_consistent_exact_in_1d_and_gradient_exact_for_linear():
    rng = np.random.default_rng(2)
    x = np.sort(rng.uniform(0, 1, 200))[:, None]
    V = np.gradient(x[:, 0])
    f = 3 - 2 * x[:, 0] + 5 * x[:, 0] ** 2
    d2 = ops.second_derivatives(x, V, 0.02, f, scheme="consistent")
    assert d2.shape == (200, 1)
    assert np.abs(d2[:, 0] - 10).max() < 1e-7
    g = ops.gradient(rng.uniform(0, 1, (300, 2)), 1 / 300, 0.1,
                     np.zeros(300), kernel="wendland")
    assert np.abs(g).max() == 0.0


def test_gradient_exact_for_linear_on_disordered(lloyd_set):
    x, V, h = lloyd_set
    g = ops.gradient(x, V, h, 1.5 - 2.0 * x[:, 0] + 0.25 * x[:, 1])
    assert np.abs(g - [-2.0, 0.25]).max() < 1e-11


# ---- convergence order -----------------------------------------------------------------------
def smooth(x):
    return np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1])


def smooth_d2(x):
    s = smooth(x)
    return np.stack([-9 * s, -4 * s, -6 * np.cos(3 * x[:, 0]) * np.sin(2 * x[:, 1])], axis=1)


def _orders(make, scheme, ns, component):
    errs = []
    for n in ns:
        x, V, h = make(n)
        m = interior(x, 2 * np.max(h) + 1.0 / np.sqrt(len(x)))
        ex = smooth_d2(x)
        if scheme in ops.LAPLACIAN_SCHEMES:
            approx = ops.laplacian(x, V, h, smooth(x), scheme=scheme)
            e = np.abs(approx - ex[:, 0] - ex[:, 1])[m].max()
        else:
            d2 = ops.second_derivatives(x, V, h, smooth(x), scheme=scheme)
            if component == "laplacian":
                e = np.abs(d2[:, 0] + d2[:, 1] - ex[:, 0] - ex[:, 1])[m].max()
            else:
                e = np.abs(d2 - ex)[m].max()
        errs.append(e)
    errs = np.array(errs)
    return errs, np.log2(errs[:-1] / errs[1:])


# (set, scheme, measured quantity, lower bound on every log2 ratio, upper bound)
ORDER_CASES = [
    ("lattice", "bui-nguyen", "laplacian", 1.8, 2.2),
    ("lattice", "lian2021", "laplacian", 1.8, 2.2),
    ("lattice", "consistent", "all", 1.8, 2.2),
    # eq. (52)'s individual components are not consistent on a square lattice: the mixed
    # derivative of a non-symmetric field keeps an O(1) error (does not converge)
    ("lattice", "lian2021", "all", -0.5, 0.5),
    ("lattice", "brookshaw", "laplacian", -1.0, 0.5),
    ("jittered", "brookshaw", "laplacian", -2.0, -0.5),  # diverges like 1/h
    ("jittered", "consistent", "all", 0.4, 1.5),
]


@pytest.mark.parametrize("kind,scheme,what,lo,hi", ORDER_CASES)
def test_convergence_order(kind, scheme, what, lo, hi):
    make = lattice if kind == "lattice" else (lambda n: jittered(n, 0.2, seed=5))
    errs, orders = _orders(make, scheme, (20, 40, 80), what)
    assert np.all(orders > lo) and np.all(orders < hi), (errs, orders)


def test_convergence_order_on_lloyd_sets():
    errs, orders = _orders(lambda n: lloyd_square(n, 10, seed=11), "consistent",
                           (400, 1600, 6400), "all")
    # h halves per step: first-order consistency of the quadratic-exact operator
    assert np.all(orders > 0.6), (errs, orders)
    errs52, orders52 = _orders(lambda n: lloyd_square(n, 10, seed=11), "lian2021",
                               (400, 1600, 6400), "all")
    assert np.all(errs52 > errs)


# ---- against the slow pairwise reference -----------------------------------------------------
@pytest.fixture(scope="module")
def small_set():
    x, V, h = lloyd_square(150, 8, seed=4)
    rng = np.random.default_rng(0)
    hh = h * rng.uniform(0.9, 1.2, len(x))  # per-particle smoothing lengths
    return x, V, hh, smooth(x) + 0.3 * x[:, 0] ** 3


@pytest.mark.parametrize("kernel", ["cubic", "wendland"])
def test_against_pairwise_reference(small_set, kernel):
    x, V, h, f = small_set
    scale = np.abs(f).max() / np.min(h) ** 2
    np.testing.assert_allclose(
        ops.gradient(x, V, h, f, kernel=kernel), reference.gradient(x, V, h, f, kernel),
        atol=1e-11 * np.abs(f).max() / np.min(h))
    for s in ops.LAPLACIAN_SCHEMES:
        np.testing.assert_allclose(ops.laplacian(x, V, h, f, scheme=s, kernel=kernel),
                                   reference.laplacian(x, V, h, f, s, kernel), atol=1e-11 * scale)
    for s in ("espanol-revenga", "lian2021"):
        np.testing.assert_allclose(ops.second_derivatives(x, V, h, f, scheme=s, kernel=kernel),
                                   reference.second_derivatives(x, V, h, f, s, kernel),
                                   atol=1e-11 * scale)


def test_petsc_mats_and_seepage_form_against_reference(small_set):
    """The assembled Mats (1 rank) and div(k grad H) of eqs. (54)-(57) vs the pairwise sum."""
    from mpi4py import MPI

    from sphpetsc.sph.assembly import SPHOperators
    from sphpetsc.sph.particles import DistributedParticles

    x, V, h, f = small_set
    p = DistributedParticles(MPI.COMM_SELF, x, V, h)
    o = SPHOperators(p, scheme="lian2021", anisotropic=True)
    order = p.gid  # owned rows are in gid order
    out = o.new_vector()
    d2_ref = reference.second_derivatives(x, V, h, f, "lian2021")
    scale = np.abs(f).max() / np.min(h) ** 2
    fv = p.global_vector(f[order])
    for c, comp in enumerate(o.components):
        o.second_derivative(comp, fv, out)
        np.testing.assert_allclose(out.getArray(), d2_ref[order, c], atol=1e-11 * scale)
    rng = np.random.default_rng(1)
    kxx, kyy = np.exp(rng.normal(size=len(x))), np.exp(rng.normal(size=len(x)))
    kxy = 0.3 * np.sqrt(kxx * kyy) * rng.uniform(-1, 1, len(x))
    H = f + x[:, 1]
    k = {(0, 0): p.global_vector(kxx[order]), (1, 1): p.global_vector(kyy[order]),
         (0, 1): p.global_vector(kxy[order])}
    o.div_k_grad(k, p.global_vector(H[order]), out)
    ref = reference.seepage_rate(x, V, h, kxx, kyy, kxy, H)
    np.testing.assert_allclose(out.getArray(), ref[order], atol=1e-10 * np.abs(ref).max())


def test_isotropic_scene_builds_no_off_diagonal_operator(small_set):
    from mpi4py import MPI

    from sphpetsc.sph.assembly import SPHOperators
    from sphpetsc.sph.particles import DistributedParticles

    x, V, h, _ = small_set
    o = SPHOperators(DistributedParticles(MPI.COMM_SELF, x, V, h), scheme="lian2021")
    assert sorted(o.W) == [(0, 0), (1, 1)]


# ---- degenerate sets and bad input -----------------------------------------------------------
def test_isolated_and_collinear_particles_fall_back_without_nan(caplog):
    x = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0], [5.0, 5.0]])  # a line + loner
    f = x[:, 0] ** 2
    for s in ops.SECOND_DERIVATIVE_SCHEMES:
        d2 = ops.second_derivatives(x, 0.01, 0.1, f, scheme=s)
        assert np.isfinite(d2).all()
    assert np.isfinite(ops.gradient(x, 0.01, 0.1, f)).all()
    assert "ill-conditioned" in caplog.text


@pytest.mark.parametrize(
    "points,volumes,h,match",
    [
        ([[0, 0], [1, 0], [0, 0]], 1.0, 1.0, "particles 0 and 2 are duplicates"),
        ([[0, 0], [1, 0], [2, 0]], [1.0, 0.0, 1.0], 1.0, "particle 1: volume must be > 0"),
        ([[0, 0], [1, 0], [2, 0]], [1.0, 1.0, -3.0], 1.0, "particle 2: volume"),
        ([[0, 0], [1, 0], [2, 0]], 1.0, [1.0, 0.0, 1.0], "particle 1: smoothing length"),
        ([[0, 0], [np.nan, 0], [2, 0]], 1.0, 1.0, "particle 1: non-finite coordinate"),
    ],
)
def test_bad_particles_are_named(points, volumes, h, match):
    with pytest.raises(InputError, match=match):
        ops.laplacian(np.array(points, float), volumes, h, np.zeros(3))


def test_unknown_names_list_valid_ones():
    x, V, h = lattice(5)
    with pytest.raises(InputError, match="lian2021"):
        ops.second_derivatives(x, V, h, np.zeros(len(x)), scheme="lian")
    with pytest.raises(InputError, match="bui-nguyen"):
        ops.laplacian(x, V, h, np.zeros(len(x)), scheme="sph")
    with pytest.raises(InputError, match="wendland"):
        ops.gradient(x, V, h, np.zeros(len(x)), kernel="quintic")
    with pytest.raises(InputError, match="not finite"):
        ops.gradient(x, V, h, np.full(len(x), np.nan))


# ---- set-up internals (performance work must not change results) -------------------------------
def test_cond_test_matches_numpy_cond():
    rng = np.random.default_rng(5)
    for d, cmax in ((2, ops.L_COND_MAX), (3, ops.L_COND_MAX), (2, ops.MOMENT_COND_MAX)):
        M = rng.normal(size=(4000, d, d))
        # near-singular matrices with condition numbers spread around cmax
        U, _, Vt = np.linalg.svd(rng.normal(size=(4000, d, d)))
        s = np.ones((4000, d))
        s[:, -1] = 1.0 / (cmax * np.exp(rng.uniform(-0.5, 0.5, 4000)))
        s[:8, -1] = 1.0 / cmax  # on the threshold
        near = np.einsum("pab,pb,pbc->pac", U, s, Vt)
        M = np.concatenate([M, near, np.zeros((3, d, d)), np.ones((3, d, d))])
        with np.errstate(all="ignore"):
            cond = np.linalg.cond(M)
        expected = np.isfinite(cond) & (cond < cmax)
        assert np.array_equal(ops._cond_ok(M, cmax), expected)
        assert 0 < expected.sum() < len(M)


@pytest.mark.parametrize("scheme", ops.LOCAL_SECOND_DERIVATIVE_SCHEMES)
def test_component_subset_equals_full_set(small_set, scheme):
    from sphpetsc.sph.kernels import get_kernel

    x, V, h, _ = small_set
    xx, v, hh = ops.validate_particles(x, V, h)
    k = get_kernel("cubic", 2)
    geom = ops.find_pairs(xx, v, hh, len(xx), support=k.support)
    L, gw = ops.normalisation_matrices(geom, k)
    full = ops.second_derivative_weights(geom, k, scheme, L=L, gw=gw)
    gt = ops.normalised_gradients(geom, L, gw)
    sub = ops.second_derivative_weights(geom, k, scheme, gt=gt, gw=gw, components=[(1, 1), (0, 1)])
    for a, b in zip(sub, [full[1], full[2]]):
        assert np.array_equal(a.w, b.w)
        assert (a.corr is None and b.corr is None) or np.array_equal(a.corr, b.corr)
    g_full = ops.gradient_weights(geom, L, gw)
    g_gt = ops.gradient_weights(geom, L, gw, gt=gt)
    assert all(np.array_equal(a.w, b.w) for a, b in zip(g_full, g_gt))


def test_pair_geometry_kept_only_on_request(small_set):
    from mpi4py import MPI

    from sphpetsc.sph.assembly import SPHOperators
    from sphpetsc.sph.particles import DistributedParticles

    x, V, h, f = small_set
    p = DistributedParticles(MPI.COMM_SELF, x, V, h)
    lean = SPHOperators(p)
    kept = SPHOperators(p, keep_geometry=True)
    assert lean.geom is None
    assert isinstance(kept.geom, ops.PairGeometry) and len(kept.geom.r) == kept.n_pairs
    assert np.all(np.diff(kept.geom.row) >= 0)
    fv, a, b = p.global_vector(f), lean.new_vector(), kept.new_vector()
    k = {c: p.global_vector(1.0 + x[p.gid, 0] ** 2) for c in lean.components}
    lean.div_k_grad(k, fv, a)
    kept.div_k_grad(k, fv, b)
    assert np.array_equal(a.getArray(), b.getArray())
    lean.destroy()
    kept.destroy()
