"""Boundaries where the geometry is: reflected prescribed heads (issue 11).

A prescribed head acts at the boundary itself through the mirror images of the soil
particles next to it, each holding 2 H_b - H of its soil particle: exact for a linear head,
second order for a smooth one, with the soil particles' volumes tiling the domain.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpiutil import mpirun
from sphpetsc.scene import DomainScene, Lattice, PrescribedHead, Scene, Voronoi
from sphpetsc.scene.geometry import Domain, Interval
from sphpetsc.scene.materials import Material
from sphpetsc.time import ExplicitSolver, ImplicitSolver

SAT = Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=1)


def reflected_column(n=20, L=1.0, H_top=1.0, t_end=0.2):
    """Cells of L/n tiling [0, L], three reflections below z = 0 (H = 0) and above z = L
    (H = H_top); initially H = 0: it fills to the linear H = H_top z / L."""
    dx = L / n
    z = (np.arange(n) + 0.5) * dx
    g = (np.arange(3) + 0.5) * dx
    zz = np.concatenate([z, -g, L + g])
    mirror = np.concatenate([np.full(n, -1), np.arange(3), n - 1 - np.arange(3)])
    bottom, top = np.zeros(len(zz), bool), np.zeros(len(zz), bool)
    bottom[n:n + 3], top[n + 3:] = True, True
    sc = Scene(points=zz[:, None], volumes=dx, h=1.3 * dx, mirror=mirror,
               boundaries={"bottom": bottom, "top": top}, initial=lambda x: -x[:, 0],
               output_times=[t_end], domain=Interval(0.0, L))
    sc.set_material(0, SAT)
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    sc.add_condition("top", PrescribedHead(H=H_top))
    return sc, z


def test_reflect_across_straight_edges():
    """Images across the edges whose foot point lies on them, within reach; images inside the
    domain (a concave corner) are dropped."""
    from sphpetsc.sph.generators.layers import reflect_across

    pts = np.array([[0.1, 0.5], [0.3, 0.5], [0.05, 1.2], [0.05, 0.05]])
    edges = (np.array([[0.0, 1.0]]), np.array([[0.0, 0.0]]))  # x = 0 downwards: inside x > 0
    img, src = reflect_across(pts, np.full(4, 0.26), edges)
    np.testing.assert_array_equal(src, [0, 3])  # 0.3 beyond reach, y = 1.2 beyond the edge
    np.testing.assert_allclose(img, [[-0.1, 0.5], [-0.05, 0.05]])
    img, src = reflect_across(pts, np.full(4, 0.26), edges, inside=lambda q: q[:, 0] > -0.07)
    np.testing.assert_array_equal(src, [0])


@pytest.mark.parametrize("integrator", ["implicit", "explicit"])
def test_reflected_heads_reproduce_a_linear_head_exactly(integrator):
    """Steady flow between two reflected prescribed heads: H = z / L at every particle to
    round-off (with the heads on the boundary particles themselves the profile would be
    that of a column dx longer), and each image holds 2 H_b - H of its soil particle."""
    sc, z = reflected_column(t_end=5.0 if integrator == "implicit" else 0.05)
    # (rtol 0: the steady answer to round-off is what the last steps' SNES tolerance leaves;
    # the 167 error-controlled steps of the default end at 2.9e-12 instead of 9.5e-13)
    sim = (ImplicitSolver(sc, method="newton", rtol=0.0) if integrator == "implicit"
           else ExplicitSolver(sc))
    s = sim.run(None)
    n = len(z)
    H = sim.h_final + sim.p.x[:, 0]
    if integrator == "implicit":
        np.testing.assert_allclose(H[:n], z, rtol=0, atol=1e-12)
    else:  # still approaching the steady state at t = 0.05 (time constant 1e-3)
        np.testing.assert_allclose(H[:n], z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(H[n:n + 3], -H[:3], rtol=0, atol=1e-9)  # 2 * 0 - H_k
    np.testing.assert_allclose(H[n + 3:], 2.0 - H[n - 1:n - 4:-1], rtol=0, atol=1e-9)
    assert s["water_balance_error"] < 1e-6
    assert sim.pb.reflect.sum() == 6 and not sim.pb.counted[n:].any()


def test_reflected_copies_refuse_a_spring():
    """Images carry a prescribed head, a flux, free drainage or a seepage face (each acts
    at the face); a spring on them is refused, naming the mirror particles."""
    from sphpetsc.errors import InputError
    from sphpetsc.scene import Spring

    sc, _ = reflected_column()
    sc.conditions = [c for c in sc.conditions if c[0] != "top"]
    sc.add_condition("top", Spring(H_max=0.5))
    with pytest.raises(InputError, match="mirror"):
        ImplicitSolver(sc, method="newton")


def reflected_box(kind="lattice"):
    """A 2 m x 1 m saturated box, H = 1 on the left face and H = 0 on the right one, both
    reflected; impervious top and bottom. Steady state: H = 1 - x / 2."""
    dom = Domain.rectangle(0.0, 0.0, 2.0, 1.0)
    parts = Lattice(spacing=0.1) if kind == "lattice" else Voronoi(n=400, seed=3)
    sc = DomainScene(domain=dom, particles=parts, boundaries={},
                     layers={"left": "reflected", "right": "reflected"},
                     initial=lambda x: 0.5 - x[:, 1], output_times=[0.5])
    sc.set_material("domain", Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2,
                                       dim=2))
    sc.add_condition("left_layers", PrescribedHead(H=1.0))
    sc.add_condition("right_layers", PrescribedHead(H=0.0))
    return sc


def test_reflected_faces_of_a_domain_scene():
    """DomainScene layers "reflected": images across the left and right faces of the soil
    particles within 2h; on a lattice the steady head is the exact linear one."""
    sim = ImplicitSolver(reflected_box(), method="newton")
    s = sim.run(None)
    pb = sim.pb
    soil = ~pb.mirror
    x = sim.p.x
    H = sim.h_final + x[:, 1]
    np.testing.assert_allclose(H[soil], 1.0 - x[soil, 0] / 2.0, rtol=0, atol=1e-10)
    xg = x[pb.reflect]
    assert np.all((xg[:, 0] < 0) | (xg[:, 0] > 2.0))
    assert pb.reflect.sum() == 2 * 3 * 10  # 3 columns of 10 images on each face (2h = 0.26)
    # volumes of the soil particles tile the box
    assert abs(sim.p.volume[soil].sum() - 2.0) < 1e-12
    assert s["water_balance_error"] < 1e-6


@pytest.mark.mpi
def test_reflected_heads_same_on_1_2_3_ranks(tmp_path):
    """Same heads on 1, 2 and 3 ranks; on 3 ranks of this box one rank owns no reflected
    particle (the scatter of the images' soil heads is collective)."""
    res = []
    for n in (1, 2, 3):
        out = tmp_path / f"r{n}.json"
        mpirun(n, [str(__import__("pathlib").Path(__file__).parent / "mpi_scripts"
                       / "reflected.py"), str(out)], timeout=240)
        res.append(json.loads(out.read_text()))
    assert 0 in res[2]["owners"]
    for r in res[1:]:
        np.testing.assert_allclose(r["h"], res[0]["h"], rtol=0, atol=1e-10)


def _sin_box(n, theta=0.5):
    """h = sin(pi x) exp(-pi^2 t) on the unit square: h = 0 reflected on x = 0 and x = 1,
    impervious top and bottom by reflected copies, corner images; no gravity, k = S = 1."""
    dx = 1.0 / n
    sc = DomainScene(domain=Domain.rectangle(0.0, 0.0, 1.0, 1.0), particles=Lattice(spacing=dx),
                     boundaries={}, gravity=False,
                     layers={s: "reflected" for s in ("left", "right", "top", "bottom")},
                     initial=lambda x: np.sin(np.pi * x[:, 0]), output_times=[0.05])
    sc.set_material("domain", Material(soil=None, k_sat=1.0, porosity=0.3, storage=1.0, dim=2))
    for side in ("left", "right"):
        sc.add_condition(f"{side}_layers", PrescribedHead(pressure_head=0.0))
    sim = ImplicitSolver(sc, method="newton", theta=theta, dt0=dx / 20, dt_max=dx / 20)
    sim.grow = 1.0
    return sim


def test_corner_images_complete_the_support():
    """At each corner of the box the images of the prescribed-head face are reflected again
    across the impervious face: 2 x 3 x 3 images per corner for h = 1.3 dx (three rows), and
    every soil particle then has the support of an interior particle."""
    sim = _sin_box(10)
    pb, x = sim.pb, sim.p.x
    corner = pb.mirror & (np.minimum(x[:, 0], 1 - x[:, 0]) < 0) & (
        np.minimum(x[:, 1], 1 - x[:, 1]) < 0)
    assert corner.sum() == 4 * 9
    assert np.all(pb.reflect[corner])  # they take the prescribed head's (odd) rule
    u, c = np.unique(np.round(x, 9), axis=0, return_counts=True)
    assert c.max() == 1  # no image twice
    counts = np.diff(pb.ops.W[pb.ops.components[0]].getValuesCSR()[0])[~pb.mirror]
    assert counts.min() == counts.max()


def test_reflected_box_converges_at_second_order():
    """Exact 2D transient with Dirichlet walls (issue 11, deliverable 2): with images on
    every face and at the corners the max error over the soil particles converges at
    order >= 1.8 (Crank-Nicolson, dt = dx / 20)."""
    err = []
    for n in (10, 20, 40):
        sim = _sin_box(n)
        s = sim.run(None)
        soil = ~sim.pb.mirror
        exact = np.sin(np.pi * sim.p.x[:, 0]) * np.exp(-np.pi ** 2 * 0.05)
        err.append(np.abs(sim.h_final - exact)[soil].max())
        assert s["water_balance_error"] < 1e-9
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert orders.min() >= 1.8, (err, orders)


def test_newton_is_exact_on_a_linear_problem_with_mirror_copies():
    """The state a step starts from satisfies the mirror rows (H_m = H_k), so Newton solves
    a linear problem in one iteration (it used to stall: the copies started at h = 0)."""
    sim = _sin_box(10)
    s = sim.run(None)
    assert s["nonlinear_iterations"] <= s["steps"] + 1, s


@pytest.mark.parametrize("boundary,order", [("reflected", 1.8)])
def test_example1_column_converges_at_second_order(boundary, order):
    """Example 1 (q = 0.1 m/day over a water table, 3 m Gardner column) against Srivastava &
    Yeh at t = 0.5 day, rigid soil as in the exact solution: with the water table reflected at
    z = 0 and the flux through reflected copies above z = 3 m, Crank-Nicolson with dt = dx/4,
    max |h - h_exact| converges at order >= 1.8 (issue 11, deliverable 2); the water balance
    closes to the solver tolerance."""
    from sphpetsc.analysis.analytic import example1_pressure_head
    from sphpetsc.scene.examples import example1_column

    err = []
    for dx in (0.1, 0.05, 0.025):
        sc = example1_column(q=0.1, dx=dx, output_times=[0.5], boundary=boundary,
                             specific_storage=0.0)
        sim = ImplicitSolver(sc, method="newton", theta=0.5, dt0=dx / 4, dt_max=dx / 4)
        sim.grow = 1.0
        s = sim.run(None)
        z = sim.p.x[:, 0]
        soil = ~sim.pb.mirror
        assert z[soil].min() > 0 and z[soil].max() < 3.0  # cells tile [0, 3]
        assert abs(sim.p.volume[soil].sum() - 3.0) < 1e-12
        exact = example1_pressure_head(z[soil], 0.5, case="infiltration")
        err.append(np.abs(sim.h_final[soil] - exact).max())
        assert s["water_balance_error"] < 1e-9
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert orders.min() >= order, (err, orders)


def test_flux_through_reflected_copies_is_the_prescribed_total():
    """The source a flux on reflected copies spreads over the soil particles sums to q A
    exactly (A = 1 in 1D), lies within the images' support, and is non-negative."""
    from sphpetsc.scene.examples import example1_column

    sc = example1_column(q=0.1, dx=0.05, output_times=[0.1], boundary="reflected")
    sim = ImplicitSolver(sc, method="newton")
    pb = sim.pb
    s = pb.flux_src["top"]
    z = sim.p.x[:, 0]
    np.testing.assert_allclose((sim.p.volume * s).sum(), 1.0, rtol=1e-14)
    assert np.all(s >= 0) and np.all(s[z < 3.0 - 2 * 1.3 * 0.05] == 0)
    area, discrete = pb.flux_measure["top"]
    assert abs(discrete - area) < 1e-3  # the operator's own face measure is close to A
    np.testing.assert_allclose(pb.boundary_inflow_rate(0.0), 0.1, rtol=1e-14)
    assert sorted(z[pb.face_cells["top"]]) == [3.0 - 0.025]


def _vg_column(top, bottom, initial, t_end, dx=0.05, height=2.0):
    from sphpetsc.scene import column
    from sphpetsc.scene.soils import from_name

    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286,
                     g_l=0.0)
    mat = Material(soil=soil, k_sat=1.0, porosity=0.36, storage=0.0, dim=1, k_unit="m/day")
    return column(height=height, dx=dx, material=mat, top=top, bottom=bottom,
                  initial=initial, output_times=[t_end])


@pytest.mark.parametrize("integrator", ["implicit", "explicit"])
def test_free_drainage_carries_the_gravity_flow(integrator):
    """Free drainage (unit gradient) at the base of a column with a flux q at the top: the
    steady state is uniform, k(h) = q, at any spacing. Implicit Newton reaches it from
    h = -1 m; the explicit integrator started there keeps it; the outflow is booked."""
    from sphpetsc.scene import FreeDrainage, Flux

    q = 0.1
    sc = _vg_column(Flux(q=q), FreeDrainage(), lambda x: -1.0 + 0 * x[:, 0], 200.0)
    sim = ImplicitSolver(sc, method="newton")
    s = sim.run(None)
    soil = ~sim.pb.mirror
    k = sim.pb.state(sim.h_final.copy()).kr[soil]
    np.testing.assert_allclose(k, q, rtol=1e-8)
    assert s["water_balance_error"] < 1e-9
    if integrator == "explicit":
        h_star = float(sim.h_final[soil].mean())
        sc = _vg_column(Flux(q=q), FreeDrainage(), lambda x: h_star + 0 * x[:, 0], 1.0)
        ex = ExplicitSolver(sc)
        s = ex.run(None)
        np.testing.assert_allclose(ex.h_final[~ex.pb.mirror], h_star, rtol=0, atol=1e-9)
    last = s["water_balance"][-1]
    assert abs(last["boundary_in"] + last["flux_in"]) < 1e-6 * last["flux_in"] or \
        integrator == "implicit"  # steady: what enters at the top leaves at the base


def test_free_drainage_only_on_reflected_copies():
    from sphpetsc.errors import InputError
    from sphpetsc.scene import FreeDrainage

    sc, _ = reflected_column()
    sc.boundaries["soil"] = ~np.asarray(sc.mirror >= 0)
    sc.add_condition("soil", FreeDrainage())
    with pytest.raises(InputError, match="free drainage"):
        ImplicitSolver(sc, method="newton")


def test_column_builder_refuses_bad_input():
    from sphpetsc.errors import InputError
    from sphpetsc.scene import column

    with pytest.raises(InputError, match="dx"):
        column(height=1.0, dx=0.5, material=SAT)
    with pytest.raises(InputError, match="top"):
        column(height=1.0, dx=0.05, material=SAT, top="flux")


def _switch_column(kind, integrator, dx):
    from sphpetsc.scene import Flux, column
    from sphpetsc.scene.soils import from_name

    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286,
                     g_l=0.0)
    mat = Material(soil=soil, k_sat=1.0, porosity=0.36, storage=1e-4, dim=1, k_unit="m/day")
    if kind == "rain":  # more than the soil takes: the face holds at h_max = -0.3 m
        top, t_end, init = Flux(q=3.0, h_max=-0.3), 0.1, (lambda x: -1.0 + 0 * x[:, 0])
    else:  # more evaporation than the soil gives: the face holds at h_min = -10 m
        top, t_end, init = Flux(q=-0.05, h_min=-10.0), 0.3, (lambda x: -x[:, 0])
    sc = column(height=1.0, dx=dx, material=mat, top=top,
                bottom=PrescribedHead(pressure_head=0.0), initial=init,
                output_times=np.linspace(0.0, t_end, 6)[1:])
    if integrator == "explicit":  # the h-form update loses O(dt) water (eq. 62): a small
        # CFL number for the rain, whose front moves fast (balance 2.6e-2 at 0.1, 5.4e-3 here)
        return ExplicitSolver(sc, cfl=0.025 if kind == "rain" else 0.1)
    method, theta = {"newton": ("newton", 1.0), "modified-picard": ("modified-picard", 1.0),
                     "crank-nicolson": ("newton", 0.5)}[integrator]
    return ImplicitSolver(sc, method=method, theta=theta, dt_max=t_end / 50)


@pytest.mark.parametrize("kind", ["rain", "evaporation"])
def test_flux_limits_switch_at_the_face_under_every_integrator(kind):
    """Issue 11, deliverable 3: a flux with a ponding limit (rain beyond the infiltration
    capacity) and one with a drying limit (evaporation beyond what the soil supplies) switch
    at the face itself under Newton, modified Picard, Crank-Nicolson and the explicit
    integrator: the same state in the summary, the actual flux (prescribed minus runoff)
    below the prescribed one and the same under all four (1 %), and the balance closed."""
    actual = {}
    for integ in ("newton", "modified-picard", "crank-nicolson", "explicit"):
        sim = _switch_column(kind, integ, 0.1)
        s = sim.run(None)
        state = s["surface"]["top"]
        assert state["state"] == ("ponded" if kind == "rain" else "drying limit"), state
        b = s["water_balance"][-1]
        actual[integ] = b["flux_in"] - b["runoff"]
        # the limit took effect: rain ran off (runoff > 0), evaporation went unmet (< 0)
        assert b["runoff"] * np.sign(b["flux_in"]) > 0.01 * abs(b["flux_in"]), b
        assert s["water_balance_error"] < (1e-2 if integ == "explicit" else 1e-7), integ
        if integ != "explicit":
            assert s["water_balance"][-1].get("balance_error_discrete_rel", 0) < 1e-7
    ref = actual["newton"]
    for integ, a in actual.items():
        assert abs(a - ref) < 0.01 * abs(ref), (integ, actual)


def test_evaporation_limit_column_reaches_the_limit_and_stays_below_potential():
    """The evaporation column of issue 11 (q = -0.002 m/day, h_min = -1000 m, 3 m of the vG
    soil over a water table) on 0.05 m cells: the face reaches its limit within 2 days, and
    the actual evaporation rate at the end is below half of the potential one (the fine-grid
    finite-volume reference, bench/richards_fv.py, gives 0.18 of it at 2 days)."""
    from sphpetsc.scene import Flux, column
    from sphpetsc.scene.soils import from_name

    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286,
                     g_l=0.0)
    mat = Material(soil=soil, k_sat=1.0, porosity=0.36, storage=0.0, dim=1, k_unit="m/day")
    sc = column(height=3.0, dx=0.05, material=mat, top=Flux(q=-0.002, h_min=-1000.0),
                bottom=PrescribedHead(pressure_head=0.0), output_times=[1.9, 2.0])
    s = ImplicitSolver(sc, method="newton").run(None)
    assert s["surface"]["top"]["state"] == "drying limit"
    a, b = s["water_balance"][-2:]
    rate = ((b["flux_in"] - b["runoff"]) - (a["flux_in"] - a["runoff"])) / 0.1
    assert -0.002 * 0.5 < rate < 0.0, rate
    assert s["water_balance_error"] < 1e-8


@pytest.mark.mpi
@pytest.mark.parametrize("kind", ["rain", "evaporation"])
def test_flux_face_switch_same_on_1_2_3_ranks(tmp_path, kind):
    """The face switch decides collectively: the same heads, face state and runoff on 1, 2
    and 3 ranks; on 3 ranks one rank owns none of the face's images."""
    res = []
    for n in (1, 2, 3):
        out = tmp_path / f"r{n}.json"
        mpirun(n, [str(__import__("pathlib").Path(__file__).parent / "mpi_scripts"
                       / "surface.py"), str(out), kind], timeout=240)
        res.append(json.loads(out.read_text()))
    assert 0 in res[2]["owners"]
    for r in res[1:]:
        assert r["surface"] == res[0]["surface"]
        np.testing.assert_allclose(r["h"], res[0]["h"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(r["runoff"], res[0]["runoff"], rtol=1e-9)


def _seepage_column(integrator: str, dx: float = 0.05):
    """A 1 m column of the vG soil with a perched water table (h = 0.3 - z) over a seepage
    face at its base, impervious top: it drains through the face, which stays active
    (h = 0 at z = 0) while water leaves."""
    from sphpetsc.scene import SeepageFace, column
    from sphpetsc.scene.soils import from_name

    soil = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286,
                     g_l=0.0)
    mat = Material(soil=soil, k_sat=1.0, porosity=0.36, storage=0.05, dim=1, k_unit="m/day")
    sc = column(height=1.0, dx=dx, material=mat, top=None, bottom=None,
                initial=lambda x: 0.3 - x[:, 0], output_times=[0.05, 0.1])
    sc.add_condition("bottom", SeepageFace())
    if integrator == "explicit":
        return ExplicitSolver(sc, cfl=0.1)
    method, theta = {"newton": ("newton", 1.0), "modified-picard": ("modified-picard", 1.0),
                     "crank-nicolson": ("newton", 0.5)}[integrator]
    return ImplicitSolver(sc, method=method, theta=theta, dt_max=0.1 / 100)


def test_seepage_face_on_images_under_every_integrator():
    """Issue 11, deliverable 3: a seepage face acting at the face through images, under
    Newton, modified Picard, Crank-Nicolson and the explicit integrator. While water leaves
    the face holds h = 0 at z = 0, so the drained volume is that of the same column with a
    prescribed h = 0 at its base: the independent finite-volume solution
    (bench/richards_fv.py, 800 cells; 400 cells differ by 8e-7) gives it; each integrator
    within 0.5 % (measured -0.15 % Newton and modified Picard, -0.20 % Crank-Nicolson at
    dt = 1e-3 day, the same at dx = 0.025: the time step's error; +0.02 % explicit), the face
    active at the end, and the balance closed (explicit: 2.9e-4, the h-form update)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import richards_fv

    fv = richards_fv.solve(1.0, 800, {"model": "vgm", "alpha": 2.24, "n": 2.286, "l": 0.0,
                                      "Ks": 1.0, "theta_s": 0.36, "theta_r": 0.36 * 0.02},
                           top={"type": "flux", "q": 0.0}, bottom={"type": "head", "h": 0.0},
                           h0=lambda z: 0.3 - z, times=[0.0, 0.1], Ss=0.05,
                           storage="constant", method="BDF", rtol=1e-8, atol=1e-11)
    drained_fv = float(fv["cum_bottom"][-1])
    for integ in ("newton", "modified-picard", "crank-nicolson", "explicit"):
        sim = _seepage_column(integ)
        s = sim.run(None)
        b = s["water_balance"][-1]
        assert b["seepage_out"] > 0, (integ, b)
        assert abs(b["seepage_out"] - drained_fv) < 0.005 * drained_fv, (integ, b, drained_fv)
        assert s["water_balance_error"] < (1e-3 if integ == "explicit" else 1e-7), integ
        assert s["surface"]["bottom"]["state"] == "seeping", (integ, s["surface"])


def _ex3(dx=0.5, t_end=1.0, integrator="implicit"):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases"))
    import nonhomogeneous_dam

    sc = nonhomogeneous_dam.scene(dx=dx, t_end=t_end, n_out=1)
    if integrator == "explicit":
        return ExplicitSolver(sc, cfl=0.1)
    return ImplicitSolver(sc, method="newton", dt0=1e-4)


def test_junction_of_odd_and_even_images_books_its_water():
    """Where a face's condition changes (tail water and a dry seepage face, seeping and dry
    parts) a copy image meets its partner odd image: the pair (a, g) with g a copy exchanges
    water that belongs to the odd partner's Dirichlet exchange (images._setup_junctions).
    Unbooked, it was a 'scheme source' of 9.3e-3 of the through-flow on Example 3 at dx 0.25
    on a lattice, where eq. 57 is conservative; booked, the physical balance equals the
    discrete one. The dry images' own pairs are not zero: the test would fail without the
    junction booking."""
    sim = _ex3()
    s = sim.run(None)
    pb = sim.pb
    assert pb._junction is not None and len(pb._junction["a"]) > 0
    st = pb.state(sim.h_final.copy())
    pb._mirror(st, pb._H)
    dry = pb.mirror_copy & pb._seep_images
    unbooked = float(pb._image_exchange(st, dry).sum())
    b = s["water_balance"][-1]
    q_out = b["seepage_out"] / 1.0  # per day, roughly the last rate
    assert abs(unbooked) > 1e-3 * q_out, (unbooked, q_out)
    assert s["water_balance_error"] < 1e-7, s["water_balance_error"]
    assert abs(s["water_balance_error"] - s["water_balance_error_discrete"]) < 1e-8


def test_active_set_cycle_ends_the_step_and_keeps_the_held_sweep():
    """A seepage-face image that flips held -> free -> held within every step (measured on
    Example 3 at dx 0.125: three exit points did, and dt fell to 1e-5 day) ends the step at
    the repeat: two solves per step, the sweep with more held points kept, the step counted
    in the summary, the balance exact. Forced here: one image toggles at every set update."""
    sim = _ex3(dx=0.5, t_end=0.05)
    pb = sim.pb
    img = pb._fimg["downstream_face"]["img"]
    j = img[np.argmax(sim.p.x[img, 1])]  # the highest image of the face: dry, free
    calls = []

    def toggling(t, h, release=True):  # (the other images keep their state)
        held, value = pb.surface_snapshot()
        held[j] = not held[j]
        value[j] = 0.0
        pb.surface_restore((held, value))
        calls.append(t)
        return 1

    pb.update_surface = toggling
    s = sim.run(None)
    assert s["status"] == "completed"
    steps = s["steps"] + s["rejected_steps"]
    assert s["unsettled_steps"] == {"cycle": s["steps"]}, s["unsettled_steps"]
    # solve, change, solve, change back: the repeat ends every accepted step; a rejected
    # attempt makes at most as many (none when its first solve fails)
    assert 2 * s["steps"] <= len(calls) <= 2 * steps
    assert pb.face_held[j]  # the held variant was kept
    assert s["water_balance_error"] < 1e-8, s["water_balance_error"]


def test_junction_booking_same_on_1_2_4_ranks(tmp_path):
    """The junction pairs are found and booked collectively: the same heads and seepage
    outflow on 1, 2 and 4 ranks; on 4 ranks one rank owns no junction pair."""
    res = []
    for n in (1, 2, 4):
        out = tmp_path / f"r{n}.json"
        mpirun(n, [str(__import__("pathlib").Path(__file__).parent / "mpi_scripts"
                       / "junction.py"), str(out)], timeout=300)
        res.append(json.loads(out.read_text()))
    assert 0 in res[2]["owners"], res[2]["owners"]
    for r in res[1:]:
        np.testing.assert_allclose(r["h"], res[0]["h"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(r["seepage_out"], res[0]["seepage_out"], rtol=1e-8)
        assert r["balance"] < 1e-7


def test_dropped_petsc_objects_are_freed_during_a_run():
    """petsc4py (3.18) frees a dropped Vec or Mat only in PETSc.garbage_cleanup; the solvers
    call it on a fixed schedule. Measured before: the resident set of this explicit image
    run grew by 68 KB per step (184 MB over 2,700 steps), after: flat."""

    def rss_mib():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    sim = _ex3(dx=0.25, t_end=0.02, integrator="explicit")
    r0 = rss_mib()
    s = sim.run(None)
    grown = rss_mib() - r0
    assert s["steps"] > 800, s["steps"]
    assert grown < 15.0, f"resident set grew by {grown:.1f} MiB over {s['steps']} steps"



def _box_problem(k, dx, scheme="lian2021", layers=None):
    """A saturated unit box of lattice particles with permeability tensor ``k``, no gravity,
    every face impervious (bare, or ``layers`` on all four)."""
    from sphpetsc.problem import SeepageProblem

    sc = DomainScene(domain=Domain.rectangle(0.0, 0.0, 1.0, 1.0), particles=Lattice(spacing=dx),
                     boundaries={}, gravity=False,
                     layers={s: layers for s in ("left", "right", "top", "bottom")} if layers
                     else {}, initial=lambda x: np.zeros(len(x)), output_times=[1.0])
    sc.set_material("domain", Material(soil=None, k_sat=k, porosity=0.3, storage=1.0))
    return SeepageProblem(sc, scheme=scheme)


def _wall_flux(k, layers, dx, scheme="lian2021"):
    """The flux the SPH operator puts through the impervious left face of a unit box for the
    linear head H = a . x with (K a) . n = 0 there (a = (-k_xz, k_xx)): zero for an
    operator that acts with K itself. Per unit face length, relative to |K a| (the flux
    along the face)."""
    pb = _box_problem(k, dx, scheme, layers)
    K, x = pb.ksat[0], pb.p.x
    a = np.array([-K[0, 1], K[0, 0]])
    st = pb.state(x @ a)
    out = pb.p.global_vector()
    pb.divergence(st, out)
    strip = ~pb.mirror & (x[:, 0] < 0.25) & (x[:, 1] > 0.3) & (x[:, 1] < 0.7)
    return float((out.getArray()[strip] * pb.p.volume[strip]).sum() / 0.4
                 / np.linalg.norm(K @ a))


LATTICE_FOURTH_MOMENTS = (
    "on a lattice eqs. (39) and (52) reproduce the second derivatives only in the isotropic "
    "combination D^xx + D^zz: for H = xz with k_x = 0.4 k_z rotated by 30 deg the operator "
    "gives 0.861 (lian2021) and 0.870 (espanol-revenga) of 2 k_xz, for H = x^2 unrotated "
    "0.896 and 0.905 of 2 k_xx, at dx 0.05 and 0.025 alike (docs/examples.md, Example 6)")


@pytest.mark.parametrize("scheme", [
    "conservative", "consistent",
    pytest.param("lian2021", marks=pytest.mark.xfail(strict=True, reason=LATTICE_FOURTH_MOMENTS)),
    pytest.param("espanol-revenga",
                 marks=pytest.mark.xfail(strict=True, reason=LATTICE_FOURTH_MOMENTS)),
])
@pytest.mark.parametrize("angle", [0.0, 30.0])
def test_anisotropic_operator_is_exact_for_quadratic_heads(scheme, angle):
    """div(K grad H) of H = x_m x_n is K_mn + K_nm; the interior particles of a lattice must
    get it for an anisotropic K too (else the soil acts with another permeability)."""
    from sphpetsc.scene.materials import permeability_tensor

    K = permeability_tensor(0.4, 1.0, angle)
    pb = _box_problem(K, 0.05, scheme)
    x = pb.p.x
    inner = (x[:, 0] > 0.3) & (x[:, 0] < 0.7) & (x[:, 1] > 0.3) & (x[:, 1] < 0.7)
    out = pb.p.global_vector()
    for m, n in ((0, 0), (1, 1), (0, 1)):
        st = pb.state(x[:, m] * x[:, n] + 1.0)
        pb.divergence(st, out)
        np.testing.assert_allclose(out.getArray()[inner], K[m, n] + K[n, m], rtol=0,
                                   atol=1e-8 * np.abs(K).max())


def test_problem_warns_when_its_scheme_misses_an_anisotropic_tensor():
    """The set-up measures eq. (57) on quadratic heads for an anisotropic scene and says so
    when the scheme acts with another permeability; not for an exact scheme, nor for an
    isotropic soil."""
    from sphpetsc.scene.materials import permeability_tensor

    K = permeability_tensor(0.4, 1.0, 30.0)
    paper = _box_problem(K, 0.05, "lian2021")
    rep = paper.discretisation["anisotropic_consistency"]
    assert rep["particles_off"] > rep["particles_checked"] // 2
    assert 1e-2 < rep["median_error"] < 1.0
    assert any("misses div(K grad H)" in w and "conservative" in w for w in paper.warnings)
    exact = _box_problem(K, 0.05, "conservative")
    rep = exact.discretisation["anisotropic_consistency"]
    assert rep["particles_off"] == 0 and rep["median_error"] < 1e-8
    assert not any("misses div(K grad H)" in w for w in exact.warnings)
    iso = _box_problem(np.eye(2), 0.05, "lian2021")
    assert isinstance(iso.discretisation["anisotropic_consistency"], str)


ROTATED_WALL = ("rotated tensor (k_x = 0.4 k_z at 30 deg), lian2021: the operator acts with "
                "another permeability (test_anisotropic_operator_is_exact_for_quadratic_heads), "
                "so a head with (K grad H) . n = 0 still drives 3.6e-2 |K a| per unit length "
                "through a bare wall (normal images: 3.4e-1), the same at dx 0.1 / 0.05 / 0.025")


@pytest.mark.parametrize("k, layers", [
    pytest.param((1.0, 1.0, 30.0), None, id="isotropic-bare"),
    pytest.param((0.4, 1.0, 0.0), None, id="aligned-bare"),
    pytest.param((0.4, 1.0, 0.0), "reflected", id="aligned-images"),
    pytest.param((0.4, 1.0, 30.0), None, id="rotated-bare",
                 marks=pytest.mark.xfail(strict=True, reason=ROTATED_WALL)),
    pytest.param((0.4, 1.0, 30.0), "reflected", id="rotated-images",
                 marks=pytest.mark.xfail(strict=True, reason=ROTATED_WALL)),
])
def test_impervious_wall_imposes_the_conormal_no_flow(k, layers):
    """An impervious face must carry no water for a head whose co-normal flux
    (K grad H) . n vanishes on it; for an isotropic or axis-aligned K that is dH/dn = 0."""
    from sphpetsc.scene.materials import permeability_tensor

    K = permeability_tensor(*k)
    for dx in (0.1, 0.05):
        assert abs(_wall_flux(K, layers, dx)) < 1e-10


def test_conservative_scheme_wall_flux_vanishes_with_dx_for_a_rotated_tensor():
    """With the scheme that is exact for quadratics the rotated soil's wall flux of a
    co-normal-free head is a truncation error: it falls with dx (measured 9.7e-3, 3.3e-3,
    1.4e-3 at dx 0.1, 0.05, 0.025), where eq. (52)'s stays at 3.6e-2."""
    from sphpetsc.scene.materials import permeability_tensor

    K = permeability_tensor(0.4, 1.0, 30.0)
    f = [abs(_wall_flux(K, None, dx, "conservative")) for dx in (0.1, 0.05, 0.025)]
    assert f[0] < 2e-2 and f[1] < 0.5 * f[0] and f[2] < 0.6 * f[1]
