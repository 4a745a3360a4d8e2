"""Hard case 2: a column filling from below until fully saturated (tiny saturated storage).

A 1D column (length ``length`` m, Table 1 Example 4 soil, k_sat = 1 m/day) starts in
equilibrium with a water table 0.5 m below its base (h = -0.5 - z: unsaturated
throughout). From t = 0 the bottom layers hold a total
head H_b = 1.2 m (above the top); the top particle is a seepage face (h <= 0), inactive until the
water table reaches it. Once saturated, C̃ = C_l: the Table 1 value 2.093e-2 1/m
(``storage="table1"``, K_s = E) or water compressibility alone, 1.77e-6 1/m
(``storage="water"``). The explicit step, eq. (66), collapses to C_l ħ²/k_sat: ``dt_ratio``
is eq. (66) at t = 0 over eq. (66) at the end.

Bounds (maximum principle for H): -0.5 - tol <= H <= H_b + tol (initial H = -0.5, boundary H_b; the
seepage face only removes water). Exact steady state (saturated, uniform k):
H = H_b + (L - H_b) z / L, i.e. h = H_b - (H_b - L) z / L - z, with the seepage face active.

Run::

    python -m sphpetsc cases/hard_saturation.py [--storage water] [--t-end 3]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import (  # noqa: E402
    C_TABLE1, C_WATER, IMPLICIT, column_scene, hard_parameters, table1_material)

from sphpetsc.scene import PrescribedHead, SeepageFace, equilibrium  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
H_B = 1.2  # m, bottom total head (the column is 1 m high)
WT0 = -0.5  # m, initial water table (below the column)
# Picard and modified Picard need > 4 SNES its per step, so their dt never grows from dt0
# (see docs/hard-cases.md): dt0 is set to a workable step instead of a cautious one.
TEST = dict(dx=0.05, length=1.0, t_end=1.5, n_out=1, storage="table1", dt0=5e-3)
FULL = dict(dx=0.02, length=1.0, t_end=3.0, n_out=3, storage="table1", dt0=2e-3)
FULL_WATER = dict(FULL, storage="water")
INTEGRATORS = IMPLICIT  # explicit: t_end / explicit_dt_saturated steps (table notes)
TEST_INTEGRATORS = IMPLICIT  # explicit: ~1.7e5 steps at dx = 0.05 (bench only)
FORCED_DT0 = 1.0  # day
#: the Newton iteration count of the first step does not fall with dt (the boundary heads jump
#: at t = 0), so the forced failure is the head-change acceptance test (-seepage_dh_max): the
#: oversized first step changes h by more than that and is cut until it does not
FORCED_MAX_IT = 50
FORCED_OPTIONS = {"seepage_dh_max": "0.5"}
STORAGE = {"table1": C_TABLE1, "water": C_WATER}


def scene(*, dx=0.02, length=1.0, t_end=3.0, n_out=6, storage="table1", **_):
    # ---- Particles / Soil -------------------------------------------------------------------
    mat = table1_material("ex4", dim=1, storage=STORAGE[storage])
    sc = column_scene(length=length, dx=dx, material=mat, initial=equilibrium(WT0),
                      output_times=np.linspace(0, t_end, n_out + 1)[1:],
                      name="hard_saturation", top_layers=False)
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("bottom_layers", PrescribedHead(H=H_B))
    sc.add_condition("top", SeepageFace())
    return sc


@hard_parameters()
def setup(integrator="implicit", method="modified-picard", dt0=1e-4, dt_max=None, cfl=0.1,
          dx=0.02, length=1.0, t_end=3.0, n_out=3, storage="table1", **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(dx=dx, length=length, t_end=t_end, n_out=n_out, storage=storage)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    z = sim.p.x[:, 0]
    return WT0 - z, H_B - z


def exact_steady(z, length):
    return H_B - (H_B - length) * z / length - z


def diagnostics(sim, s, params):
    pb = sim.pb
    h0 = pb.scene.initial(sim.p.x)
    pb.fixed_values(0.0, h0)
    dt0 = pb.stable_dt(h0, 0.1)
    dt1 = pb.stable_dt(sim.h_final.copy(), 0.1)
    sat = float(np.mean(sim.h_final[~pb.fixed] > -1e-3))
    return {"dt_ratio": dt0 / dt1, "explicit_dt_saturated": dt1, "saturated_fraction": sat,
            "seepage_out": s["water_balance"][-1]["seepage_out"]}


def reference(params):
    """err(sim) = max |h - exact steady| over the soil particles (m)."""
    def err(sim):
        z = sim.p.x[:, 0]
        soil = (z >= 0) & (z <= params["length"])
        return float(np.abs(sim.h_final - exact_steady(z, params["length"]))[soil].max())
    err.what = "max |h − exact steady| (m)"
    return err
