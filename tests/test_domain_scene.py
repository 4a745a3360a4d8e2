"""DomainScene: a scene described by geometry, generated on each rank for its own particles."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpiutil import MPI_ENV
from sphpetsc.errors import InputError
from sphpetsc.scene import (DomainScene, Lattice, PrescribedHead, Scene, SeepageFace, Voronoi,
                            above, below, on, region, where)
from sphpetsc.scene.geometry import Domain
from sphpetsc.scene.materials import Material
from sphpetsc.scene.selectors import ParticleView
from sphpetsc.scene.soils import from_name
from sphpetsc.sph.generators import add_boundary_layers, generate
from sphpetsc.time import ExplicitSolver

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tests" / "mpi_scripts" / "domain_scene.py"
SOIL = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.0625, g_a=3.383, g_n=1.3774,
                 g_l=1.25)
MAT = Material(soil=SOIL, k_sat=1.0, porosity=0.36, storage=2e-2, dim=2)


def test_selectors_combine():
    x = np.array([[0.0, 0.1], [0.0, 0.9], [1.0, 0.5], [0.5, 0.5]])
    tags = np.array([1, 1 | 4, 2, 0], np.int64)  # bits: left, right, top
    view = ParticleView(x=x, tags=tags, region=np.array([0, 0, 1, 1]),
                        boundary_names=("left", "right", "top"), region_names=("a", "b"))
    assert (on("left") & below(0.5)).mask(view).tolist() == [True, False, False, False]
    assert (on("left") & ~on("top")).mask(view).tolist() == [True, False, False, False]
    assert (on("right") | above(0.8)).mask(view).tolist() == [False, True, True, False]
    assert region("b").mask(view).tolist() == [False, False, True, True]
    assert where(lambda p: p[:, 0] > 0.7).mask(view).tolist() == [False, False, True, False]
    with pytest.raises(InputError, match="no boundary segment of that name"):
        on("bottom").mask(view)


def _muskat_like(particles, **kw):
    dom = Domain.rectangle(0.0, 0.0, 1.62, 3.22)
    right = on("right") & ~on("left")
    sc = DomainScene(domain=dom, particles=particles,
                     boundaries={"up": on("left"), "pool": right & below(0.48),
                                 "face": right & above(0.48),
                                 "crest": on("top") & ~on("left") & ~on("right")},
                     initial=lambda x: 3.22 - 2.74 * x[:, 0] / 1.62 - x[:, 1],
                     output_times=[0.005], **kw)
    sc.set_material("domain", MAT)
    sc.add_condition("up", PrescribedHead(H=3.22))
    sc.add_condition("pool", PrescribedHead(H=0.48))
    sc.add_condition("face", SeepageFace())
    sc.add_condition("crest", SeepageFace())
    return sc


def test_domain_scene_equals_the_same_particles_as_arrays():
    """The lattice generated per rank is the serial generator's lattice; the runs agree to
    round-off (the particles are numbered differently, so sums run in another order)."""
    dom_run = ExplicitSolver(_muskat_like(Lattice(spacing=0.18)))
    dom_run.run(None)
    pset = generate("lattice", Domain.rectangle(0.0, 0.0, 1.62, 3.22), spacing=0.18)
    z = pset.points[:, 1]
    tagged = {name: np.isin(np.arange(len(pset)), pset.tagged(name))
              for name in pset.boundary_names}
    right = tagged["right"] & ~tagged["left"]
    sc = Scene(points=pset.points, volumes=pset.volumes, h=pset.h,
               boundaries={"up": tagged["left"], "pool": right & (z <= 0.48),
                           "face": right & (z > 0.48),
                           "crest": tagged["top"] & ~tagged["left"] & ~tagged["right"]},
               initial=lambda x: 3.22 - 2.74 * x[:, 0] / 1.62 - x[:, 1], output_times=[0.005])
    sc.set_material(0, MAT)
    for b, c in _muskat_like(Lattice(spacing=0.18)).conditions:
        sc.add_condition(b, c)
    arr_run = ExplicitSolver(sc)
    arr_run.run(None)
    ia = np.lexsort(dom_run.p.x.T[::-1])
    ib = np.lexsort(arr_run.p.x.T[::-1])
    np.testing.assert_array_equal(dom_run.p.x[ia], arr_run.p.x[ib])
    np.testing.assert_allclose(dom_run.h_final[ia], arr_run.h_final[ib], rtol=0, atol=1e-11)


def test_overlapping_selections_are_refused_collectively():
    sc = _muskat_like(Lattice(spacing=0.18))
    sc.boundaries["crest"] = on("top")  # its corner particles are on "up" and "face" too
    with pytest.raises(InputError, match="share 1 particle"):
        ExplicitSolver(sc)


def test_precedence_in_a_domain_scene():
    sc = _muskat_like(Lattice(spacing=0.18), precedence=("up", "crest"))
    sc.boundaries["crest"] = on("top") & ~on("right")  # the upstream corner overlaps "up"
    s = ExplicitSolver(sc)
    names = s.pb.boundary_names
    up = (s.p.tag >> names.index("up")) & 1
    crest = (s.p.tag >> names.index("crest")) & 1
    assert not np.any(up & crest) and up.sum() > 0


def test_prescribed_and_mirror_layers():
    dom = Domain.rectangle(0.0, 0.0, 1.0, 1.0)
    sc = DomainScene(domain=dom, particles=Lattice(spacing=0.1),
                     boundaries={"top": on("top")}, layers={"bottom": "prescribed",
                                                             "left": "mirror"},
                     initial=lambda x: -x[:, 1], output_times=[0.01])
    sc.set_material("domain", MAT)
    sc.add_condition("bottom_layers", PrescribedHead(H=0.0))
    sc.add_condition("top", SeepageFace())
    s = ExplicitSolver(sc)
    pset = add_boundary_layers(generate("lattice", dom, spacing=0.1), dom, ["bottom", "left"])
    n_layers = len(pset.ghosts)
    assert s.p.n_global == len(pset) + n_layers
    assert int(s.pb.mirror.sum()) == int((pset.ghosts.tag == dom.boundary_names.index("left"))
                                         .sum())
    # every mirror particle copies the nearest soil particle (the serial generator's link)
    link_rows = s.pb.mirror_link_rows
    xs = s.p.x[s.pb.mirror]
    soil = s.p.x[~s.pb.mirror & ~s.pb.fixed]
    d_link = np.array([np.linalg.norm(s.p.x[np.flatnonzero(s.p.rows == r)[0]] - x)
                       for r, x in zip(link_rows, xs)])
    d_near = np.array([np.linalg.norm(soil - x, axis=1).min() for x in xs])
    np.testing.assert_allclose(d_link, d_near, atol=1e-12)
    s.run(None)


def _mpi(n, *args, timeout=180):
    env = dict(os.environ)
    env.update(MPI_ENV)
    cmd = [shutil.which("mpiexec"), "-n", str(n), sys.executable, "-m", "mpi4py", str(SCRIPT),
           *map(str, args)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    return p


@pytest.mark.mpi
def test_domain_scene_same_on_1_2_3_ranks(tmp_path):
    res = []
    for n in (1, 2, 3):
        out = tmp_path / f"r{n}.json"
        _mpi(n, "lattice", out)
        res.append(json.loads(out.read_text()))
    for r in res[1:]:
        np.testing.assert_array_equal(r["x"], res[0]["x"])
        np.testing.assert_allclose(r["h"], res[0]["h"], rtol=0, atol=1e-12)


@pytest.mark.mpi
def test_parallel_voronoi_is_the_same_set_on_any_number_of_ranks(tmp_path):
    res = []
    for n in (1, 2, 3):
        out = tmp_path / f"v{n}.json"
        _mpi(n, "voronoi", out)
        res.append(json.loads(out.read_text()))
    for r in res:
        assert sum(r["volumes"]) == pytest.approx(1.62 * 3.22, rel=1e-12)
        assert r["history"][-1] < 0.2 * r["history"][0]  # Lloyd converges
    for r in res[1:]:
        np.testing.assert_allclose(r["x"], res[0]["x"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r["volumes"], res[0]["volumes"], rtol=1e-10)


@pytest.mark.mpi
@pytest.mark.parametrize("kind", ["lloyd", "lloyd-density"])
def test_parallel_lloyd_is_the_serial_iteration(tmp_path, kind):
    """From the same start, the parallel Lloyd iteration (each rank relaxing its own generators
    with a halo) gives the serial generator's points and volumes on 2 and 3 ranks, uniform
    and with a multi-resolution density: every docs/particles.md quality figure is then the
    serial one. (Measured at 2e4 points: positions agree to 2e-14, volumes to 1e-12 of the
    mean.) Sets generated by `Voronoi` in a DomainScene differ from the serial generator's
    only in their random start, drawn tile by tile."""
    sys.path.insert(0, str(SCRIPT.parent))
    from domain_scene import lloyd_problem

    from sphpetsc.sph.generators.voronoi import lloyd

    dom, start, density = lloyd_problem(kind)
    pts, cells, hist = lloyd(start, dom, max_iter=12, tol=0.0, density=density)
    assert hist[-1] < 0.2 * hist[0]
    if density is not None:  # the set stays graded: fine band cells ~4x smaller
        lo, hi = pts[:, 1] < 0.9, pts[:, 1] > 1.1
        assert 3.0 < cells.areas[hi].mean() / cells.areas[lo].mean() < 5.0
    for n in (2, 3):
        out = tmp_path / f"{kind}{n}.json"
        _mpi(n, kind, out)
        r = json.loads(out.read_text())
        np.testing.assert_allclose(r["history"], hist, rtol=1e-10)
        np.testing.assert_allclose(r["x"], pts, rtol=0, atol=1e-11)
        np.testing.assert_allclose(r["volumes"], cells.areas, rtol=1e-9)
