"""Hard case 3: a 10⁹ permeability contrast — clay core between permeable shells (Example 5).

A small 2D dam 0 <= x <= 8 m, 0 <= z <= 3 m on an impervious base, with a clay core
3.5 <= x <= 4.5 m (k_sat = 1e-9 m/s) between shells of k_sat = 1 m/s (the Example 5 values;
times in seconds), Table 1 Example 5 soil (g_a = 0.224 1/m, g_n = 2.286, S_res = 0.02,
g_l = 0), C_l = 2.093e-2 1/m. Multi-resolution Voronoi particles (Fig. 8 generator, 15 Lloyd
iterations), finer in the core. Boundary conditions on the real boundary particles:
upstream face z <= 2.5 m: H = 2.5 m; downstream face z <= 0.5 m: H = 0.5 m; downstream face
above: seepage face. Initially hydrostatic with the water table at z = 0.5 m.

Bounds (maximum principle for H): 0.5 <= H <= 2.5 m. Reference: with the core practically
impervious (leakage ~1e-9 m/s) the shells reach hydrostatic equilibrium, H = 2.5 m upstream
and 0.5 m downstream; the error is max |H - H_exact| over shell particles at t_end.

Run::

    python -m sphpetsc cases/hard_contrast_dam.py [--n-core 250 --n-shell 600] [--t-end 20]
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import IMPLICIT, table1_material, hard_parameters  # noqa: E402

from sphpetsc.sph.generators import generate  # noqa: E402
from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.scene import PrescribedHead, Scene, SeepageFace, equilibrium  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
L, HEIGHT, CORE = 8.0, 3.0, (3.5, 4.5)
H_UP, H_DOWN = 2.5, 0.5
K_CORE, K_SHELL = 1e-9, 1.0  # m/s
TEST = dict(n_core=200, n_shell=500, t_end=20.0, n_out=1, dt0=1e-2)
FULL = dict(n_core=800, n_shell=2000, t_end=40.0, n_out=2, dt0=1e-2)
#: the explicit run (eq. 66 dt ~1e-4 s) only to t = 0.5 s: stability, not the steady state
EXPLICIT = dict(t_end=0.5)
INTEGRATORS = [("explicit", None), *IMPLICIT]
#: bench-only rows with other operators: (integrator, method, PETSc options, label). Eq. (39)
#: is conservative and monotone; "conservative" is conservative and exact for quadratics but
#: has negative pair conductances (sphpetsc.sph.conservative)
EXTRA = [("implicit", "modified-picard", {"seepage_scheme": "espanol-revenga"},
          "modified-picard, eq. 39"),
         ("implicit", "modified-picard", {"seepage_scheme": "conservative"},
          "modified-picard, conservative")]
TEST_INTEGRATORS = INTEGRATORS
FORCED_DT0 = 20.0
#: the Newton iteration count of the first step does not fall with dt (the boundary heads jump
#: at t = 0), so the forced failure is the head-change acceptance test (-seepage_dh_max): the
#: oversized first step changes h by more than that and is cut until it does not
FORCED_MAX_IT = 50
FORCED_OPTIONS = {"seepage_dh_max": "1.6"}  # FULL: dh 1.53 m at dt 5e-3 s


@lru_cache(maxsize=4)
def particles(n_core: int, n_shell: int, seed: int = 0):
    domain = Domain.rectangle(
        0.0, 0.0, L, HEIGHT,
        regions={"core": [(CORE[0], 0), (CORE[1], 0), (CORE[1], HEIGHT), (CORE[0], HEIGHT)],
                 "shell": [(0, 0), (L, 0), (L, HEIGHT), (0, HEIGHT)]},
        boundaries={"upstream": [(0.0, H_UP), (0.0, 0.0)],
                    "downstream_pool": [(L, 0.0), (L, H_DOWN)],
                    "downstream_face": [(L, H_DOWN), (L, HEIGHT)]})
    return generate("multires", domain, counts={"core": n_core, "shell": n_shell}, seed=seed,
                    max_iter=15, transition=0.0)


def scene(*, n_core=200, n_shell=500, t_end=20.0, n_out=1, seed=0, **_):
    # ---- Particles ----------------------------------------------------------------------------
    pset = particles(n_core, n_shell, seed)
    sc = Scene.from_particles(pset, initial=equilibrium(H_DOWN),
                              output_times=np.linspace(0, t_end, n_out + 1)[1:],
                              name="hard_contrast_dam",
                              domain=Domain.rectangle(0.0, 0.0, L, HEIGHT))
    # keep the masks disjoint: the pool wins over the face at the corner particle
    sc.boundaries["downstream_face"] &= ~sc.boundaries["downstream_pool"]
    # ---- Soil ---------------------------------------------------------------------------------
    sc.set_material("core", table1_material("ex5", k_sat=K_CORE, dim=2, k_unit="m/s",
                                            name="clay core"))
    sc.set_material("shell", table1_material("ex5", k_sat=K_SHELL, dim=2, k_unit="m/s",
                                             name="shell"))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("upstream", PrescribedHead(H=H_UP))
    sc.add_condition("downstream_pool", PrescribedHead(H=H_DOWN))
    sc.add_condition("downstream_face", SeepageFace())
    return sc


@hard_parameters()
def setup(integrator="implicit", method="newton", dt0=1e-2, dt_max=None, cfl=0.1,
          n_core=800, n_shell=2000, t_end=40.0, n_out=2, seed=0, **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(n_core=n_core, n_shell=n_shell, t_end=t_end, n_out=n_out, seed=seed)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    z = sim.p.x[:, 1]
    return H_DOWN - z, H_UP - z


def diagnostics(sim, s, params):
    x = sim.p.x
    core = (x[:, 0] > CORE[0]) & (x[:, 0] < CORE[1])
    return {"particles": len(x), "core_particles": int(core.sum()),
            "h_ratio": float(sim.p.h.max() / sim.p.h.min())}


def reference(params):
    """err(sim) = max |H - H_exact| over shell particles (H_exact 2.5 m up-, 0.5 m downstream)."""
    def err(sim):
        x = sim.p.x
        H = sim.h_final + x[:, 1]
        up, down = x[:, 0] < CORE[0], x[:, 0] > CORE[1]
        return float(max(np.abs(H[up] - H_UP).max(), np.abs(H[down] - H_DOWN).max()))
    err.what = "max |H − H_steady| on the shells (m)"
    return err
