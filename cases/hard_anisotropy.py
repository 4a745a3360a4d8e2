"""Hard case 4: strong, rotated anisotropy (k_x/k_y = 100, principal axes at 30°, k_xy ≠ 0).

A 1 m × 1 m square of Table 1 Example 4 soil (van Genuchten–Mualem) with
k_sat = R(30°) diag(1, 0.01) R(30°)^T m/day (k_xx 0.7525, k_yy 0.2575, k_xy 0.4287), square
lattice dx (plus three layers of boundary particles on every side). Initially h0 = -1 m; the
layers hold h = 0 (H = z) from t = 0, so the soil wets from all four sides.

Bounds (comparison principle for the continuous problem): h ≡ 0 and h ≡ -1 are steady
solutions in a homogeneous soil with gravity, so -1 <= h <= 0. The SPH operator of a rotated
tensor is not monotone (no discrete maximum principle is guaranteed): the measured overshoot
is reported and the tolerance stated in the test. Reference: the same case with Newton at a
10× smaller dt_max; the exact steady state is h ≡ 0 (H = z is linear).

Run::

    python -m sphpetsc cases/hard_anisotropy.py [--dx 0.025] [--t-end 0.1]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, run, table1_material, hard_parameters  # noqa: E402

from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.scene.materials import permeability_tensor  # noqa: E402
from sphpetsc.scene import PrescribedHead, Scene, constant  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
RATIO, ANGLE = 100.0, 30.0
TEST = dict(dx=0.1, t_end=0.05, n_out=1, dt_max=2.5e-3)
FULL = dict(dx=0.05, t_end=0.1, n_out=2, dt_max=1e-3)
INTEGRATORS = ALL
TEST_INTEGRATORS = ALL
FORCED_DT0 = 0.05
FORCED_MAX_IT = 5


def scene(*, dx=0.05, t_end=0.1, n_out=2, **_):
    # ---- Particles ----------------------------------------------------------------------------
    n = int(round(1.0 / dx))
    i = np.arange(-3, n + 3)
    X, Z = np.meshgrid((i + 0.5) * dx, (i + 0.5) * dx, indexing="ij")
    pts = np.column_stack([X.ravel(), Z.ravel()])
    inside = np.all((pts > 0) & (pts < 1), axis=1)
    sc = Scene(points=pts, volumes=dx * dx, h=1.3 * dx, name="hard_anisotropy",
               domain=Domain.rectangle(0.0, 0.0, 1.0, 1.0),
               boundaries={"layers": ~inside}, initial=constant(-1.0),
               output_times=np.linspace(0, t_end, n_out + 1)[1:])
    # ---- Soil ---------------------------------------------------------------------------------
    k = permeability_tensor(1.0, 1.0 / RATIO, ANGLE)
    sc.set_material(0, table1_material("ex4", k_sat=k, dim=2, name="anisotropic Ex. 4"))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("layers", PrescribedHead(pressure_head=0.0))
    return sc


@hard_parameters()
def setup(integrator="implicit", method="newton", dt0=1e-4, dt_max=None, cfl=0.1,
          dx=0.05, t_end=0.1, n_out=2, **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(dx=dx, t_end=t_end, n_out=n_out)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    n = len(sim.h_final)
    return np.full(n, -1.0), np.zeros(n)


def diagnostics(sim, s, params):
    return {"h_mean": float(sim.h_final[~sim.pb.fixed].mean())}


def reference(params):
    """err(sim) = max |h - h_ref| (m), h_ref: Newton at dt_max/10 (same particles)."""
    ref, _ = run(sys.modules[__name__], "implicit", "newton",
                 {**params, "dt_max": params["dt_max"] / 10})
    href = ref.h_final.copy()
    err = lambda sim: float(np.abs(sim.h_final - href).max())  # noqa: E731
    err.what = "max |h − h_ref| (m); h_ref: Newton at dt_max/10"
    return err
