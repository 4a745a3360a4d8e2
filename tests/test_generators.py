"""Particle generators, clipped Voronoi cells, boundary layers, I/O and quality figures."""

import numpy as np
import pytest
from shapely.geometry import Point, Polygon, box

from sphpetsc.errors import InputError
from sphpetsc.sph.generators import (
    GENERATORS,
    ParticleSet,
    UnknownGeneratorError,
    add_boundary_layers,
    clipped_voronoi,
    generate,
    lloyd_error,
    quality,
    smoothing_lengths,
)
from sphpetsc.scene.geometry import Domain, GeometryError

L_SHAPE = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
SMALL = {"lattice": {"spacing": 0.1}, "random": {"n": 200}, "voronoi": {"n": 200, "max_iter": 5},
         "multires": {"counts": {"domain": 200}, "max_iter": 5}}


@pytest.fixture(scope="module")
def square():
    return Domain.rectangle(0, 0, 1, 1)


@pytest.fixture(scope="module")
def l_shape():
    return Domain(L_SHAPE, boundaries={"notch": [(2, 1), (1, 1), (1, 2)],
                                       "bottom": [(0, 0), (2, 0)]})


@pytest.fixture(scope="module")
def bands():
    """A 4 x 3 rectangle in three horizontal bands (target cell areas 0.04, 0.02, 0.01)."""
    return Domain.rectangle(0, 0, 4, 3, regions={"low": box(0, 0, 4, 1), "mid": box(0, 1, 4, 2),
                                                 "top": box(0, 2, 4, 3)})


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------
def test_unknown_generator_lists_valid_names(square):
    with pytest.raises(UnknownGeneratorError, match="lattice, multires, random, voronoi"):
        generate("hexagonal", square)


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_every_generator_fills_the_domain(name, l_shape):
    pset = generate(name, l_shape, **SMALL[name])
    n = len(pset)
    assert n > 100
    assert np.all(l_shape.contains(pset.points))
    assert pset.volumes.shape == pset.h.shape == pset.region_ids.shape == (n,)
    assert np.all(pset.h > 0) and np.all(pset.region_ids == 0)
    assert pset.volumes.sum() == pytest.approx(l_shape.area, rel=0.05)
    assert len(pset.tagged("notch")) > 0 and len(pset.tagged("bottom")) > 0


# --------------------------------------------------------------------------------------------
# lattice
# --------------------------------------------------------------------------------------------
def test_square_and_hex_lattice(square):
    sq = generate("lattice", square, spacing=0.1)
    assert len(sq) == 100
    assert np.allclose(sq.volumes, 0.01) and np.allclose(sq.h, 0.13)
    assert np.allclose(np.sort(np.unique(sq.points[:, 0])), np.arange(10) * 0.1 + 0.05)
    assert len(sq.tagged("bottom")) == 10  # the first row only
    hx = generate("lattice", square, spacing=0.1, arrangement="hex")
    assert np.allclose(hx.volumes, 0.01 * np.sqrt(3) / 2)
    d, _ = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(hx.points).query(hx.points, 2)
    assert np.allclose(d[:, 1], 0.1)  # hexagonal: every nearest neighbour at dx


# --------------------------------------------------------------------------------------------
# clipped Voronoi cells
# --------------------------------------------------------------------------------------------
def _reference_cells(points, domain):
    """Slow, obviously-correct clipped cells: the domain cut by every bisector half-plane."""
    big = 10 * domain.diameter
    areas, centroids = [], []
    for i, p in enumerate(points):
        cell = domain.shape
        for j, q in enumerate(points):
            if i == j:
                continue
            m, nrm = 0.5 * (p + q), (q - p) / np.hypot(*(q - p))
            t = np.array([-nrm[1], nrm[0]])
            half = Polygon([m + big * t, m - big * t, m - big * t - big * nrm, m + big * t - big * nrm])
            cell = cell.intersection(half)
        areas.append(cell.area)
        centroids.append(cell.centroid.coords[0])
    return np.array(areas), np.array(centroids)


@pytest.mark.parametrize("shape", ["square", "l_shape", "holed"])
def test_clipped_cells_match_reference(shape, request):
    if shape == "holed":
        domain = Domain(Polygon([(0, 0), (3, 0), (3, 2), (0, 2)],
                                holes=[[(1, 0.5), (2, 0.5), (2, 1.5), (1, 1.5)]]))
    else:
        domain = request.getfixturevalue(shape)
    rng = np.random.default_rng(3)
    pts = rng.uniform(domain.bounds[:2], domain.bounds[2:], size=(400, 2))
    pts = pts[domain.contains(pts)][:60]
    cells = clipped_voronoi(pts, domain)
    ref_areas, ref_centroids = _reference_cells(pts, domain)
    assert np.allclose(cells.areas, ref_areas, rtol=1e-10, atol=1e-14)
    assert np.allclose(cells.centroids, ref_centroids, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("shape", ["square", "l_shape", "bands"])
def test_cell_areas_sum_to_domain_area(shape, request):
    domain = request.getfixturevalue(shape)
    pset = generate("voronoi", domain, n=3000, max_iter=2, seed=5)
    assert abs(pset.volumes.sum() - domain.area) <= 1e-10 * domain.area
    assert np.all(pset.volumes > 0)


def test_lloyd_error_eq61_definition():
    # equal cells: E_r is the rms generator-centre distance over the mean spacing sqrt(V/N)
    v = np.full(4, 0.25)
    x = np.zeros((4, 2))
    c = np.array([[0.1, 0.0], [0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    assert lloyd_error(v, x, c) == pytest.approx(np.sqrt(0.02 / 4) / 0.5)


@pytest.mark.parametrize("shape", ["square", "l_shape"])
def test_eq61_decreases_from_random_start(shape, request):
    pset = generate("voronoi", request.getfixturevalue(shape), n=1500, max_iter=15, tol=0.0)
    e = pset.convergence
    assert len(e) == 16 and pset.params["iterations"] == 15
    assert np.all(np.diff(e) < 0)
    assert e[-1] < 0.06 * e[0]


def test_lloyd_stops_at_tolerance(square):
    pset = generate("voronoi", square, n=300, max_iter=200, tol=0.05)
    assert pset.convergence[-1] <= 0.05 < pset.convergence[-2]
    assert pset.params["iterations"] == len(pset.convergence) - 1 < 200


def test_seed_reproducibility(l_shape):
    a = generate("voronoi", l_shape, n=400, seed=11, max_iter=3)
    b = generate("voronoi", l_shape, n=400, seed=11, max_iter=3)
    c = generate("voronoi", l_shape, n=400, seed=12, max_iter=3)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.volumes, b.volumes)
    assert not np.allclose(a.points, c.points)


# --------------------------------------------------------------------------------------------
# multi-resolution
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def graded(bands):
    return generate("multires", bands, counts={"low": 100, "mid": 200, "top": 400}, seed=2)


def test_multires_grades_volumes(graded, bands):
    assert len(graded) == 700
    assert abs(graded.volumes.sum() - bands.area) <= 1e-10 * bands.area
    mean = [graded.volumes[graded.region_ids == k].mean() for k in range(3)]
    assert mean[0] > 1.5 * mean[1] > 2.25 * mean[2]  # targets 0.04, 0.02, 0.01
    # free crossing: the final counts differ from the start counts
    assert graded.params["final_counts"] != graded.params["counts"]


def test_multires_neighbouring_volume_ratio(graded, bands):
    q = quality(graded, bands, operator=False)
    # measured 1.55 over Voronoi neighbours (2.01 over all pairs within 2h) for this set;
    # the paper's piecewise-constant density (transition 0) gives 2.16
    assert q.volume_ratio_voronoi_max <= 1.7
    assert q.volume_ratio_max <= 2.1
    paper_like = generate("multires", bands, counts={"low": 100, "mid": 200, "top": 400},
                          seed=2, transition=0.0)
    assert quality(paper_like, bands, operator=False).volume_ratio_voronoi_max > \
        q.volume_ratio_voronoi_max


def test_multires_smoothing_length_rules(graded):
    # paper: h = 1.3 sqrt(V_max) per sub-region
    for k in range(3):
        sel = graded.region_ids == k
        assert np.allclose(graded.h[sel], 1.3 * np.sqrt(graded.volumes[sel].max()))
    pairs = np.array([[0, 1], [1, 2]])
    h = smoothing_lengths(np.array([1.0, 4.0, 9.0, 16.0]), rule="neighbours",
                          neighbour_pairs=pairs)
    assert np.allclose(h, 1.3 * np.sqrt([4.0, 9.0, 9.0, 16.0]))
    with pytest.raises(InputError, match="global, region, neighbours"):
        smoothing_lengths(np.ones(3), rule="local")


def test_multires_spacing_function(bands):
    pset = generate("multires", bands, spacing=lambda x, y: 0.2 - 0.03 * y, max_iter=5)
    expected = np.mean(1.0 / (0.2 - 0.03 * np.linspace(0, 3, 10001)) ** 2) * bands.area
    assert len(pset) == pytest.approx(expected, rel=0.02)
    assert pset.volumes[pset.points[:, 1] < 0.5].mean() > 2 * pset.volumes[
        pset.points[:, 1] > 2.5].mean()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"counts": {"low": 10, "mid": 0, "top": 5}}, "count for region 'mid'"),
        ({"counts": {"low": 10, "mid": 5}}, "no point count for region"),
        ({"counts": {"low": 10, "mid": 5, "top": 5, "clay": 3}}, "unknown region 'clay'"),
        ({}, "exactly one of counts= or spacing="),
    ],
)
def test_multires_bad_input(bands, kwargs, match):
    with pytest.raises(InputError, match=match):
        generate("multires", bands, **kwargs)


@pytest.mark.parametrize("name, kwargs", [("voronoi", {"n": 0}), ("random", {"n": -3}),
                                           ("lattice", {"spacing": 0.0})])
def test_bad_counts(square, name, kwargs):
    with pytest.raises(InputError, match="positive"):
        generate(name, square, **kwargs)


# --------------------------------------------------------------------------------------------
# boundary layers
# --------------------------------------------------------------------------------------------
def test_layers_extend_the_lattice(square):
    pset = add_boundary_layers(generate("lattice", square, spacing=0.1), square, ["bottom"])
    g = pset.ghosts
    assert len(g) == 30 and set(g.layer.tolist()) == {1, 2, 3}
    for k in (1, 2, 3):
        sel = g.layer == k
        assert np.allclose(g.points[sel, 1], -(k - 0.5) * 0.1)
        assert np.allclose(np.sort(g.points[sel, 0]), np.arange(10) * 0.1 + 0.05)
    # linked to the real particle straight above in the first row
    assert np.allclose(pset.points[g.link, 0], g.points[:, 0])
    assert np.allclose(pset.points[g.link, 1], 0.05)
    assert np.all(g.tag == square.boundary_names.index("bottom"))


def test_layers_outside_at_offsets_non_convex(l_shape):
    pset = generate("voronoi", l_shape, n=800, max_iter=8)
    dx = 0.05
    out = add_boundary_layers(pset, l_shape, ["notch", "bottom"], spacing=dx)
    g = out.ghosts
    assert not np.any(l_shape.contains(g.points))
    for name in ("notch", "bottom"):
        sel = g.tag == l_shape.boundary_names.index(name)
        d_seg = l_shape.boundary(name).distance(g.points[sel])
        assert np.allclose(d_seg, (g.layer[sel] - 0.5) * dx, rtol=1e-9)
        assert np.allclose(l_shape.distance_to_boundary(g.points[sel]), d_seg)
    # each linked to its nearest real particle
    d_link = np.hypot(*(out.points[g.link] - g.points).T)
    d_all = np.min(np.hypot(*(out.points[None, :, :] - g.points[:, None, :]).transpose(2, 0, 1)),
                   axis=1)
    assert np.allclose(d_link, d_all)


def test_layers_bad_names(square):
    pset = generate("lattice", square, spacing=0.1)
    with pytest.raises(GeometryError, match="unknown boundary segment 'botom'.*bottom, right"):
        add_boundary_layers(pset, square, ["botom"])
    with pytest.raises(InputError, match="no boundary segment named"):
        add_boundary_layers(pset, square, [])


# --------------------------------------------------------------------------------------------
# I/O
# --------------------------------------------------------------------------------------------
def test_hdf5_round_trip(tmp_path, l_shape):
    pset = add_boundary_layers(generate("voronoi", l_shape, n=300, max_iter=3), l_shape,
                               ["bottom"])
    path = tmp_path / "set.h5"
    pset.save_hdf5(path)
    back = ParticleSet.load_hdf5(path)
    for name in ("points", "volumes", "h", "region_ids", "boundary_tags", "convergence",
                 "cell_vertices", "cell_offsets"):
        assert np.array_equal(getattr(back, name), getattr(pset, name)), name
    for name in ("points", "volumes", "h", "layer", "link", "tag"):
        assert np.array_equal(getattr(back.ghosts, name), getattr(pset.ghosts, name)), name
    assert back.region_names == pset.region_names
    assert back.boundary_names == pset.boundary_names
    assert back.params == pset.params and back.generator == "voronoi"


@pytest.mark.parametrize("suffix", [".vtu", ".xdmf"])
def test_meshio_export(tmp_path, square, suffix):
    import meshio

    pset = add_boundary_layers(generate("lattice", square, spacing=0.1), square, ["left"])
    path = tmp_path / f"set{suffix}"
    pset.write(path)
    mesh = meshio.read(path)
    assert len(mesh.points) == len(pset) + len(pset.ghosts)
    assert np.allclose(mesh.point_data["volume"][: len(pset)], pset.volumes)
    assert mesh.point_data["kind"].sum() == len(pset.ghosts)


def test_plot_png(tmp_path, l_shape):
    import matplotlib

    matplotlib.use("Agg")
    pset = add_boundary_layers(generate("voronoi", l_shape, n=200, max_iter=3), l_shape,
                               ["notch"])
    ax = pset.plot(color_by="volume", domain=l_shape)
    path = tmp_path / "p.png"
    ax.figure.savefig(path)
    assert path.stat().st_size > 1000


# --------------------------------------------------------------------------------------------
# quality figures: the sets feed the operator
# --------------------------------------------------------------------------------------------
def test_quality_lattice_feeds_operator(square):
    pset = generate("lattice", square, spacing=0.05)
    pset = add_boundary_layers(pset, square, ["bottom", "right", "top", "left"])
    q = quality(pset, square)
    assert q.n == 400 and q.nn_distance_min == pytest.approx(1.0)
    assert q.volume_ratio_max == pytest.approx(1.0)
    # real neighbours within 2h = 2.6 dx: 20 inside, 7 at a corner
    assert (q.neighbours_min, q.neighbours_max) == (7, 20)
    # eq. (52) reproduces the Laplacian of x^2 + y^2 on a regular lattice (Fig. 4c)
    assert q.n_interior > 100
    assert q.laplacian_error_interior < 1e-8
    # three ghost layers on every side (corners uncovered): measured 0.19 at the corners
    assert q.laplacian_error_all < 0.5


def test_quality_voronoi_feeds_operator(square):
    pset = generate("voronoi", square, n=1600, max_iter=15)
    q = quality(pset, square)
    assert q.n_interior > 500
    assert q.nn_distance_min > 0.5
    assert q.laplacian_error_interior < 0.01  # measured 1.4e-3 (seed 0)
    assert q.volume_ratio_voronoi_max < 1.6  # measured 1.48
    assert q.laplacian_error_all > q.laplacian_error_interior
    # the robust companions lie below the extremes they accompany
    assert 1.0 <= q.volume_ratio_p99 <= q.volume_ratio_max
    assert 0.0 < q.laplacian_rms_interior <= q.laplacian_error_interior
