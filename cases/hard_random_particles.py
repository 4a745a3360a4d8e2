"""Hard case 5: highly disordered, unrelaxed random particles (``generate("random")``).

A 0.5 m × 1 m box of Table 1 Examples 2/3 soil (van Genuchten–Mualem, k_sat = 1 m/day) on
``n`` uniformly random points (no Lloyd relaxation, Voronoi volumes, global h = 1.3 √V_max),
initially in equilibrium with a water table at the base (h = -z). Boundary conditions on the
tagged real particles: bottom H = 0 (h = -z), top ponded h = 0; the sides are impervious.
The flow is 1D (vertical).

Bounds (comparison principle): h = -z (the initial equilibrium) and h ≡ 0 are steady
solutions bracketing the data, so -z <= h <= 0. Reference: the 1D column (dx = 0.01 m, Newton,
fine dt) with the same conditions; the error is that of the infiltrated volume (what the
particle disorder costs: eq. 57 is not consistent on unrelaxed sets).

Run::

    python -m sphpetsc cases/hard_random_particles.py [--n 2000] [--t-end 0.2]
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, column_scene, run, table1_material, hard_parameters  # noqa: E402

from sphpetsc.sph.generators import generate  # noqa: E402
from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.scene import PrescribedHead, Scene, equilibrium  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
WIDTH, HEIGHT = 0.5, 1.0
TEST = dict(n=300, t_end=0.1, n_out=1, dt_max=2e-3)
FULL = dict(n=1000, t_end=0.2, n_out=2, dt_max=1e-3)
INTEGRATORS = ALL
TEST_INTEGRATORS = [ALL[0], ALL[3]]  # Picard 26 s, modified Picard 8 s: bench only
#: bench-only rows with other operators (integrator, method, PETSc options, label): eq. (39)
#: is monotone and conservative but not consistent; "conservative" is consistent and
#: conservative but not monotone (sphpetsc.sph.conservative)
EXTRA = [("implicit", "newton", {"seepage_scheme": "espanol-revenga"}, "newton, eq. 39"),
         ("implicit", "newton", {"seepage_scheme": "conservative"}, "newton, conservative")]
FORCED_DT0 = 0.1
FORCED_MAX_IT = 5


@lru_cache(maxsize=4)
def particles(n: int, seed: int = 0):
    return generate("random", Domain.rectangle(0.0, 0.0, WIDTH, HEIGHT), n=n, seed=seed)


def scene(*, n=300, t_end=0.1, n_out=1, seed=0, **_):
    # ---- Particles ----------------------------------------------------------------------------
    pset = particles(n, seed)
    sc = Scene.from_particles(pset, initial=equilibrium(0.0),
                              output_times=np.linspace(0, t_end, n_out + 1)[1:],
                              name="hard_random_particles",
                              domain=Domain.rectangle(0.0, 0.0, WIDTH, HEIGHT))
    sc.boundaries["top"] &= ~sc.boundaries["bottom"]
    # ---- Soil ---------------------------------------------------------------------------------
    sc.set_material(0, table1_material("ex23", dim=2))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    sc.add_condition("top", PrescribedHead(pressure_head=0.0))
    return sc


@hard_parameters()
def setup(integrator="implicit", method="newton", dt0=1e-4, dt_max=None, cfl=0.1,
          n=1000, t_end=0.2, n_out=2, seed=0, **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(n=n, t_end=t_end, n_out=n_out, seed=seed)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    z = sim.p.x[:, 1]
    return -z, np.zeros(len(z))


def diagnostics(sim, s, params):
    from sphpetsc.sph.generators import quality
    try:
        q = quality(particles(params.get("n", 300))).as_dict()
    except Exception:  # quality() is a diagnostic only
        q = {}
    return {"particles": len(sim.h_final),
            **{k: v for k, v in q.items() if isinstance(v, float)}}


class _Column:
    """The 1D reference column (module-level so the runner can build it like a case)."""

    @staticmethod
    def setup(integrator="implicit", method="newton", t_end=0.1, n_out=1, dt_max=None, **_):
        sc = column_scene(length=HEIGHT, dx=0.01, material=table1_material("ex23", dim=1),
                          initial=equilibrium(0.0),
                          output_times=np.linspace(0, t_end, n_out + 1)[1:],
                          name="hard_random_particles_1d")
        sc.add_condition("bottom_layers", PrescribedHead(H=0.0))
        sc.add_condition("top_layers", PrescribedHead(pressure_head=0.0))
        return make_solver(sc, integrator=integrator, method=method, dt0=1e-5, dt_max=dt_max)


def reference(params):
    """err(sim) = relative error of the infiltrated volume per unit width vs the 1D column.

    (max |h - h_1D(z)| is ~0.47 m for every integrator: the tagged top particles that hold
    h = 0 lie up to 0.75 √V below z = 1, which shifts the steep front; the integral measure is
    what the disorder changes.) The pointwise value is in ``err.pointwise(sim)``.
    """
    ref, s_ref = run(_Column, "implicit", "newton", {**params, "dt_max": params["dt_max"] / 10})
    z1, h1 = ref.p.x[:, 0], ref.h_final.copy()
    inflow_1d = s_ref["water_balance"][-1]["storage_change"]

    def err(sim):
        s = sim.summary["water_balance"][-1]["storage_change"] / WIDTH
        return abs(s - inflow_1d) / abs(inflow_1d)

    def pointwise(sim):
        free = ~sim.pb.fixed
        return float(np.abs(sim.h_final[free] - np.interp(sim.p.x[free, 1], z1, h1)).max())
    err.pointwise = pointwise
    err.what = "|ΔS − ΔS_1D| / ΔS_1D (infiltrated volume); 1D column dx = 0.01 m, Newton"
    return err
