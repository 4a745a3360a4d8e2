"""Seepage solver: 1D verification (shortened Example 1), effects, bad input, MPI equality."""

from pathlib import Path

import numpy as np
import pytest

from mpiutil import mpirun
from sphpetsc.analysis.analytic import example1_pressure_head
from sphpetsc.errors import InputError, SolverError
from sphpetsc.scene.examples import example1_column
from sphpetsc.io import load
from sphpetsc.scene.materials import Material
from sphpetsc.time import ExplicitSolver
from sphpetsc.scene import Flux, PrescribedHead, Scene, SeepageFace, Spring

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
    assert s57["time_unit"] == "day" and np.allclose(r57.times, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])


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
    more.boundaries["upper"] = np.abs(more.z - 2.5) < 0.01
    more.add_condition("upper", SeepageFace())  # never active: infiltration keeps h < 0
    b = ExplicitSolver(more)
    b.run(None)
    assert "spring:mid" in b.effects and "seepage_face:upper" in b.effects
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
    sim = ExplicitSolver(scene)
    stable = sim.pb.stable_dt
    sim.pb.stable_dt = lambda h, cfl: 500 * stable(h, cfl)  # far beyond eq. (66): blows up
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


def _column(n=31, length=1.5, **kw):
    z = np.linspace(0, length, n)
    dx = z[1] - z[0]
    return z, dict(points=z[:, None], volumes=dx, h=1.3 * dx, **kw)


def _soil_material(**kw):
    from sphpetsc.scene.soils import from_name
    return Material(soil=from_name("gardner", S_sat=1.0, S_res=0.23, alpha=2.0), k_sat=1.0,
                    porosity=0.4, storage=3e-5, dim=1, **kw)


def test_mirror_layers_make_an_impervious_bottom():
    """Eq. (74): all infiltrated water stays in a column whose base is mirrored."""
    z, args = _column()
    dx = z[1] - z[0]
    zl = np.concatenate([-dx * np.arange(1, 4), z])
    mirror = np.full(len(zl), -1)
    mirror[:3] = 3  # the three layers below mirror the bottom soil particle (index 3)
    sc = Scene(points=zl[:, None], volumes=dx, h=1.3 * dx, mirror=mirror,
               boundaries={"top": zl > z[-1] - dx / 2}, initial=lambda x: -1.0 - 0 * x[:, 0],
               output_times=[0.1, 0.2])
    sc.set_material(0, _soil_material())
    sc.add_condition("top", "flux", q=0.05)
    sim = ExplicitSolver(sc)
    s = sim.run(None)
    rec = s["water_balance"][-1]
    assert "mirror_boundary" in s["active_effects"]
    assert rec["boundary_in"] == 0.0
    # eq. (74) links each layer particle to ONE soil particle, so the other soil particles
    # within its support still see a head difference: measured 2.3 % of the water leaks into
    # the layers. The natural boundary (no particles beyond, conservative surface band) is
    # exactly impervious: the balance then holds to the time-discretisation error.
    leak = abs(rec["storage_change"] - 0.05 * 0.2) / (0.05 * 0.2)
    assert 1e-3 < leak < 0.05
    nat = Scene(points=z[:, None], volumes=dx, h=1.3 * dx, boundaries={"top": z > z[-1] - dx / 2},
                initial=lambda x: -1.0 - 0 * x[:, 0], output_times=[0.1, 0.2])
    nat.set_material(0, _soil_material())
    nat.add_condition("top", "flux", q=0.05)
    rn = ExplicitSolver(nat).run(None)["water_balance"][-1]
    nat_err = abs(rn["storage_change"] - 0.05 * 0.2) / (0.05 * 0.2)
    assert nat_err < 3e-3 and nat_err < leak / 5  # measured 1.6e-3 (explicit step, s(h) curved)


def test_interface_cut_stops_flow_across_it():
    z, args = _column()
    from sphpetsc.scene import equilibrium

    sc = Scene(**args, boundaries={"top": z > z[-1] - 0.01}, initial=equilibrium(-1.0),
               output_times=[0.2], interfaces=lambda xi, xj: (xi[:, 0] - 0.775) * (xj[:, 0] - 0.775)
               < 0)
    sc.set_material(0, _soil_material())
    sc.add_condition("top", Flux(q=0.05))
    sim = ExplicitSolver(sc)
    sim.run(None)
    below = sim.p.x[:, 0] < 0.775
    assert "interface_cut" in sim.effects
    h0 = -1.0 - sim.p.x[:, 0]  # equilibrium: nothing moves unless water comes through
    np.testing.assert_allclose(sim.h_final[below], h0[below], rtol=0, atol=1e-12)
    assert np.all(sim.h_final[~below] > h0[~below])


def test_harmonic_averaging_is_an_option_and_differs():
    outs = {}
    for avg in ("arithmetic", "harmonic"):
        sc = example1_column(q=0.1, dx=0.05, t_end=0.2, n_out=1)
        sim = ExplicitSolver(sc, averaging=avg)
        s = sim.run(None)
        outs[avg] = sim.h_final
        assert np.isfinite(sim.h_final).all()
    assert "harmonic_mean" in s["active_effects"]
    assert np.abs(outs["harmonic"] - outs["arithmetic"]).max() > 1e-4


def test_unknown_condition_name_lists_valid_ones():
    sc = _scene()
    with pytest.raises(InputError, match="seepage_face"):
        sc.add_condition("top", "drain", q=1)


def test_discharge_eq60_is_darcy_for_a_linear_head():
    z, args = _column(n=21, length=1.0)
    sc = Scene(**args, boundaries={"left": z < 0.01, "right": z > 0.99}, gravity=False,
               initial=lambda x: 2.0 - 1.5 * x[:, 0], output_times=[1e-3])
    sc.set_material(0, Material(soil=None, k_sat=3.0, porosity=0.3, storage=1e-3, dim=1))
    sc.add_condition("left", PrescribedHead(pressure_head=2.0))
    sc.add_condition("right", PrescribedHead(pressure_head=0.5))
    pb = ExplicitSolver(sc).pb
    q = pb.discharge(pb.state(2.0 - 1.5 * pb.p.x[:, 0]))
    np.testing.assert_allclose(q[:, 0], 3.0 * 1.5, rtol=1e-10)  # q = -k dH/dx everywhere


def test_petsc_explicit_ts_types_work(tmp_path):
    import petsc4py  # noqa: F401
    from petsc4py import PETSc

    ref = ExplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.1, n_out=1))
    ref.run(None)
    opts = PETSc.Options()
    opts["ts_type"] = "rk"
    try:
        sim = ExplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.1, n_out=1))
        s = sim.run(None)
    finally:
        del opts["ts_type"]
    assert s["integrator"] == "rk"
    assert np.abs(sim.h_final - ref.h_final).max() < 5e-3
    assert s["water_balance_error"] < 5e-3
