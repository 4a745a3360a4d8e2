"""Short versions of the paper's Examples 3 and 4 (issue 12, deliverable 7) against the
independent references written for them (bench/example3_fv.py, bench/trapezoid_fe.py):
physics that could fail, at a few hundred to 1,500 particles and seconds of run time.

The bounds are the errors measured at these spacings (docstrings of cases/
nonhomogeneous_dam.py and cases/trapezoid_dam.py) with a margin; they guard against
regressions, the refinement study is the bench's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))

from sphpetsc.analysis.postprocess import (discharge_through_section,  # noqa: E402
                                           seepage_exit_height)
from sphpetsc.io.reader import load  # noqa: E402
from sphpetsc.time import ImplicitSolver  # noqa: E402


def _reference(name: str) -> dict:
    """The ``quantity,value,uncertainty`` block of a reference CSV."""
    out = {}
    for line in (ROOT / "tests" / "data" / "reference" / name).read_text().splitlines():
        if line.startswith("#") or line.startswith("quantity"):
            continue
        if line.startswith("x,"):
            break
        k, v, u = line.split(",")
        out[k] = (float(v), float(u))
    return out


def _example3(dx: float):
    """Example 3 on a lattice at ``dx`` (images, Newton, 40 days, the case's k_r smoothing):
    the summary, Q through x = 1.25 / 3.75 m, the exit height, and the FV reference."""
    import nonhomogeneous_dam as M

    sim = ImplicitSolver(M.scene(dx=dx, t_end=40.0, n_out=1), method="newton", dt0=1e-4)
    s = sim.run(None)
    pb, p = sim.pb, sim.p
    st = pb.state(sim.h_final.copy())
    pb._mirror(st, pb._H)
    q = pb.discharge(st)
    soil = ~pb.mirror
    Q = [discharge_through_section(p.x[soil], q[soil], p.volume[soil], x=x) for x in (1.25, 3.75)]
    ex = seepage_exit_height(p.x[soil], sim.h_final[soil], x_face=M.LENGTH, tol=0.75 * dx)
    ref = _reference("example3_fv.csv")
    return s, Q, ex, ref["Q_up"][0], ref["z_exit_bracket"][0]


def test_example3_discharge_is_continuous_across_the_interface():
    """Example 3 at dx 0.25 m (800 soil particles): the discharge through x = 1.25 m
    (k = 1 m/day) and x = 3.75 m (k = 10 m/day) agrees to 0.1 % (measured 0.015 %), lies
    within 6 % of the FV reference (measured +5.0 %: the arithmetic mean smears the interface
    over the kernel support, a first-order error), the exit point lies between the tail water
    and the crest and within 0.25 m of the reference (measured +0.20 m), and the balance is
    closed (junction pairs booked)."""
    import nonhomogeneous_dam as M

    s, Q, ex, q_ref, z_ref = _example3(0.25)
    assert abs(Q[0] - Q[1]) < 1e-3 * Q[0], Q
    assert abs(Q[0] - q_ref) < 0.06 * q_ref, (Q, q_ref)
    assert M.H2 < ex < M.HEIGHT
    assert abs(ex - z_ref) < 0.25, (ex, z_ref)
    assert s["water_balance_error"] < 1e-7


def test_example3_harmonic_interface_mean_removes_most_of_the_interface_error():
    """``-seepage_interface_mean harmonic`` (the pair's k_sat across the x = 2.5 m interface
    is 2 k1 k2 / (k1 + k2), not their mean): at dx 0.25 m the discharge error against the FV
    reference falls from +5.0 % to -1.2 % (measured; bound 2 %) and the exit error from
    +0.20 to +0.09 m (bound 0.15 m), sections still agree, the balance still closes."""
    from petsc4py import PETSc
    import nonhomogeneous_dam as M

    opts = PETSc.Options()
    opts["seepage_interface_mean"] = "harmonic"
    try:
        s, Q, ex, q_ref, z_ref = _example3(0.25)
    finally:
        del opts["seepage_interface_mean"]
    assert s["interface_mean"] == "harmonic"
    assert abs(Q[0] - Q[1]) < 1e-3 * Q[0], Q
    assert abs(Q[0] - q_ref) < 0.02 * q_ref, (Q, q_ref)
    assert M.H2 < ex < M.HEIGHT and abs(ex - z_ref) < 0.15, (ex, z_ref)
    assert s["water_balance_error"] < 1e-7


def test_example3_runs_at_the_papers_spacing_without_collapsing_dt():
    """Example 3 at the paper's dx 0.125 m (3,200 soil particles) to 40 days. Before the k_r
    smoothing, the cycle test and the re-solve retry (docs/nonlinear.md) Newton stalled near
    t = 0.7 day with dt ~1e-5 day (720 of 1,888 steps rejected); measured now: 160 steps,
    none rejected, Q +2.57 % of the FV reference (half the error at dx 0.25: first order),
    exit +0.064 m."""
    s, Q, ex, q_ref, z_ref = _example3(0.125)
    assert s["status"] == "completed" and s["t_final"] == 40.0
    assert s["steps"] < 400 and s["rejected_steps"] < 20, (s["steps"], s["rejected_steps"])
    assert abs(Q[0] - Q[1]) < 1e-3 * Q[0], Q
    assert abs(Q[0] - q_ref) < 0.03 * q_ref, (Q, q_ref)
    assert abs(ex - z_ref) < 0.1, (ex, z_ref)
    assert s["water_balance_error"] < 1e-7


@pytest.mark.parametrize("particles, q_tol, z_tol", [("lattice", 0.02, 0.1),
                                                     ("voronoi", 0.01, 0.25)])
def test_example4_exit_point_lies_on_the_downstream_slope(particles, q_tol, z_tol):
    """Example 4 at dx 0.3 m (about 1,550 particles, the paper's size; tagged faces, Newton,
    300 days): the discharge through x = 12 m within 2 % (lattice, measured +1.6 %) and 1 %
    (WVT, measured +0.70 %) of the FE reference, the exit point on the downstream slope above
    the tail water and within 0.1 m (lattice, measured +0.047 m) and 0.25 m (WVT, measured
    +0.19 m) of the reference z = 3.134 m, the balance within 1e-3."""
    import trapezoid_dam as M

    sim = ImplicitSolver(M.scene(particles=particles, dx=0.3, t_end=300.0, n_out=1),
                         method="newton", dt0=1e-4)
    s = sim.run(None)
    pb, p = sim.pb, sim.p
    x, h = p.x, sim.h_final
    q = pb.discharge(pb.state(h.copy()))
    Q = discharge_through_section(x, q, p.volume, x=12.0)
    ref = _reference("trapezoid_fe.csv")
    assert abs(Q - ref["Q"][0]) < q_tol * ref["Q"][0], (Q, ref["Q"])
    on_slope = ((24.0 - x[:, 0] - x[:, 1]) / np.sqrt(2.0) < 0.75 * 0.3) & (x[:, 1] > M.H2)
    wet = on_slope & (h >= -1e-4)
    z_exit = float(x[wet, 1].max())
    assert M.H2 < z_exit < 10.0
    assert abs(z_exit - ref["z_exit"][0]) < z_tol, (z_exit, ref["z_exit"])
    assert s["water_balance_error"] < 1e-3


def _exit_on_slope(x, h, V, a, b, z_min):
    """The highest wet particle (h >= -1 mm) within 0.75 sqrt(V) of the slope a-b, above
    ``z_min``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = (b - a) / np.linalg.norm(b - a)
    on = (np.abs((x - a) @ np.array([t[1], -t[0]])) < 0.75 * np.sqrt(V)) & (x[:, 1] > z_min)
    wet = on & (h >= -1e-3)
    return float(x[wet, 1].max()) if wet.any() else float("nan")


def test_example5_embankment_reaches_a_closed_steady_state():
    """Example 5 with a tenth of the paper's particles (782, multi-resolution WVT; the
    conservative Espanol-Revenga scheme), from the dry start to 2e6 s: steady (storage rate
    0), balance closed (measured 5.8e-10), the discharge through three sections between the
    core and the exit agrees to 5 % (measured 3.79 / 3.74 / 3.83 m^2/s), the water that
    enters leaves by the face and the spring (measured 4.99 = 0.76 + 4.23 m^2/s), and the exit
    point lies on the downstream slope between the spring level 142 m and the crest
    (measured 142.85 m)."""
    import embankment_dam as M
    from sphpetsc.time import make_solver

    sim = make_solver(M.scene(scale=0.1, t_end=2e6), integrator="implicit", method="newton",
                      dt0=1.0, scheme="espanol-revenga")
    s = sim.run(None)
    pb, p = sim.pb, sim.p
    x, h = p.x, sim.h_final
    q = pb.discharge(pb.state(h.copy()))
    Q = [discharge_through_section(x, q, p.volume, x=xs) for xs in (365.0, 420.0, 450.0)]
    assert s["status"] == "completed" and s["storage_rate_rel"] < 1e-4, s["storage_rate_rel"]
    assert s["water_balance_error"] < 1e-8
    assert max(Q) - min(Q) < 0.05 * np.mean(Q), Q
    b1, b0 = s["water_balance"][-1], s["water_balance"][-2]
    rate = {k: (b1[k] - b0[k]) / (b1["time"] - b0["time"])
            for k in ("boundary_in", "seepage_out", "spring_out")}
    assert rate["seepage_out"] > 0 and rate["spring_out"] > 0, rate
    assert abs(rate["boundary_in"] - rate["seepage_out"] - rate["spring_out"]) \
        < 1e-6 * rate["boundary_in"], rate
    z = _exit_on_slope(x, h, p.volume, M.OUTLINE[3], M.OUTLINE[4], M.H_SPRING - 1.0)
    assert M.H_SPRING < z < M.Z_CREST, z


def _example6(variant, outdir):
    import rainfall_slope as M

    sim = ImplicitSolver(M.scene(variant=variant, dx=0.05, n_out=120), method="newton",
                         dt0=1e-2, scheme="conservative")  # the case's scheme
    s = sim.run(str(outdir))
    r = load(outdir)
    x = r.points
    base = x[:, 1] < 0.75 * 0.05
    Sr = np.array([r.field("Sr", t)[base] for t in r.times])
    rise = (Sr - Sr[0]).max(axis=1)
    k = int(np.flatnonzero(rise >= 0.05)[0])  # the front: a base particle's S_r up by 0.05
    front = r.times[k - 1] + (0.05 - rise[k - 1]) / (rise[k] - rise[k - 1]) * (
        r.times[k] - r.times[k - 1])
    return s, sim, float(front), outdir


@pytest.fixture(scope="module")
def example6(tmp_path_factory):
    return {v: _example6(v, tmp_path_factory.mktemp(v))
            for v in ("isotropic", "anisotropic", "rotated")}


def test_example6_rain_enters_and_the_front_reaches_the_base(example6):
    """Example 6 at dx 0.05 m (332 particles, 120 min): the rain booked is exactly
    q x 0.6 m x 120 min, the balance is closed, no water has left by 120 min, and the wetting
    front reaches the base between 45 and 80 min (measured 59.5 min; 61.4 at the paper's
    0.02 m; the paper: about 65 min)."""
    import rainfall_slope as M

    s, _sim, front, _out = example6["isotropic"]
    b = s["water_balance"][-1]
    assert abs(b["flux_in"] - M.RAIN * 0.6 * M.T_END) < 1e-12
    assert s["water_balance_error"] < 1e-9
    assert b["seepage_out"] == 0.0
    assert 45.0 < front < 80.0, front


def test_example6_anisotropy_speeds_the_vertical_front(example6):
    """With k_x = 0.4 k_z (k_z unchanged) less water spreads sideways and the front reaches
    the base earlier: the paper's 60 against 65 min; measured at dx 0.05 m 57.2 against
    59.5 min."""
    t_iso, t_aniso = example6["isotropic"][2], example6["anisotropic"][2]
    assert t_aniso < t_iso - 1.0, (t_aniso, t_iso)


def test_example6_probes_follow_the_independent_fe_solution(example6):
    """Pore pressure at the 15 monitoring points against bench/rainfall_slope_fe.py (P1 FE,
    0.005 m mesh), interpolated from the particles (linear weighted least squares over 2 dx,
    bench/examples.py): RMS over the probes and the 121 minutes below 0.35 kPa and the front
    within 4.5 min of the FE one, with the case's conservative scheme (measured at dx 0.05 m:
    RMS 0.24 isotropic, 0.29 anisotropic, 0.31 rotated; front -2.4, -3.3, -4.0 min). The
    paper's eq. (52) fails the rotated soil here (RMS 0.49 kPa, front -5.0 min): on a lattice
    it acts with another permeability for an anisotropic K (docs/examples.md)."""
    sys.path.insert(0, str(ROOT / "bench"))
    import examples as E

    for variant in ("isotropic", "anisotropic", "rotated"):
        ref = E.ex6_reference(variant)
        m = E.ex6_metrics(load(example6[variant][3]), 0.05)
        _mx, rms, _per = E.compare(m, ref)
        assert rms < 0.35, (variant, rms)
        assert abs(m["front"] - ref["summary"]["t_front_bottom_min"]) < 4.5, (variant, m["front"])
