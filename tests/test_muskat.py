"""Muskat dam (Example 2): post-processing on synthetic fields, and a short run of the case.

The short run is the coarse lattice dx = 0.18 m (162 particles) to t = 2 days (about 17,500
explicit steps, ~15 s on one core). Measured (bench runs to 4 days): the exit elevation of
this set settles at 2.216 m (refined; the exact value is 2.032 m — the coarse set is 9 % high),
and is 2.212 m at 2 days; the tolerance below (0.02 m) covers the remaining drift.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sphpetsc import io
from sphpetsc.analysis.analytic import load_polubarinova_kochina_dam
from sphpetsc.analysis.postprocess import (
    discharge_through_section, dupuit_charny_discharge, phreatic_line, seepage_exit_height)

ROOT = Path(__file__).resolve().parents[1]


def load_case():
    path = ROOT / "cases" / "muskat_dam.py"
    spec = importlib.util.spec_from_file_location("muskat_dam_case", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def lattice(nx=27, nz=54, L=1.62, H=3.24):
    dx = L / nx
    x, z = np.meshgrid((np.arange(nx) + 0.5) * dx, (np.arange(nz) + 0.5) * H / nz, indexing="ij")
    return np.column_stack([x.ravel(), z.ravel()]), np.full(nx * nz, dx * H / nz)


def jittered_cloud(nx=27, nz=54, L=1.62, H=3.24, jitter=0.3, seed=3):
    """A disordered set: the lattice with each particle moved by up to ``jitter`` dx."""
    pts, V = lattice(nx, nz, L, H)
    rng = np.random.default_rng(seed)
    return pts + rng.uniform(-jitter, jitter, pts.shape) * L / nx, V


# ---- post-processing ---------------------------------------------------------------------------
@pytest.mark.parametrize("cloud", [lattice, jittered_cloud])
def test_phreatic_line_recovers_linear_line(cloud):
    pts, _ = cloud()
    z_line = lambda x: 3.22 - 1.7 * x  # noqa: E731
    h = z_line(pts[:, 0]) - pts[:, 1]
    xs = np.linspace(0.2, 1.4, 13)
    x, z = phreatic_line(pts, h, x=xs)
    assert np.allclose(x, xs)
    assert np.allclose(z, z_line(xs), atol=1e-9)  # the interpolant of a linear h is exact


def test_phreatic_line_nan_where_no_crossing():
    pts, _ = lattice()
    x, z = phreatic_line(pts, np.ones(len(pts)), nx=5)
    assert np.all(np.isnan(z))
    # highest crossing wins: a wet lens above a dry layer above the water table
    zz = pts[:, 1]
    h = np.where(zz < 1.0, 1.0 - zz, np.where(zz < 2.0, -0.1, 2.5 - zz))
    x, z = phreatic_line(pts, h, nx=5)
    assert np.allclose(z, 2.5, atol=1e-2)


def face_profile(z, h2=0.48, z_exit=2.0):
    """Synthetic face: tail water, clamped seepage face (h = 0), dry part h = -(z - z_exit)."""
    return np.where(z <= h2, h2 - z, np.where(z <= z_exit, 0.0, -(z - z_exit)))


def test_seepage_exit_height_on_synthetic_face():
    pts, V = lattice()
    h = face_profile(pts[:, 1])
    tol = 0.75 * np.sqrt(V[0])
    dz = 3.24 / 54
    refined = seepage_exit_height(pts, h, x_face=1.62, tol=tol)
    raw = seepage_exit_height(pts, h, x_face=1.62, tol=tol, refine=False)
    assert refined == pytest.approx(2.0, abs=1e-12)  # linear dry profile: extrapolation exact
    assert 2.0 - dz <= raw <= 2.0  # highest wet particle
    # all dry -> nan, all wet -> top particle
    assert np.isnan(seepage_exit_height(pts, -np.ones(len(pts)), x_face=1.62, tol=tol))
    top = pts[np.abs(pts[:, 0] - 1.62) <= tol, 1].max()
    assert seepage_exit_height(pts, np.zeros(len(pts)), x_face=1.62, tol=tol) == top
    with pytest.raises(ValueError, match="no particle"):
        seepage_exit_height(pts, h, x_face=5.0, tol=tol)


@pytest.mark.parametrize("cloud", [lattice, jittered_cloud])
def test_discharge_through_section(cloud):
    pts, V = cloud()
    H = pts[:, 1].max() + 0.5 * np.sqrt(V[0])  # top of the cloud's cells (lattice)
    q = np.column_stack([np.ones(len(pts)), np.zeros(len(pts))])
    Q = discharge_through_section(pts, q, V, x=0.81)
    q2 = np.column_stack([pts[:, 1], np.zeros(len(pts))])
    Q2 = discharge_through_section(pts, q2, V, x=0.81, width=0.4)
    if cloud is lattice:
        assert Q == pytest.approx(H, rel=1e-12)
        assert Q2 == pytest.approx(H**2 / 2, rel=1e-12)
    else:  # disordered set: the strip average carries the scatter of the particles
        assert Q == pytest.approx(3.24, rel=0.05)
        assert Q2 == pytest.approx(3.24**2 / 2, rel=0.05)


def test_dupuit_charny_matches_reference_csv():
    ref = load_polubarinova_kochina_dam()
    for L, H1, H2, QK in zip(ref["L"], ref["H1"], ref["H2"], ref["Q_over_K"]):
        assert dupuit_charny_discharge(1.0, H1, H2, L) == pytest.approx(QK, rel=1e-6)
    assert dupuit_charny_discharge(2.0, 3.22, 0.48, 1.62) == pytest.approx(2 * 3.129012, rel=1e-6)


# ---- the case ------------------------------------------------------------------------------------
def test_boundary_masks_disjoint_and_split_at_tail_water():
    case = load_case()
    for kind in ("lattice", "voronoi"):
        pset = case.muskat_particles(kind, dx=0.18)
        b = case.muskat_boundaries(pset, 0.48)
        total = sum(m.astype(int) for m in b.values())
        assert total.max() == 1, kind  # no particle on two conditions
        z = pset.points[:, 1]
        assert z[b["downstream_pool"]].max() <= 0.48 < z[b["downstream_seepage"]].min()
        assert all(m.any() for m in b.values())


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    case = load_case()
    outdir = tmp_path_factory.mktemp("muskat")
    solver = case.setup(dx=0.18, t_end=2.0, out_every=0.25)
    solver.run(outdir)
    return case, io.load(outdir), solver


def test_short_run_bounds(short_run):
    case, r, solver = short_run
    # the seepage-face particles, from the output's own coordinates (rows in gid order)
    x, z, w = r.points[:, 0], r.points[:, 1], 0.75 * 0.18
    seep = (((x > case.LENGTH - w) & (z > 0.48)) | (z > case.H1 - w)) & (
        r.static("prescribed") == 0)
    assert seep.sum() > 5
    for t in r.times:
        H = r.field("H", float(t))
        h = r.field("h", float(t))
        assert np.all(np.isfinite(h))
        # maximum principle: H2 <= H <= H1 (measured: exactly, to 5e-16)
        assert H.min() >= 0.48 - 1e-9 and H.max() <= 3.22 + 1e-9
        assert h[seep].max() <= 0.0  # eq. (71) after every step
    assert r.summary["water_balance_error"] < 1e-3  # measured 1.7e-5


def test_short_run_exit_height(short_run):
    case, r, _ = short_run
    h = r.field("h", float(r.times[-1]))
    tol = 0.75 * np.sqrt(r.volumes.mean())
    exit_z = seepage_exit_height(r.points, h, x_face=case.LENGTH, tol=tol)
    assert exit_z == pytest.approx(2.212, abs=0.02)  # steady value of this set: 2.216
    assert 0.0 < exit_z - 2.032 < 0.25  # the coarse set's error vs the exact 2.032 m
