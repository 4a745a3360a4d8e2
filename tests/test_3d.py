"""Three dimensions (issue 14): operators in 3D, scenes extruded from 2D and 1D, 1/2/3 ranks.

Unit (quadratic exactness), convergence order (lattices), regression against the 2D and 1D
runs the extruded scenes come from, MPI equality, refusals.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import sphpetsc.sph.operators as ops
from mpiutil import mpirun
from sphpetsc.errors import InputError
from sphpetsc.scene import Flux, PrescribedHead, Scene
from sphpetsc.scene.examples import example1_column
from sphpetsc.scene.extrude import extrude
from sphpetsc.scene.materials import Material
from sphpetsc.time import make_solver

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))


def lattice3(n, jitter=0.0, seed=0):
    """n³ cell centres of the unit cube (optionally jittered by ``jitter`` dx); V, h = 1.3 dx."""
    dx = 1.0 / n
    g = (np.arange(n) + 0.5) * dx
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    if jitter:
        x = x + np.random.default_rng(seed).uniform(-jitter, jitter, x.shape) * dx
    return x, np.full(len(x), dx ** 3), 1.3 * dx


def rotated_tensor():
    """k = diag(1, 0.3, 0.1) rotated about an axis in no coordinate plane: every one of the
    six components is non-zero."""
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    a = 0.7
    K_ = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(a) * K_ + (1 - np.cos(a)) * K_ @ K_
    return R @ np.diag([1.0, 0.3, 0.1]) @ R.T


# ---- unit: quadratic exactness --------------------------------------------------------------
def test_second_derivatives_of_a_quadratic_in_3d():
    """Components xx, yy, zz, xy, xz, yz. consistent: exact on every particle of a jittered
    set; conservative: exact where the support is full (measured 1.0e-13); eq. (52) is not
    (measured 0.30 off in the interior: the kernel's fourth moments)."""
    x, V, h = lattice3(10, 0.2, seed=3)
    q = 1 + x[:, 0] ** 2 + 2 * x[:, 1] * x[:, 2] + 0.5 * x[:, 2] ** 2 + x[:, 0] * x[:, 1] \
        - x[:, 0] * x[:, 2]
    exact = np.array([2.0, 0.0, 1.0, 1.0, -1.0, 2.0])
    inner = (x.min(1) > 2.2 * h) & (x.max(1) < 1 - 2.2 * h)  # a full support (2h)
    assert inner.sum() > 20
    d2 = ops.second_derivatives(x, V, h, q, scheme="consistent")
    assert d2.shape == (len(x), 6)
    assert np.abs(d2 - exact).max() < 1e-9
    d2 = ops.second_derivatives(x, V, h, q, scheme="conservative")
    assert np.abs(d2[inner] - exact).max() < 1e-9
    d2 = ops.second_derivatives(x, V, h, q, scheme="lian2021")
    assert np.abs(d2[inner] - exact).max() > 0.1


# ---- convergence order ------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", ["bui-nguyen", "lian2021"])
def test_laplacian_is_second_order_on_3d_lattices(scheme):
    """Measured at n = 8, 16, 32 (interior max error 5.9e-2, 1.5e-2, 3.9e-3): orders 1.94,
    1.98 for both (on a lattice eq. 52's Laplacian is eq. 38's)."""
    f = lambda x: np.sin(2 * x[:, 0]) * np.cos(x[:, 1]) * np.exp(0.5 * x[:, 2])  # noqa: E731
    errs = []
    for n in (8, 16, 32):
        x, V, h = lattice3(n)
        inner = (x.min(1) > 0.25) & (x.max(1) < 0.75)
        if scheme == "bui-nguyen":
            lap = ops.laplacian(x, V, h, f(x), scheme=scheme)
        else:
            lap = ops.second_derivatives(x, V, h, f(x), scheme=scheme)[:, :3].sum(1)
        errs.append(np.abs(lap - (-4 - 1 + 0.25) * f(x))[inner].max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), (errs, orders)


# ---- the seepage operator with a full 3x3 tensor --------------------------------------------
def box3(n, K, jitter=0.0):
    x, V, h = lattice3(n, jitter, seed=5)
    z = x[:, 2]
    sc = Scene(points=x, volumes=V, h=h, name="box3", boundaries={"bottom": z < 1.0 / n},
               initial=lambda p: -p[:, 2], output_times=[0.01])
    sc.set_material(0, Material(soil=None, k_sat=K, porosity=0.3, storage=1e-2, dim=3))
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    return sc


@pytest.mark.parametrize("scheme,exact", [("conservative", True), ("lian2021", False)])
def test_rotated_tensor_in_3d(scheme, exact):
    """div(K grad H) of the six quadratic heads with K rotated out of every coordinate plane,
    assembled as PETSc Mats (the set-up check of SeepageProblem): conservative exact on every
    full-support particle (measured: none off), eq. (52) off on most of them (and warns)."""
    from sphpetsc.problem import SeepageProblem

    pb = SeepageProblem(box3(10, rotated_tensor()), scheme=scheme)
    rep = pb.discretisation["anisotropic_consistency"]
    assert rep["particles_checked"] > 50
    if exact:
        assert rep["particles_off"] == 0 and rep["median_error"] < 1e-9, rep
        assert not pb.warnings
    else:
        assert rep["particles_off"] > rep["particles_checked"] // 2, rep
        assert any("misses div(K grad H)" in w for w in pb.warnings)


# ---- regression: extruded scenes against the runs they come from ----------------------------
def _exit_and_outflow(sim, s, dim, dx, length):
    from sphpetsc.analysis.postprocess import seepage_exit_height

    x, h = sim.p.x, sim.h_final
    if dim == 3:
        row = np.abs(x[:, 1] - 1.5 * dx) < 1e-9  # the middle row of three
        x, h = x[row][:, [0, 2]], h[row]
    return (seepage_exit_height(x, h, x_face=length, tol=0.75 * dx),
            s["water_balance"][-1]["seepage_out"])


def test_muskat_dam_extruded_in_y_matches_2d():
    """Example 2 (lattice 0.18 m, 2 days, Newton) and the same dam extruded to three rows with
    impervious front and back faces. Measured: exit 2.2154 / 2.2102 m (-0.24 %), seepage
    outflow per unit width 4.1744 / 4.1390 m² (-0.85 %); 3D balance 1.0e-13; the three rows
    agree to round-off (the heads do not depend on y)."""
    import muskat_dam as M

    dx = 0.18
    out = {}
    for dim in (2, 3):
        sc = M.muskat_scene(dx=dx, t_end=2.0, out_every=2.0)
        if dim == 3:
            sc = extrude(sc, spacing=dx, n=3)
        sim = make_solver(sc, integrator="implicit", method="newton")
        s = sim.run(None)
        assert s["status"] == "completed"
        assert s["water_balance_error"] < 1e-10
        out[dim] = _exit_and_outflow(sim, s, dim, dx, M.LENGTH)
        if dim == 3:
            x = sim.p.x
            real = (x[:, 1] > 0) & (x[:, 1] < 3 * dx)
            key = np.round(x[real][:, [0, 2]] / dx * 2).astype(int)
            hh = sim.h_final[real]
            for k in np.unique(key[:, 0] * 100000 + key[:, 1])[:50]:
                sel = key[:, 0] * 100000 + key[:, 1] == k
                assert np.ptp(hh[sel]) < 1e-9
    (e2, q2), (e3, q3) = out[2], out[3]
    assert abs(e3 - e2) < 0.01 * e2, (e2, e3)
    assert abs(q3 / (3 * dx) - q2) < 0.01 * q2, (q2, q3 / (3 * dx))


def _column(dx, dim):
    sc = example1_column(q=0.1, dx=dx, t_end=1.0, n_out=1)
    if dim == 3:
        sc = extrude(extrude(sc, spacing=dx, n=3), spacing=dx, n=3)
    sim = make_solver(sc, integrator="implicit", method="newton")
    s = sim.run(None)
    assert s["status"] == "completed" and s["water_balance_error"] < 1e-9
    x, h = sim.p.x, sim.h_final
    if dim == 3:
        axis = (np.abs(x[:, 0] - 1.5 * dx) < 1e-9) & (np.abs(x[:, 1] - 1.5 * dx) < 1e-9)
        x, h = x[axis], h[axis]
    z = x[:, -1]
    return z[np.argsort(z)], h[np.argsort(z)]


def test_3d_column_converges_to_the_1d_example1():
    """Example 1 (q = 0.1 m/day, 1 day, the paper's particle layout) as a 3 x 3 column of
    extruded particles with impervious side walls against the 1D run: the largest head
    difference on the axis was 5.4e-3, 2.9e-3, 1.5e-3 m at dx = 0.1, 0.05, 0.025 (first order:
    the two layouts' O(dx) boundary errors differ) and 0.80e-3 m at 0.0125 (19,764 particles, 89 s;
    docs/3d.md). Here dx = 0.2 and 0.1 (9.0e-3 and 5.4e-3 m), to keep make test short."""
    diffs = []
    for dx in (0.2, 0.1):
        z1, h1 = _column(dx, 1)
        z3, h3 = _column(dx, 3)
        np.testing.assert_allclose(z3, z1, atol=1e-12)
        diffs.append(np.abs(h3 - h1).max())
    assert diffs[1] < 6e-3 and diffs[0] / diffs[1] > 1.5, diffs


# ---- refusals ---------------------------------------------------------------------------------
def test_extrude_refuses_what_it_cannot_do():
    col = example1_column(q=0.1, dx=0.1, t_end=1.0, n_out=1)
    with pytest.raises(InputError, match="rows"):
        extrude(col, spacing=0.1, n=2)
    with pytest.raises(InputError, match="face area"):
        extrude(col, spacing=0.05, n=3)  # a flux through non-cubic cells
    with pytest.raises(InputError, match="mirror images"):
        extrude(example1_column(q=0.1, dx=0.1, t_end=1.0, n_out=1, boundary="reflected"),
                spacing=0.1, n=3)
    three = extrude(extrude(col, spacing=0.1, n=3), spacing=0.1, n=3)
    assert three.dim == 3 and {"left", "right", "front", "back"} <= set(three.boundaries)
    with pytest.raises(InputError, match="3D"):
        extrude(three, spacing=0.1, n=3)
    assert isinstance(Flux(q=0.1), Flux)


# ---- MPI equality -----------------------------------------------------------------------------
@pytest.mark.mpi
def test_3d_runs_and_checks_equal_on_1_2_3_ranks(tmp_path):
    """The extruded Muskat dam (Newton) and the rotated-tensor check on 1, 2 and 3 ranks: the
    same heads to 1e-12 and the same operator report (its median is a collective bisection)."""
    res = []
    for n in (1, 2, 3):
        out = tmp_path / f"r{n}.json"
        mpirun(n, [str(ROOT / "tests" / "mpi_scripts" / "three_d.py"), str(out)], timeout=300)
        res.append(json.loads(out.read_text()))
    for r in res[1:]:
        np.testing.assert_allclose(r["h"], res[0]["h"], rtol=0, atol=1e-12)
        assert r["steps"] == res[0]["steps"]
        assert r["report"]["particles_off"] == res[0]["report"]["particles_off"]
        assert r["report"]["median_error"] == pytest.approx(res[0]["report"]["median_error"],
                                                            rel=1e-9, abs=1e-12)


# ---- lattice boxes with images; the Tracy (2006) 3D exact transient ------------------------
def test_box_images_reflect_through_faces_edges_and_corners():
    """sphpetsc.scene.box: every image's midpoint with its soil particle lies on a face (an
    edge or a corner for the images beyond two or three faces), and with reflected heads of a
    linear H on all six faces a linear head is steady (the odd images continue it exactly,
    corners included): measured drift 0 to round-off."""
    from sphpetsc.scene.box import box

    faces = {f: "reflected" for f in ("top", "left", "right", "front", "back", "bottom")}
    H = lambda x: 1.0 + 0.5 * x[:, 0] - 0.3 * x[:, 1] + 0.2 * x[:, 2]  # noqa: E731
    sc = box((1.0, 0.8, 0.6), 0.1, faces=faces, name="linear_box", gravity=True,
             initial=lambda x: H(x) - x[:, 2], output_times=[0.05])
    img = np.flatnonzero(sc.mirror >= 0)
    assert len(img) == 16 * 14 * 12 - 10 * 8 * 6
    mid = 0.5 * (sc.points[img] + sc.points[sc.mirror[img]])
    on = [np.isclose(mid[:, a], 0.0) | np.isclose(mid[:, a], L)
          for a, L in enumerate((1.0, 0.8, 0.6))]
    beyond = [(sc.points[img, a] < 0) | (sc.points[img, a] > L)
              for a, L in enumerate((1.0, 0.8, 0.6))]
    for a in range(3):  # on the face of every axis it lies beyond, and inside along the others
        assert np.all(on[a] == beyond[a])
    s, drift = linear_head_drift(sc, faces, H)
    assert s["status"] == "completed" and drift < 1e-9, drift


def linear_head_drift(sc, faces, H):
    """Saturated soil, reflected heads of the linear H on ``faces``' layers, one implicit run
    from H: the run's summary and the largest drift of H from the linear field."""
    from sphpetsc.time import ImplicitSolver

    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=3))
    for f in faces:
        sc.add_condition(f"{f}_layers", PrescribedHead(H=lambda t, x: H(x)))
    sim = ImplicitSolver(sc, method="newton")
    s = sim.run(None)
    soil = ~sim.pb.mirror
    return s, np.abs(sim.h_final[soil] + sim.p.x[soil, 2] - H(sim.p.x[soil])).max()


def test_lloyd_box_cells_tile_the_box_and_relax():
    """sph.generators.lloyd_box: the clipped 3D Voronoi cells tile the box (volumes sum to its
    volume, every centroid inside its box), and Lloyd's iteration lowers the centroid offset
    (measured on 400 points: 0.24 -> 0.03 of the spacing in 10 iterations)."""
    from sphpetsc.sph.generators import box_cells, lloyd_box

    L = (1.0, 0.8, 0.6)
    x, v, hist = lloyd_box(400, L, iterations=10, seed=2)
    assert abs(v.sum() - np.prod(L)) < 1e-12 * np.prod(L)
    assert np.all(v > 0) and hist[-1] < 0.25 * hist[0], hist
    vols, cents = box_cells(x, L)
    np.testing.assert_allclose(vols, v, rtol=1e-12)
    assert np.all((cents > 0) & (cents < np.array(L)))
    with pytest.raises(InputError, match="inside the box"):
        box_cells(x + 1.0, L)


LLOYD_FACES = {f: "reflected" for f in ("top", "left", "right", "front", "back", "bottom")}


def lloyd_box_scene(**scene_kw):
    """A 1 x 0.8 x 0.6 box of 480 Lloyd particles with reflected images on every face, and the
    particles and volumes it was built from."""
    from sphpetsc.scene.box import box
    from sphpetsc.sph.generators import lloyd_box

    L = (1.0, 0.8, 0.6)
    x, v, _ = lloyd_box(480, L, iterations=8, seed=1)
    sp = float(np.prod(L) / len(x)) ** (1 / 3)
    sc = box(L, sp, faces=LLOYD_FACES, points=x, volumes=v, name="lloyd_box",
             output_times=[0.05], **scene_kw)
    return sc, L, sp, x, v


def test_box_of_lloyd_particles_images():
    """box(points=...) of a Lloyd set: each image reflects a particle across the faces it lies
    beyond (midpoints on them), with its volume, and belongs to one face's layers."""
    from sphpetsc.scene.box import box

    sc, L, sp, x, v = lloyd_box_scene(initial=lambda p: -p[:, 2])
    img = np.flatnonzero(sc.mirror >= 0)
    src = sc.mirror[img]
    mid = 0.5 * (sc.points[img] + sc.points[src])
    for a, La in enumerate(L):
        beyond = (sc.points[img, a] < 0) | (sc.points[img, a] > La)
        on = np.isclose(mid[:, a], 0.0) | np.isclose(mid[:, a], La)
        assert np.all(on == beyond)
    np.testing.assert_array_equal(sc.volumes[img], v[src])
    assert sum(sc.boundaries[f"{f}_layers"].sum() for f in LLOYD_FACES) == len(img)
    with pytest.raises(InputError, match="inside the box"):
        box(L, sp, faces=LLOYD_FACES, points=x + 1.0, volumes=v, initial=lambda p: -p[:, 2],
            output_times=[0.05])


@pytest.mark.xfail(strict=True, reason="known defect: on the disordered set one outer image "
                   "is kept as an eq. (72) free-surface particle (a soil neighbour's D_surf "
                   "0.974 is below the 0.995 'truncated' test of SPHOperators, its offset "
                   "0.026 is not one-sided); its plain-weight band breaks linear exactness: "
                   "drift 1.0e-3 m. Requiring the offset there too fixes this box but changed "
                   "7 other tests (flags and balances on lattice boxes and dams): "
                   "not resolved yet")
def test_box_of_lloyd_particles_keeps_a_linear_head():
    """With reflected heads of a linear H on all six faces a linear head stays steady on a
    Lloyd box (eq. 52 is exact for linear fields, the odd images continue them)."""
    H = lambda p: 1.0 + 0.5 * p[:, 0] - 0.3 * p[:, 1] + 0.2 * p[:, 2]  # noqa: E731
    sc, *_ = lloyd_box_scene(gravity=True, initial=lambda p: H(p) - p[:, 2])
    s, drift = linear_head_drift(sc, LLOYD_FACES, H)
    assert s["status"] == "completed" and drift < 1e-9, drift


def test_tracy_3d_converges_to_the_exact_solution():
    """cases/tracy_3d.py at t = 0.5 day against bench/tracy2006.head3d (checked there against
    the 3D equation): max error 10.42 % and 8.30 % of the head range at dx 1.905 and 1.524 m
    (order 1.02; docs/3d.md continues the ladder to 2.03 % at 0.508 m), balance 5e-12."""
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import tracy2006 as X
        import tracy_3d as T
    finally:
        sys.path.remove(str(ROOT / "bench"))
    errs = []
    for dx in (1.905, 1.524):
        sim = T.setup(dx=dx, t_end=0.5)
        s = sim.run(None)
        assert s["water_balance_error"] < 1e-10
        soil = ~sim.pb.mirror & ~sim.pb.fixed
        x = sim.p.x[soil]
        exact = X.head3d(x[:, 0], x[:, 1], x[:, 2], 0.5, b=T.SIDE)
        errs.append(np.abs(sim.h_final[soil] - exact).max() / -T.H_R)
    assert errs[1] < 0.09 and errs[1] < 0.85 * errs[0], errs


def free_box_problem(n):
    """The SeepageProblem of a free n^3 lattice unit cube (no images; a prescribed-head bottom
    row, saturated, k = 1): the eq. (68) measurements here and in bench/three_d.py."""
    from sphpetsc.problem import SeepageProblem
    from sphpetsc.scene.box import box

    sc = box((1.0, 1.0, 1.0), 1.0 / n, name="free_box", initial=lambda x: -x[:, 2],
             output_times=[0.01])
    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=3))
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    return SeepageProblem(sc)


def jittered_box_problem(n, jitter, seed=0):
    """The free n^3 box of :func:`free_box_problem` with every coordinate jittered by up to
    ``jitter`` dx (volumes dx^3 kept), and each particle's cell centre (row order of the
    problem): the disordered eq. (68) measurements here and in bench/three_d.py."""
    from sphpetsc.problem import SeepageProblem

    x, v, h = lattice3(n, jitter=jitter, seed=seed)
    x0, _, _ = lattice3(n)
    sc = Scene(points=x, volumes=v, h=h, boundaries={"bottom": x0[:, 2] < 1.0 / n},
               initial=lambda p: -p[:, 2], output_times=[0.01], name="jittered_box")
    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=3))
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    pb = SeepageProblem(sc)
    return pb, x0[pb.p.gid]  # a Scene's global id is the particle's index in its arrays


def test_free_surface_on_a_jittered_3d_box():
    """Eq. (68) with the support-offset rule on a free 10^3 box jittered by +-0.2 dx: the
    outer layer is flagged but for at most 1 % (measured: 487 of 488) and no deeper particle
    is, although D_surf alone falls to 0.86 inside (docs/3d.md)."""
    n = 10
    pb, cell = jittered_box_problem(n, 0.2)
    idx = np.round(cell * n - 0.5).astype(int)
    outer = (np.minimum(idx, n - 1 - idx) == 0).any(1)
    fs = np.asarray(pb.free_surface, bool)
    assert fs[outer].sum() >= 0.99 * outer.sum()
    assert not fs[~outer].any()
    assert pb.ops.dsurf[~outer].min() < 0.95  # the threshold alone would not do


def test_free_surface_of_eq68_in_3d_is_the_outer_layer():
    """Eq. (68) D_surf on a free 3D lattice (h = 1.3 dx, cubic kernel): measured 0.768 on the
    first row of a face, 0.589 on an edge, 0.451 at a corner, 0.990 on the second row (0.976 where that
    row meets a second face) and 0.997 inside (2D: 0.763, 0.580, 0.990, 1.000), so the 2D
    threshold 0.95 flags exactly the outer layer in 3D too, with a margin both ways."""
    n = 10
    pb = free_box_problem(n)
    idx = np.round(pb.p.x * n - 0.5).astype(int)
    outer = ((idx == 0) | (idx == n - 1)).any(axis=1)
    np.testing.assert_array_equal(np.asarray(pb.free_surface, bool), outer)
    d = pb.ops.dsurf
    assert d[outer].max() < 0.8 and d[~outer].min() > 0.97


def test_ponding_switch_in_3d_matches_1d():
    """Example 1 with q = 2 m/day (twice k_sat) for 0.5 day: the top ponds and the excess
    runs off. The 3 x 3 column extruded from the 1D one (dx 0.1) books the same rain per unit
    area and a runoff within 2 % of the 1D run's (measured 0.3800 against 0.3764 m), heads
    within 5e-3 m (measured 3.3e-3)."""
    out = {}
    for dim in (1, 3):
        sc = example1_column(q=2.0, dx=0.1, t_end=0.5, n_out=1)
        if dim == 3:
            sc = extrude(extrude(sc, spacing=0.1, n=3), spacing=0.1, n=3)
        sim = make_solver(sc, integrator="implicit", method="newton")
        s = sim.run(None)
        b = s["water_balance"][-1]
        area = 1.0 if dim == 1 else 0.3 * 0.3
        x, h = sim.p.x, sim.h_final
        if dim == 3:
            axis = (np.abs(x[:, 0] - 0.15) < 1e-9) & (np.abs(x[:, 1] - 0.15) < 1e-9)
            x, h = x[axis], h[axis]
        o = np.argsort(x[:, -1])
        out[dim] = (b["flux_in"] / area, b["runoff"] / area, h[o], s["water_balance_error"])
    (f1, r1, h1, _), (f3, r3, h3, e3) = out[1], out[3]
    assert abs(f3 - f1) < 1e-12 and r1 > 0.3
    assert abs(r3 - r1) < 0.02 * r1, (r1, r3)
    assert np.abs(h3 - h1).max() < 5e-3
    assert e3 < 1e-9


def test_streamed_gradient_in_3d_equals_the_gradient_mats():
    """-seepage_gradient_storage stream in 3D (three G Mats of four operator Mats freed): on a
    free 8^3 box the streamed eq. (36) gradients, W_H (G consumed in place) and q equal the
    kept-Mat path to round-off."""
    from petsc4py import PETSc

    kept = free_box_problem(8)
    opts = PETSc.Options()
    opts["seepage_gradient_storage"] = "stream"
    try:
        streamed = free_box_problem(8)
    finally:
        opts.delValue("seepage_gradient_storage")
    assert kept.ops.gradients_held and not streamed.ops.gradients_held
    x = kept.p.x
    f = [x[:, 0] * x[:, 1] + x[:, 2] ** 2, np.sin(3 * x[:, 0]) * x[:, 2]]
    for a, b in zip(kept.ops.gradients(f), streamed.ops.gradients(f)):
        assert a.shape == (kept.p.n_local, 3) and np.abs(a).max() > 0.5
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    corr = kept.correct.getArray(readonly=True)
    D = kept.ops.laplacian_head_operator(corr).copy()
    D.axpy(-1.0, streamed.ops.laplacian_head_operator(corr))
    assert D.norm(PETSc.NormType.INFINITY) < 1e-12 * kept.ops.laplacian_head_operator(
        corr).norm(PETSc.NormType.INFINITY)
    h = -x[:, 2] + 0.2 * x[:, 0] * x[:, 1]
    qk, qs = kept.discharge(kept.state(h)), streamed.discharge(streamed.state(h))
    np.testing.assert_allclose(qs, qk, rtol=0, atol=1e-12 * np.abs(qk).max())
