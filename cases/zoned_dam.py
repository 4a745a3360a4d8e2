"""A zoned embankment dam to steady state: the large heterogeneous dam of issue 10.

Until the paper's Example 5 exists (issue 12) this is the scene for large runs: a trapezoidal
embankment 40 m long at the base and 10 m high, crest 16 <= x <= 22 m, upstream slope 1:1.6,
downstream slope 1:1.8, on an impervious foundation. A central clay core (trapezoid, base
16.5 <= x <= 23.5 m, top 18.5 <= x <= 20.5 m at z = 10 m) has k_sat = 0.01 m/day, the
shells 1 m/day (a 100x contrast); both are Table 1 Example 5 soil (van Genuchten-Mualem,
g_a = 0.224 1/m, g_n = 2.286, S_res = 0.02, g_l = 0, porosity 0.3). Boundary conditions
(Section 4):

* upstream slope below the reservoir level (8.5 m): prescribed total head H = 8.5 m (4a);
* upstream slope above it, crest and downstream slope: seepage face h <= 0 (4c, eq. 71);
* base: impervious (4d).

Initially the reservoir has just been filled against a dam drained to a water table at
z = 0.5 m (h = 0.5 - z): the first filling. The run goes to ``t_end`` days; the steady
state is reached when the storage no longer changes (the summary's water balance shows the
inflow equal to the seepage outflow). A DomainScene: every rank generates its own
particles, so the same file runs from 10^3 to 4*10^6 particles and more.

Run::

    mpiexec -n 2 python -m sphpetsc cases/zoned_dam.py -o out/zoned_dam --dx 0.05 \\
        [--t-end 400] [-pc_type hypre] [-seepage_progress 30]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene import DomainScene, Lattice, PrescribedHead, SeepageFace, above, below, on
from sphpetsc.scene.geometry import Domain
from sphpetsc.scene.materials import Material, skeleton_bulk_modulus, storage_coefficient
from sphpetsc.scene.soils import from_name
from sphpetsc.time import make_solver

# ---- Geometry (m) ---------------------------------------------------------------------------
BASE, HEIGHT = 40.0, 10.0
CREST = (16.0, 22.0)
CORE_BASE, CORE_TOP = (16.5, 23.5), (18.5, 20.5)
RESERVOIR = 8.5
WATER_TABLE0 = 0.5
# ---- Materials (Table 1, Example 5 soil) ----------------------------------------------------
SOIL = dict(S_sat=1.0, S_res=0.02, g_a=0.224, g_n=2.286, g_l=0.0)
POROSITY = 0.3
K_SHELL, K_CORE = 1.0, 0.01  # m/day
K_W, E = 2.0e6, 1.0e4  # kPa: water, skeleton Young's modulus (a compacted fill)

__all__ = ["scene", "setup", "dam_domain"]


def dam_domain() -> Domain:
    """The embankment with regions ``core``, ``shell`` and boundary segments ``upstream``,
    ``crest``, ``downstream``, ``base``."""
    outline = [(0.0, 0.0), (BASE, 0.0), (CREST[1], HEIGHT), (CREST[0], HEIGHT)]
    core = [(CORE_BASE[0], 0.0), (CORE_BASE[1], 0.0), (CORE_TOP[1], HEIGHT),
            (CORE_TOP[0], HEIGHT)]
    return Domain(outline, regions={"core": core, "shell": outline},
                  boundaries={"base": [(0.0, 0.0), (BASE, 0.0)],
                              "downstream": [(BASE, 0.0), (CREST[1], HEIGHT)],
                              "crest": [(CREST[1], HEIGHT), (CREST[0], HEIGHT)],
                              "upstream": [(CREST[0], HEIGHT), (0.0, 0.0)]})


def scene(*, dx: float = 0.1, t_end: float = 400.0, n_out: int = 20) -> DomainScene:
    """The scene (see the module docstring); ``n_out`` outputs evenly spaced to ``t_end``."""
    # ---- Particles ------------------------------------------------------------------------
    domain = dam_domain()
    up = on("upstream") & ~on("base")
    sc = DomainScene(
        domain=domain, particles=Lattice(spacing=dx), name="zoned_dam",
        boundaries={"reservoir": up & below(RESERVOIR),
                    "upstream_dry": up & above(RESERVOIR),
                    "crest": on("crest") & ~on("upstream") & ~on("downstream"),
                    "downstream": on("downstream") & ~on("base")},
        initial=lambda x: WATER_TABLE0 - x[:, 1],
        output_times=np.linspace(0.0, t_end, n_out + 1)[1:])
    # ---- Soil ---------------------------------------------------------------------------------
    soil = from_name("van_genuchten_mualem", **SOIL)
    storage = storage_coefficient(K_W, skeleton_bulk_modulus(E, 1.0 / 3.0), POROSITY)
    for region, k in (("core", K_CORE), ("shell", K_SHELL)):
        sc.set_material(region, Material(soil=soil, k_sat=k, porosity=POROSITY,
                                         storage=storage, dim=2, k_unit="m/day",
                                         name=f"{region}, Table 1 Example 5 soil"))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("reservoir", PrescribedHead(H=RESERVOIR))
    for face in ("upstream_dry", "crest", "downstream"):
        sc.add_condition(face, SeepageFace(h_max=0.0))
    return sc


@parameters(
    dx=Param("m", "lattice spacing", gt=0, le=1.0),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
)
def setup(dx: float = 0.1, t_end: float = 400.0, n_out: int = 20):
    # ---- Solver ---------------------------------------------------------------------------------
    # implicit Newton by default (a dam to steady state; the explicit step of eq. 66 would be
    # ~1e-5 day here); -pc_type/-ksp_type/-snes_* choose the solvers. The first step scales
    # with dx^2 (the time a wetting front takes to cross a particle): from the dry start a
    # fixed 1e-3 day made the first Newton Jacobian advection-dominated at the flooded face
    # (hypre: 927 GMRES iterations at dx 0.025 against 6 with dt0 = 1e-5)
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out), integrator="implicit",
                       method="newton", dt0=1e-3 * min(1.0, (dx / 0.1) ** 2))
