"""Hard case 7: a seepage face that switches on and then off again.

A 1 m × 1 m block of Table 1 Examples 2/3 soil (van Genuchten–Mualem, k_sat = 1 m/day) on an
impervious base, square lattice dx, boundary conditions on the real boundary particles:
left face H(t) = 0.2 + 0.6 sin(π t / T) for t < T, 0.2 after (the upstream level rises to
0.8 m and falls back); right face z <= 0.2 m: H = 0.2 m (tail water); right face above:
``SeepageFace()``. Initially hydrostatic, H = 0.2 m. The face is inactive at first, switches
on while the water table behind it is high, and off once the level has fallen back.

Bounds (maximum principle for H): 0.2 <= H <= 0.8 m (the face only removes water).
Diagnostics: the seepage outflow in each output interval (on, then off). Reference: the same
case with Newton at a tenth of dt_max (finer dt).

Run::

    python -m sphpetsc cases/hard_seepage_switch.py [--dx 0.025] [--period 1]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, run, table1_material, hard_parameters  # noqa: E402

from sphpetsc.sph.generators import generate  # noqa: E402
from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.scene import PrescribedHead, Scene, SeepageFace, equilibrium  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
H_LOW, H_PEAK, TAIL = 0.2, 0.8, 0.2
# TEST (dx = 0.2): every integrator in CI (measured: Picard 384 steps, modified Picard 470,
# Newton 207, explicit; modified Picard balance 9.9e-9). The stall recorded here before (Newton
# dt -> 3e-10 day) no longer occurs after the step-control fixes of sphpetsc.time.implicit.
TEST = dict(dx=0.2, period=1.0, t_end=2.0, n_out=4, dt_max=0.01)
FULL = dict(dx=0.1, period=1.0, t_end=2.0, n_out=8, dt_max=0.05)
INTEGRATORS = ALL
TEST_INTEGRATORS = ALL
FORCED_DT0 = 0.5
#: -snes_max_it 3 recovers too but takes 8005 steps (4671 rejections, 20 s): the forced failure
#: is the head-change acceptance test instead (-seepage_dh_max, see sphpetsc.time.implicit)
FORCED_MAX_IT = 50
FORCED_OPTIONS = {"seepage_dh_max": "0.1"}


def upstream_head(period):
    return lambda t: H_LOW + (H_PEAK - H_LOW) * np.sin(np.pi * t / period) if t < period \
        else H_LOW


def scene(*, dx=0.05, period=1.0, t_end=4.0, n_out=16, **_):
    # ---- Particles ----------------------------------------------------------------------------
    domain = Domain.rectangle(0.0, 0.0, 1.0, 1.0)
    pset = generate("lattice", domain, spacing=dx)
    sc = Scene.from_particles(pset, initial=equilibrium(H_LOW),
                              output_times=np.linspace(0, t_end, n_out + 1)[1:],
                              name="hard_seepage_switch", domain=domain)
    z = sc.points[:, 1]
    right = sc.boundaries["right"]
    sc.boundaries = {"upstream": sc.boundaries["left"],
                     "tail": right & (z <= TAIL), "face": right & (z > TAIL)}
    # ---- Soil ---------------------------------------------------------------------------------
    sc.set_material(0, table1_material("ex23", dim=2))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("upstream", PrescribedHead(H=upstream_head(period)))
    sc.add_condition("tail", PrescribedHead(H=TAIL))
    sc.add_condition("face", SeepageFace())
    return sc


@hard_parameters()
def setup(integrator="implicit", method="newton", dt0=1e-3, dt_max=None, cfl=0.1,
          dx=0.1, period=1.0, t_end=2.0, n_out=8, **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(dx=dx, period=period, t_end=t_end, n_out=n_out)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    z = sim.p.x[:, 1]
    return H_LOW - z, H_PEAK - z


def diagnostics(sim, s, params):
    out = np.diff([0.0] + [r["seepage_out"] for r in s["water_balance"]])
    return {"seepage_per_interval": out.tolist(),
            "switched_on": bool(out.max() > 0), "switched_off": bool(out[-1] <= 1e-12),
            "h_max_face": float(sim.h_final[sim.pb.bc[2][2]].max())}


def reference(params):
    """err(sim) = max |h - h_ref| (m), h_ref: Newton at dt_max/10 (same particles), as the
    other hard cases. Measured on TEST: it is 1.1e-4 m from the explicit leap-frog at half the
    CFL number (5.8e-5 at dt_max/20: first order in dt), in 5 s against 21 s."""
    dt_max = params.get("dt_max") or 0.01
    ref, _ = run(sys.modules[__name__], "implicit", "newton", {**params, "dt_max": dt_max / 10})
    href = ref.h_final.copy()
    err = lambda sim: float(np.abs(sim.h_final - href).max())  # noqa: E731
    err.what = "max |h − h_ref| (m); h_ref: Newton at dt_max/10"
    return err
