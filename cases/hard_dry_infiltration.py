"""Hard case 1: ponded infiltration into very dry soil (steep wetting front).

A 1D column (length ``length`` m) of the Table 1 Example 4 soil (van Genuchten–Mualem,
g_a = 2.24 1/m, g_n = 2.286, S_res = 0.02, g_l = 0 as Table 1 gives, n = 0.36, k_sat = 1 m/day,
C_l = 2.093e-2 1/m) is initially at h0 = -10 m (k_r(-10) = 2e-7: the front is a near-shock).
From t = 0 the top is ponded, h = 0 (prescribed on three boundary-particle layers above the
top particle); the bottom layers keep h = -10 m (the front does not reach them).

Bounds (comparison principle): h ≡ 0 and h ≡ -10 are steady solutions of the homogeneous
column with gravity, and initial/boundary data lie between them, so -10 <= h <= 0.
Reference: the same case with Newton at a 10× smaller dt_max (``reference``).

Run::

    python -m sphpetsc cases/hard_dry_infiltration.py [--dx 0.01] [--t-end 0.2]
        [-seepage_integrator implicit -seepage_method modified-picard]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, column_scene, run, table1_material, hard_parameters  # noqa: E402

from sphpetsc.scene import PrescribedHead, constant  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
H0 = -10.0  # m, initial pressure head
TEST = dict(dx=0.05, length=0.6, t_end=0.02, n_out=2, dt_max=5e-4)
FULL = dict(dx=0.02, length=1.0, t_end=0.1, n_out=2, dt_max=2e-4)
INTEGRATORS = ALL
TEST_INTEGRATORS = ALL
FORCED_DT0 = 0.05  # day: first step 100× the working dt


def scene(*, dx=0.02, length=1.0, t_end=0.2, n_out=4, g_l=0.0, **_):
    # ---- Particles / Soil -------------------------------------------------------------------
    mat = table1_material("ex4", g_l=g_l, dim=1)
    sc = column_scene(length=length, dx=dx, material=mat, initial=constant(H0),
                      output_times=np.linspace(0, t_end, n_out + 1)[1:],
                      name="hard_dry_infiltration")
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("top_layers", PrescribedHead(pressure_head=0.0))
    sc.add_condition("bottom_layers", PrescribedHead(pressure_head=H0))
    return sc


@hard_parameters()
def setup(integrator="implicit", method="modified-picard", dt0=None, dt_max=None, cfl=0.1,
          dx=0.02, length=1.0, t_end=0.1, n_out=2, g_l=0.0, **_):
    # ---- Solver -------------------------------------------------------------------------------
    sc = scene(dx=dx, length=length, t_end=t_end, n_out=n_out, g_l=g_l)
    t_end = sc.output_times[-1]
    return make_solver(sc, integrator=integrator, method=method,
                       dt0=dt0 if dt0 is not None else 1e-6 * t_end / 0.02,
                       dt_max=dt_max, cfl=cfl)


def bounds(sim, params):
    n = len(sim.h_final)
    return np.full(n, H0), np.zeros(n)


def front_position(sim, level=-5.0):
    """Depth below the top where h first drops below ``level`` (linear interpolation)."""
    z, h = sim.p.x[:, 0], sim.h_final
    o = np.argsort(-z)
    z, h = z[o], h[o]
    i = np.flatnonzero(h < level)[0]
    return float(z[0] - (z[i - 1] + (z[i] - z[i - 1]) * (h[i - 1] - level) / (h[i - 1] - h[i])))


def diagnostics(sim, s, params):
    return {"front_depth": front_position(sim)}


def reference(params):
    """Newton with dt_max / 10: err(sim) = |front depth - reference front depth| (m).

    The front is a near-shock, so max |h - h_ref| (several m for a one-particle shift) says
    little; the depth of the h = -5 m level is what a finer dt converges.
    """
    p = {**params, "dt_max": params["dt_max"] / 10}
    ref, _ = run(sys.modules[__name__], "implicit", "newton", p)
    zf = front_position(ref)
    err = lambda sim: abs(front_position(sim) - zf)  # noqa: E731
    err.front = zf
    err.what = "|front depth − reference| (m); reference: Newton at dt_max/10"
    return err
