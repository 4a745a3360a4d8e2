"""Hard case 6: evaporation drying a column to h = -100 m at the surface.

A 1D column (1 m, Table 1 Example 4 soil, k_sat = 1 m/day) over a water table (bottom layers
H = 0), initially in equilibrium (h = -z). From t = 0 the top layers hold h = -100 m (an
atmosphere-controlled surface; k_r(-100) ≈ 1e-12): a steep suction front forms under the
surface and moves down.

Bounds (comparison principle): h ≡ 0 and h ≡ -100 are steady solutions bracketing the data,
so -100 <= h <= max(0, -z) (the layers below the water table hold h = -z > 0).
Reference: the same case with Newton at a 10× smaller dt_max.

Run::

    python -m sphpetsc cases/hard_evaporation.py [--dx 0.01] [--t-end 1]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, column_scene, run, table1_material, hard_parameters  # noqa: E402

from sphpetsc.scene import PrescribedHead, equilibrium  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
H_TOP = -100.0
TEST = dict(dx=0.05, length=1.0, t_end=0.2, n_out=1, dt_max=5e-3)
FULL = dict(dx=0.01, length=1.0, t_end=1.0, n_out=2, dt_max=2e-3)
INTEGRATORS = ALL[1:]  # explicit at dx = 0.01: ~2.8e6 steps (eq. 66, saturated base)
TEST_INTEGRATORS = ALL[1:]  # explicit: 22,600 steps, 18 s (bench only)
FORCED_DT0 = 0.2
FORCED_MAX_IT = 5


def scene(*, dx=0.02, length=1.0, t_end=1.0, n_out=2, **_):
    # ---- Particles / Soil -------------------------------------------------------------------
    sc = column_scene(length=length, dx=dx, material=table1_material("ex4", dim=1),
                      initial=equilibrium(0.0), output_times=np.linspace(0, t_end, n_out + 1)[1:],
                      name="hard_evaporation")
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("bottom_layers", PrescribedHead(H=0.0))
    sc.add_condition("top_layers", PrescribedHead(pressure_head=H_TOP))
    return sc


@hard_parameters()
def setup(integrator="implicit", method="newton", dt0=1e-5, dt_max=None, cfl=0.1,
          dx=0.01, length=1.0, t_end=1.0, n_out=2, **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(dx=dx, length=length, t_end=t_end, n_out=n_out)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    z = sim.p.x[:, 0]
    return np.full(len(z), H_TOP), np.maximum(0.0, -z)  # the water-table layers have h = -z


def diagnostics(sim, s, params):
    z, h = sim.p.x[:, 0], sim.h_final
    top = h[np.argmin(np.abs(z - params["length"]))]
    return {"h_top_particle": float(top),
            "water_lost": float(-s["water_balance"][-1]["storage_change"])}


def reference(params):
    """err(sim) = max |h - h_ref| over the soil (m), h_ref: Newton at dt_max/10."""
    ref, _ = run(sys.modules[__name__], "implicit", "newton",
                 {**params, "dt_max": params["dt_max"] / 10})
    href = ref.h_final.copy()
    err = lambda sim: float(np.abs(sim.h_final - href)[~sim.pb.fixed].max())  # noqa: E731
    err.what = "max |h − h_ref| (m); h_ref: Newton at dt_max/10"
    return err
