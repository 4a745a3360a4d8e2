"""Ponding on a dry 10 m box: the hard unsaturated scene of the linear-solver study (issue 10).

A 10 m x 10 m box of Table 1 Example 4 soil (van Genuchten-Mualem, alpha = 2.24 1/m,
n = 2.286, k_sat = 1 m/day), initially in equilibrium with a water table at its base
(h = -z: 10 m of suction at the top, relative permeability 1e-5 there). From t = 0 the top is
ponded (h = 0, a prescribed head), the base holds the water table (H = 0); the sides are
impervious. The first steps carry a sharp wetting front into soil whose conductivity spans
five orders of magnitude: the Newton Jacobian is strongly non-symmetric and badly scaled, the
case on which GMRES with GAMG needed 10,085 iterations for one (failed) step at 9e4
particles. A DomainScene: the same file runs from 10^3 to 10^6 and more particles.

Run::

    python -m sphpetsc cases/ponded_box.py --dx 0.0333 -seepage_integrator implicit \\
        -seepage_dt0 1e-3 -seepage_dt_max 1e-3 --t-end 0.005 [-snes_monitor -ksp_converged_reason]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene import DomainScene, Lattice, PrescribedHead, equilibrium, on
from sphpetsc.scene.geometry import Domain
from sphpetsc.scene.materials import Material, storage_coefficient
from sphpetsc.scene.soils import from_name
from sphpetsc.time import make_solver

# ---- Parameters (Table 1, Example 4) ------------------------------------------------------------
SIZE = 10.0  # m
SOIL = dict(S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0)
POROSITY = 0.36


def scene(*, dx: float, t_end: float, n_out: int) -> DomainScene:
    """The scene (see the module docstring)."""
    # ---- Particles ----------------------------------------------------------------------------
    domain = Domain.rectangle(0.0, 0.0, SIZE, SIZE)
    sc = DomainScene(domain=domain, particles=Lattice(spacing=dx), name="ponded_box",
                     boundaries={"top": on("top"), "base": on("bottom") & ~on("top")},
                     initial=equilibrium(0.0),
                     output_times=np.linspace(0.0, t_end, n_out + 1)[1:])
    # ---- Soil ---------------------------------------------------------------------------------
    # water compressibility only (a stiff skeleton): C_l = 1.8e-6 1/m, so the saturated rows
    # are almost purely elliptic while the dry rows are dominated by C/dt
    storage = storage_coefficient(2.0e6, np.inf, POROSITY)
    sc.set_material("domain", Material(soil=from_name("van_genuchten_mualem", **SOIL),
                                       k_sat=1.0, porosity=POROSITY, storage=storage, dim=2,
                                       name="Table 1, Example 4"))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("top", PrescribedHead(pressure_head=0.0))  # ponded
    sc.add_condition("base", PrescribedHead(H=0.0))  # the water table
    return sc


@parameters(
    dx=Param("m", "lattice spacing", gt=0, le=1.0),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
)
def setup(dx: float = 0.1, t_end: float = 0.01, n_out: int = 1):
    # ---- Solver ---------------------------------------------------------------------------------
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out), integrator="implicit",
                       dt0=1e-3, dt_max=1e-3)
