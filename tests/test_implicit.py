"""Implicit solvers: Jacobian vs finite differences, 1D verification, balance, recovery."""

import numpy as np
import pytest
from petsc4py import PETSc

from sphpetsc.analysis.analytic import example1_pressure_head
from sphpetsc.errors import InputError, SolverError
from sphpetsc.scene.examples import example1_column
from sphpetsc.time import ImplicitSolver
from sphpetsc.scene.materials import Material, permeability_tensor
from sphpetsc.scene import Scene
from sphpetsc.scene.soils import from_name


def _fd_jacobian(sim, h, eps=1e-7):
    n = len(h)
    x = sim.p.global_vector(h)
    f0 = sim.p.global_vector()
    sim._residual(None, x, f0)
    F0 = f0.getArray().copy()
    J = np.zeros((n, n))
    for j in range(n):
        hp = h.copy()
        hp[j] += eps
        sim._residual(None, sim.p.global_vector(hp), f0)
        J[:, j] = (f0.getArray() - F0) / eps
    return J


def _assembled(sim, h):
    x = sim.p.global_vector(h)
    sim._jacobian(None, x, sim.J, sim.J)
    n = len(h)
    dense = np.zeros((n, n))
    for i in range(n):
        cols, vals = sim.J.getRow(i)
        dense[i, cols] = vals
    return dense


def _random_scene(seed, soil, aniso):
    """60 random particles in the unit square, one van Genuchten material (anisotropic: k_sat
    ratio 0.3 at 30 degrees), a top boundary."""
    x = np.random.default_rng(seed).uniform(0, 1, (60, 2))
    k = permeability_tensor(1.0, 0.3, 30.0) if aniso else 1.0
    sc = Scene(points=x, volumes=1 / 60, h=1.3 * np.sqrt(1 / 60) * 1.3,
               boundaries={"top": x[:, 1] > 0.9}, initial=lambda p: -1 - p[:, 1],
               output_times=[0.1])
    sc.set_material(0, Material(soil=soil, k_sat=k, porosity=0.36, storage=1e-3, dim=2))
    return x, sc


@pytest.mark.parametrize("aniso", [False, True])
def test_newton_jacobian_matches_finite_differences(aniso):
    """The analytic Jacobian (incl. dk/dh and the eq. 57 correction) vs FD of the residual."""
    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.5)
    x, sc = _random_scene(0, soil, aniso)
    sim = ImplicitSolver(sc, method="newton")
    h = -1.0 - x[:, 1] + 0.3 * np.sin(5 * x[:, 0])
    sim.h_old = h - 0.05
    sim.theta_old = sim.pb.state(sim.h_old.copy()).water
    sim.dt, sim.t_new = 0.01, 0.01
    Ja = _assembled(sim, h)
    Jf = _fd_jacobian(sim, h)
    assert np.abs(Ja - Jf).max() < 1e-5 * np.abs(Jf).max()
    if aniso:
        assert (0, 1) in sim.pb.ops.W


def _dense(A):
    n = A.getSize()[0]
    D = np.zeros((n, n))
    for i in range(n):
        cols, vals = A.getRow(i)
        D[i, cols] = vals
    return D


@pytest.mark.parametrize("newton", [True, False])
def test_isotropic_jacobian_in_place_equals_three_term_formula(newton):
    """The isotropic Jacobian built in P alone (sphpetsc.time.jacobian: divisions by k and by
    k + H_s k', a shifted head) equals -diag(k) W_H - W diag(k + H k')/2 + diag(H) W diag(k')/2
    term by term at 1000 m elevation, with k underflowing to 0 (Gardner, alpha |h| > 745) and
    saturated particles (k' = 0) among the others."""
    from sphpetsc.time.jacobian import isotropic_offdiagonal

    soil = from_name("gardner", alpha=2.0, S_sat=1.0, S_res=0.2)
    x, sc = _random_scene(3, soil, False)
    sim = ImplicitSolver(sc, method="newton")
    pb = sim.pb
    W = next(iter(pb.ops.W.values()))
    WH = pb.ops.laplacian_head_operator(pb.correct.getArray(readonly=True))
    h = -1.0 - x[:, 1] + 0.3 * np.sin(5 * x[:, 0])
    h[:6] = -500.0  # k = exp(-1000) = 0 in double precision
    h[6:12] = 0.2  # saturated: k' = 0
    st = pb.state(h, derivatives=True)
    assert np.sum(st.kr == 0.0) == 6 and np.sum(st.dkr == 0.0) >= 12
    H = st.H + 1000.0
    k, dk = st.kr * 3.0, st.dkr * 3.0
    P = W.duplicate(copy=False)
    isotropic_offdiagonal(P, W, WH, k, dk if newton else None, H, pb.p.global_vector(),
                          pb.p.global_vector(), sim.comm)
    Wd, WHd = _dense(W), _dense(WH)
    ref = -k[:, None] * WHd - 0.5 * Wd * k[None, :]
    if newton:
        ref += -0.5 * Wd * (H * dk)[None, :] + 0.5 * H[:, None] * Wd * dk[None, :]
    got = _dense(P)
    scale = np.abs(ref).max()
    assert np.abs(got - ref).max() < 1e-12 * scale
    # the entries of the dry rows and columns are exact zeros and finite, not inf or nan
    assert np.all(np.isfinite(got))


@pytest.mark.parametrize("aniso", [False, True])
def test_jacobian_after_residual_reuses_its_state_exactly(aniso):
    """SNES evaluates J where it last evaluated F; the Jacobian then keeps that state and adds
    only dk_r/dh and dC/dh. The Mat must be the one a fresh evaluation gives, bit for bit
    (h form, Newton: both derivatives; g_n < 2: the capped near-saturation derivative)."""
    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.06, g_a=3.4, g_n=1.38, g_l=1.25)
    x, sc = _random_scene(1, soil, aniso)
    sim = ImplicitSolver(sc, method="newton")
    sim.form = "h"  # both derivatives (the mixed form needs no dC/dh)
    h = -0.3 - x[:, 1] + 0.3 * np.sin(5 * x[:, 0])
    h[:5] = -1e-8  # inside the cap
    sim.h_old = h - 0.05
    sim.theta_old = sim.pb.state(sim.h_old.copy()).water
    sim.dt, sim.t_new = 0.01, 0.01
    sim._residual(None, sim.p.global_vector(h), sim.p.global_vector())
    kept = sim._last_state
    reused = _assembled(sim, h)
    assert kept.dkr is not None and np.any(kept.dC != 0)  # the reuse path was taken
    sim._last_state = None
    fresh = _assembled(sim, h)
    np.testing.assert_array_equal(reused, fresh)
    sim._residual(None, sim.p.global_vector(h), sim.p.global_vector())
    other = _assembled(sim, h + 1e-3)  # another h: a fresh state, not the kept one
    assert np.abs(other - fresh).max() > 0


def test_jacobian_reuses_only_products_its_residual_made():
    """The isotropic Jacobian takes W_H H and W k from the residual at the same iterate only
    if that residual computed them: with harmonic averaging the flux term never does, and
    the Jacobian must be the one a fresh evaluation gives (it once took stale products)."""
    from sphpetsc.problem import SeepageProblem

    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.5)
    x, sc = _random_scene(2, soil, False)
    sim = ImplicitSolver(SeepageProblem(sc, averaging="harmonic"), method="newton")
    h = -0.5 - x[:, 1] + 0.3 * np.sin(5 * x[:, 0])
    sim.h_old = h - 0.05
    sim.theta_old = sim.pb.state(sim.h_old.copy()).water
    sim.dt, sim.t_new = 0.01, 0.01
    sim.pb.ops.div_k_grad_isotropic(sim.p.global_vector(0.1 + 0 * h), sim.p.global_vector(h),
                                    sim.p.global_vector(), sim.pb.correct.getArray())
    sim._residual(None, sim.p.global_vector(h), sim.p.global_vector())
    after_residual = _assembled(sim, h)
    sim._last_state = None
    fresh = _assembled(sim, h)
    np.testing.assert_array_equal(after_residual, fresh)


METHODS = ["picard", "modified-picard", "newton"]


@pytest.fixture(scope="module")
def runs():
    out = {}
    for m in METHODS:
        sim = ImplicitSolver(example1_column(q=0.1, dx=0.05, t_end=1.0, n_out=5), method=m,
                             dt0=1e-3, dt_max=0.02)
        s = sim.run(None)
        z = sim.p.x[:, 0]
        err = np.abs(sim.h_final - example1_pressure_head(z, 1.0, case="infiltration"))[z >= 0]
        out[m] = (s, err.max())
    return out


@pytest.mark.parametrize("method", METHODS)
def test_implicit_infiltration_matches_srivastava_yeh(runs, method):
    s, err = runs[method]
    assert err < 6e-3  # dx = 0.05 m, dt <= 0.02 day: measured 3.3e-3 .. 4.7e-3
    assert s["steps"] > 0 and s["nonlinear_iterations"] >= s["steps"]
    assert s["method"] == method


def test_mixed_form_conserves_water(runs):
    # the modified Picard / Newton mixed form: balance to solver tolerance (issue: < 1e-6)
    assert runs["modified-picard"][0]["water_balance_error"] < 1e-10  # measured 3e-14
    assert runs["newton"][0]["water_balance_error"] < 1e-10  # measured 2.5e-12
    # the h form is not conservative in time: measured 1.8e-3
    assert runs["picard"][0]["water_balance_error"] > 1e-5


def test_newton_needs_fewer_iterations_than_picard(runs):
    assert runs["newton"][0]["nonlinear_iterations"] < \
        runs["modified-picard"][0]["nonlinear_iterations"] / 3


def test_oversized_first_step_is_cut_and_recovered():
    opts = PETSc.Options()
    opts["snes_max_it"] = 6
    try:
        sim = ImplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.5, n_out=1),
                             method="modified-picard", dt0=0.5)
        s = sim.run(None)
    finally:
        del opts["snes_max_it"]
    assert s["rejected_steps"] >= 1
    assert np.isfinite(sim.h_final).all()
    assert s["water_balance_error"] < 1e-8


def test_unknown_method_is_refused():
    with pytest.raises(InputError, match="modified-picard"):
        ImplicitSolver(example1_column(q=0.1, dx=0.1, t_end=0.1, n_out=1), method="euler")


# ---- theta method (Crank-Nicolson) -----------------------------------------------------------
def _diffusion_run(theta, dt, n=10):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import accuracy_cost as ac

    from sphpetsc.time import ImplicitSolver
    sim = ImplicitSolver(ac.scene_2d("lattice", n), method="newton", scheme="lian2021",
                         dt0=dt, dt_max=dt, theta=theta)
    s = sim.run(None)
    return sim.h_final.copy(), s


def test_crank_nicolson_is_second_order_in_time():
    """Time error against the same discretisation at a tiny dt: halving dt divides it by ~4
    with theta = 0.5 and by ~2 with backward Euler (measured 3.9-4.0 and 1.9-2.0)."""
    ref, _ = _diffusion_run(0.5, 1.25e-4)
    for theta, lo, hi in ((0.5, 3.5, 4.5), (1.0, 1.7, 2.3)):
        e = [np.abs(_diffusion_run(theta, dt)[0] - ref).max() for dt in (1e-2, 5e-3)]
        assert lo < e[0] / e[1] < hi, (theta, e)


def test_crank_nicolson_keeps_the_water_balance_with_a_switching_face():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases"))
    import hard_common as hc
    import hard_seepage_switch as m
    _, s = hc.run(m, "implicit", "modified-picard", m.TEST, {"seepage_theta": "0.5"})
    assert s["integrator"] == "theta(0.5)"
    assert s["water_balance_error"] < 1e-6


def test_theta_out_of_range_is_an_input_error():
    from sphpetsc.errors import InputError
    with pytest.raises(InputError, match="theta"):
        _diffusion_run(0.3, 1e-2)


def _small_implicit_scene():
    x = np.column_stack([np.repeat(np.arange(12), 12), np.tile(np.arange(12), 12)]) / 12 + 1 / 24
    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.5)
    sc = Scene(points=x, volumes=1 / 144, h=1.3 / 12, boundaries={"top": x[:, 1] > 0.95},
               initial=lambda p: -1 - 0.5 * p[:, 1], output_times=[0.01])
    sc.set_material(0, Material(soil=soil, k_sat=1.0, porosity=0.36, storage=1e-3, dim=2))
    return sc


@pytest.mark.parametrize("has_hypre", [True, False])
def test_large_runs_default_to_amg(monkeypatch, tmp_path, has_hypre):
    """From AMG_FROM particles the default PC is BoomerAMG where PETSc has hypre, otherwise
    GAMG with SOR smoothing (set as option defaults, removed at the end of the run); below,
    ILU/block Jacobi; -pc_type wins."""
    from sphpetsc.time import implicit

    if has_hypre and not PETSc.Sys.hasExternalPackage("hypre"):
        pytest.skip("this PETSc has no hypre")
    opts = PETSc.Options()
    small = ImplicitSolver(_small_implicit_scene(), method="newton")
    assert small.snes.getKSP().getPC().getType() in ("ilu", "bjacobi")
    monkeypatch.setattr(implicit, "AMG_FROM", 100)
    if not has_hypre:
        monkeypatch.setattr(implicit, "AMG_PREFERRED", "no-such-package")
    sim = ImplicitSolver(_small_implicit_scene(), method="newton")
    want = "hypre" if has_hypre else "gamg"
    assert sim.snes.getKSP().getPC().getType() == want
    assert opts.hasName("mg_levels_pc_type") == (not has_hypre)
    if not has_hypre:
        assert opts.getString("mg_levels_pc_type") == "sor"
    s = sim.run(tmp_path / "amg")
    assert s["pc_type"] == want and want in s["pc_default"]
    assert s["linear_iterations"] > 0 and s["water_balance_ok"]
    assert not any("mg_levels" in u for u in s.get("unused_options", []))
    assert not opts.hasName("mg_levels_pc_type")  # cleared: no leak into the next solver
    opts["pc_type"] = "jacobi"
    try:
        user = ImplicitSolver(_small_implicit_scene(), method="newton")
        assert user.snes.getKSP().getPC().getType() == "jacobi"
        assert not opts.hasName("mg_levels_pc_type")
    finally:
        del opts["pc_type"]
    opts["mg_levels_pc_type"] = "jacobi"  # a user smoother is kept, not overwritten
    try:
        mine = ImplicitSolver(_small_implicit_scene(), method="newton")
        assert opts.getString("mg_levels_pc_type") == "jacobi"
        mine._clear_amg_defaults()
        assert opts.getString("mg_levels_pc_type") == "jacobi"
    finally:
        del opts["mg_levels_pc_type"]


def test_closed_box_balance_is_relative_to_the_water_held(tmp_path):
    """No net water moves in a closed box: the balance error compares round-off with the
    box's volume (it was round-off / 1e-300 = 5e279 before), and passes the tolerance."""
    s = ImplicitSolver(_small_implicit_scene(), method="newton").run(tmp_path / "box")
    assert abs(s["water_balance"][-1]["net_inflow"]) == 0.0
    assert s["linear_iterations"] > 0  # water did move inside the box
    assert s["water_balance_error"] < 1e-5 and s["water_balance_error_discrete"] < 1e-5
    assert s["water_balance_ok"]


def test_a_step_norm_stop_far_above_the_residual_tolerance_is_not_a_convergence():
    """newtonls reports a line search that ends on a tiny step as CONVERGED_SNORM_RELATIVE;
    the solver accepts such a stop only when |F| fell by SNORM_RTOL (1e-6) of its start
    (measured: accepted stalls left the Muskat dam with modified Picard at a balance error
    of 0.32). Forced here with -snes_stol 0.5, which stops every solve after one iteration:
    the step fails instead of being accepted."""
    from sphpetsc.time.implicit import SNORM_RTOL

    opts = PETSc.Options()
    opts["snes_stol"] = 0.5
    try:
        sim = ImplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.5, n_out=1),
                             method="newton", dt0=0.5)
        sim.max_retries = 0
        with pytest.raises(SolverError, match="DIVERGED_LINE_SEARCH"):
            sim.run(None)
    finally:
        del opts["snes_stol"]
    hist = sim.snes.getConvergenceHistory()[0]
    assert sim.snes.getConvergedReason() == PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE
    assert hist[-1] > SNORM_RTOL * hist[0]
    assert sim.stalled_solves >= 1


def _muskat(dx=0.12, **kw):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases"))
    import muskat_dam

    return muskat_dam, muskat_dam.muskat_scene(dx=dx, **kw)


def _q_and_exit(M, sim, dx):
    """Q through x = L/2 and the exit height (bench/damflow.py, shared with the dam benches)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from damflow import dam_flow

    Q, ex = dam_flow(sim, [0.5 * M.LENGTH], M.LENGTH, dx)
    return Q[0], ex


def test_steady_solve_equals_the_marched_steady_state():
    """-seepage_steady (pseudo-transient continuation) on the Muskat dam: the same discharge
    and exit height as marching to 20 days (steady: storage rate < 1e-6), to 1e-4 relative,
    in fewer Newton iterations; one output, at the steady state."""
    M, sc = _muskat(t_end=20.0, out_every=5.0)
    march = ImplicitSolver(sc, method="newton")
    sm = march.run(None)
    assert sm["status"] == "completed" and sm["storage_rate_rel"] < 1e-6
    M, sc = _muskat(t_end=20.0, out_every=5.0)
    steady = ImplicitSolver(sc, method="newton", steady=True)
    ss = steady.run(None)
    assert ss["status"] == "completed" and ss["steady"]["reached"]
    assert ss["steady"]["residual"] < ss["steady"]["tol"] == 1e-8
    assert len(ss["water_balance"]) == 2 and ss["water_balance_error"] < 1e-10
    assert ss["nonlinear_iterations"] < sm["nonlinear_iterations"]
    (q_m, z_m), (q_s, z_s) = _q_and_exit(M, march, 0.12), _q_and_exit(M, steady, 0.12)
    assert abs(q_s - q_m) < 1e-4 * abs(q_m)
    assert abs(z_s - z_m) < 1e-4 * z_m
    # heads to 1e-5 of their range (the march at 20 days still changes by ~1e-7 per day)
    np.testing.assert_allclose(steady.h_final, march.h_final,
                               atol=1e-5 * np.ptp(march.h_final))


def test_steady_solve_of_a_closed_box_settles_to_equilibrium():
    """Nothing crosses a closed box: the steady residual is measured against the water held
    per scene time; the box settles (redistribution stops) and the run ends there."""
    s = ImplicitSolver(_small_implicit_scene(), method="newton", steady=True).run(None)
    assert s["status"] == "completed" and s["steady"]["reached"]
    assert s["steady"]["pseudo_time"] > 1.0  # beyond the scene's own end time
    assert s["water_balance_error"] < 1e-8


def test_steady_options_that_contradict_are_refused():
    from sphpetsc.time import make_solver

    opts = PETSc.Options()
    M, sc = _muskat(t_end=1.0, out_every=1.0)
    for given, match in (({"seepage_steady": "", "seepage_integrator": "explicit"},
                          "contradicts -seepage_integrator explicit"),
                         ({"ts_type": "pseudo", "seepage_steady": "false"},
                          "contradicts -ts_type pseudo"),
                         ({"ts_type": "cn", "seepage_steady": ""}, "theta = 0.5 is refused")):
        for k, v in given.items():
            opts[k] = v
        try:
            with pytest.raises(InputError, match=match):
                make_solver(sc)
        finally:
            for k in given:
                opts.delValue(k)
    opts["ts_type"] = "pseudo"
    try:
        sim = make_solver(sc)
    finally:
        opts.delValue("ts_type")
    assert isinstance(sim, ImplicitSolver) and sim.steady and sim.theta == 1.0
    with pytest.raises(InputError, match="no t_end"):
        sim.run(None, t_end=1.0)


def _with_options(given: dict, fn):
    opts = PETSc.Options()
    for k, v in given.items():
        opts[k] = v
    try:
        return fn()
    finally:
        for k in given:
            opts.delValue(k)


def test_streamed_gradient_equals_the_gradient_mats():
    """-seepage_gradient_storage stream frees G after building W_H (G scaled in place) and
    recomputes eq. (36) from the particles: on the Muskat dam (free surface, seepage face,
    correction terms) the gradients, W_H, the discharge and a Newton run equal the kept-Mat
    path to round-off."""
    from sphpetsc.problem import SeepageProblem

    M, sc = _muskat(t_end=0.05, out_every=0.05)
    kept = SeepageProblem(sc)
    streamed = _with_options({"seepage_gradient_storage": "stream"}, lambda: SeepageProblem(sc))
    assert kept.ops.gradients_held and not streamed.ops.gradients_held
    assert streamed.option_values()["gradient_storage"] == "stream"
    rng = np.random.default_rng(3)
    fields = [rng.standard_normal(kept.p.n_local), kept.p.x[:, 0] ** 2 - kept.p.x[:, 1]]
    for a, b in zip(kept.ops.gradients(fields), streamed.ops.gradients(fields)):
        assert np.abs(a).max() > 0.1
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    corr = kept.correct.getArray(readonly=True)
    WH_k = kept.ops.laplacian_head_operator(corr)
    WH_s = streamed.ops.laplacian_head_operator(corr)
    D = WH_k.copy()
    D.axpy(-1.0, WH_s)
    assert D.norm(PETSc.NormType.INFINITY) <= 1e-13 * WH_k.norm(PETSc.NormType.INFINITY)
    h = kept.initial_head() - 0.3 * kept.p.x[:, 0]
    qk, qs = kept.discharge(kept.state(h)), streamed.discharge(streamed.state(h))
    np.testing.assert_allclose(qs, qk, rtol=0, atol=1e-12 * np.abs(qk).max())
    runs = {}
    for mode in ("mats", "stream"):
        def run():
            sim = ImplicitSolver(sc, method="newton", dt0=0.01, dt_max=0.05)
            return sim, sim.run(None)
        runs[mode] = _with_options({"seepage_gradient_storage": mode}, run)
    (a, sa), (b, sb) = runs["mats"], runs["stream"]
    assert sa["nonlinear_iterations"] == sb["nonlinear_iterations"]
    np.testing.assert_allclose(b.h_final, a.h_final, rtol=0, atol=1e-11)


def test_streamed_gradient_is_refused_where_the_fluxes_need_G():
    """Where every flux evaluation uses G (the conservative scheme's per-component Mats, the
    harmonic mean's kept geometry), streaming it is refused, not silently ignored."""
    from sphpetsc.problem import SeepageProblem

    sc = example1_column(q=0.1, dx=0.1, t_end=0.1, n_out=1)
    for given in ({"seepage_scheme": "conservative"}, {"seepage_averaging": "harmonic"}):
        with pytest.raises(InputError, match="gradient_storage stream needs an isotropic"):
            _with_options({"seepage_gradient_storage": "stream", **given},
                          lambda: SeepageProblem(sc))
