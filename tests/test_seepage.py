"""Seepage solver: 1D verification (shortened Example 1), effects, bad input, MPI equality."""

from pathlib import Path

import numpy as np
import pytest

from mpiutil import mpirun
from sphpetsc.analytic import example1_pressure_head
from sphpetsc.errors import InputError, SolverError
from sphpetsc.examples import example1_column
from sphpetsc.io import load
from sphpetsc.materials import Material
from sphpetsc.seepage import ExplicitSolver, Flux, PrescribedHead, Scene, SeepageFace, Spring

ROOT = Path(__file__).resolve().parents[1]


def run_column(tmp_path, name, *, q=0.1, dx=0.05, t_end=1.0, n_out=5, **solver):
    scene = example1_column(q=q, dx=dx, t_end=t_end, n_out=n_out, name=name)
    sim = ExplicitSolver(scene, **solver)
    summary = sim.run(tmp_path / name)
    return sim, summary, load(tmp_path / name)


def max_error(res, case):
    z = res.points[:, 0]
    m = z >= 0
    return [float(np.abs(res.field("h", t) - example1_pressure_head(z, t, case=case))[m].max())
            for t in res.times]


def test_infiltration_matches_srivastava_yeh_and_beats_eq39(tmp_path):
    _, s57, r57 = run_column(tmp_path, "lian", scheme="lian2021")
    _, s39, r39 = run_column(tmp_path, "er", scheme="espanol-revenga")
    e57, e39 = max_error(r57, "infiltration"), max_error(r39, "infiltration")
    # dx = 0.05 m, t = 1 day: measured 3.2e-3 m (eq. 57) and 1.1e-2 m (eq. 39)
    assert e57[-1] < 5e-3
    assert e39[-1] > 2 * e57[-1]
    assert s57["water_balance_error"] < 2e-3  # measured 7e-4
    assert "retention" in s57["active_effects"] and "flux:top" in s57["active_effects"]
    assert s57["time_unit"] == "day" and np.allclose(r57.times, [0.2, 0.4, 0.6, 0.8, 1.0])


def test_literal_eq72_surface_loses_water(tmp_path):
    """The paper's eq. (72) with the normalised gradient at the truncated surface is not
    conservative: the conservative surface band is what makes the column balance."""
    _, s, r = run_column(tmp_path, "literal", t_end=0.5, n_out=1, surface_weights="scheme")
    assert s["water_balance_error"] > 0.1  # measured 0.42


def test_evaporation_runs_to_the_dry_surface(tmp_path):
    _, s, r = run_column(tmp_path, "evap", q=-0.002, t_end=2.0, n_out=2)
    e = max_error(r, "evaporation")
    assert e[-1] < 0.03  # dx = 0.05 m, measured 1.7e-2 m at t = 2 days
    assert s["water_balance_error"] < 1e-3


def test_isotropic_scene_builds_no_off_diagonal_and_saturated_scene_no_retention(tmp_path):
    x = np.linspace(0, 1, 21)
    scene = Scene(points=x[:, None], volumes=0.05, h=0.065, boundaries={
        "left": x < 0.01, "right": x > 0.99}, initial=lambda p: np.zeros(len(p)),
        output_times=[0.01], gravity=False)
    scene.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=1))
    scene.add_condition("left", PrescribedHead(pressure_head=1.0))
    scene.add_condition("right", PrescribedHead(pressure_head=0.0))
    sim = ExplicitSolver(scene)
    assert list(sim.ops.W) == [(0, 0)]
    s = sim.run(None)
    assert "retention" not in s["active_effects"] and "gravity" not in s["active_effects"]
    h = sim.h_final
    assert np.all(h >= -1e-12) and np.all(h <= 1 + 1e-12)  # maximum principle


def test_adding_an_effect_changes_results_only_where_it_should(tmp_path):
    base = example1_column(q=0.1, dx=0.05, t_end=0.3, n_out=1)
    a = ExplicitSolver(base)
    a.run(None)
    more = example1_column(q=0.1, dx=0.05, t_end=0.3, n_out=1)
    more.boundaries["mid"] = np.abs(more.z - 1.5) < 0.01
    more.add_condition("mid", Spring(H_max=10.0))  # never active: heads stay below 10 m
    more.add_condition("top", SeepageFace())  # never active: infiltration keeps h < 0
    b = ExplicitSolver(more)
    b.run(None)
    assert "spring:mid" in b.effects and "seepage_face:top" in b.effects
    np.testing.assert_array_equal(a.h_final, b.h_final)
    low = example1_column(q=0.1, dx=0.05, t_end=0.3, n_out=1)
    low.boundaries["mid"] = np.abs(low.z - 1.5) < 0.01
    low.add_condition("mid", Spring(H_max=-0.1))  # active: H = 0 initially, capped at -0.1
    c = ExplicitSolver(low)
    c.run(None)
    i = np.flatnonzero(np.abs(c.p.x[:, 0] - 1.5) < 0.01)
    assert np.all(c.h_final[i] + c.p.x[i, 0] <= -0.1 + 1e-12)
    assert not np.array_equal(a.h_final, c.h_final)


def _scene(**kw):
    x = np.linspace(0, 1, 11)
    args = dict(points=x[:, None], volumes=0.1, h=0.13, boundaries={"top": x > 0.95},
                initial=lambda p: -p[:, 0], output_times=[0.1, 0.2])
    args.update(kw)
    sc = Scene(**args)
    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=1))
    return sc


@pytest.mark.parametrize("change,match", [
    (dict(output_times=[0.2, 0.1]), "increasing"),
    (dict(boundaries={"top": np.zeros(11, bool)}), "selects no particles"),
    (dict(region=np.r_[np.zeros(10), 1]), "region 1"),
    (dict(probes={"far": [7.0]}), "selects no particle"),
    (dict(initial=None), "initial"),
])
def test_bad_scene_is_refused_before_stepping(change, match):
    with pytest.raises(InputError, match=match):
        ExplicitSolver(_scene(**change))


def test_condition_on_unknown_boundary_is_refused():
    sc = _scene()
    sc.add_condition("bottom", Flux(q=1.0))
    with pytest.raises(InputError, match="unknown boundary 'bottom'.*top"):
        ExplicitSolver(sc)


def test_non_finite_head_stops_with_step_time_and_particle(tmp_path):
    scene = example1_column(q=0.1, dx=0.05, t_end=0.2, n_out=4)
    sim = ExplicitSolver(scene, cfl=50.0)  # far beyond eq. (66): blows up
    with pytest.raises(SolverError, match=r"non-finite pressure head at step \d+, t = .* "
                                          r"particle \d+"):
        sim.run(tmp_path / "blowup")


@pytest.mark.mpi
def test_infiltration_same_on_1_and_2_ranks(tmp_path):
    case = str(ROOT / "cases" / "infiltration_1d.py")
    args = ["-m", "sphpetsc", case, "--dx", "0.05", "--t-end", "0.2", "--n-out", "2"]
    mpirun(1, args + ["-o", str(tmp_path / "n1")])
    mpirun(2, args + ["-o", str(tmp_path / "n2")])
    r1, r2 = load(tmp_path / "n1"), load(tmp_path / "n2")
    np.testing.assert_allclose(r2.points, r1.points, rtol=0, atol=0)
    for t in r1.times:
        np.testing.assert_allclose(r2.field("h", t), r1.field("h", t), rtol=0, atol=1e-11)
    assert r2.summary["partition"]["ranks"] == 2
    assert r1.summary["steps"] == r2.summary["steps"]
