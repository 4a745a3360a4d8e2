"""A HYDRUS-1D-style column: infiltration into van Genuchten soil over a water table.

A 3 m column of van Genuchten-Mualem soil (alpha = 2.24 1/m, n = 2.286, K_s = 1 m/day,
theta_s = 0.36, theta_r = 0.0072 (S_res = 0.02), l = 0: the Table 1 Example 4 soil), initially
in equilibrium with the water table, h = -z. From t = 0 a flux q = 0.1 m/day enters at the
surface (ponding if the soil cannot take it); h = 0 at the base (``--bottom head``) or free
drainage (``--bottom free``). The column is cells of dx that tile [0, 3 m], the conditions
acting at the faces through reflected images (``sphpetsc.scene.column``, docs/boundaries.md).

Independent reference: ``bench/richards_fv.py`` (cell-centred finite volumes, 2400 cells);
``bench/hydrus_style.py`` measures accuracy against it and what it costs.

Run::

    python -m sphpetsc cases/column_vg.py -o out/column_vg [--dx 0.02] [--t-end 2]
        [--q 0.1] [--bottom head|free] [-seepage_theta 0.5] [-seepage_dt_max 0.05]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene import Flux, FreeDrainage, PrescribedHead, column
from sphpetsc.scene.materials import Material
from sphpetsc.scene.soils import from_name
from sphpetsc.time import make_solver

# ---- Soil (Table 1, Example 4) ----------------------------------------------------------------
SOIL = dict(S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0)
POROSITY, K_SAT = 0.36, 1.0  # -, m/day
HEIGHT = 3.0  # m

__all__ = ["scene", "setup", "material"]


def material(storage: float = 0.0) -> Material:
    """The column's soil (rigid by default, as HYDRUS's Ss = 0)."""
    return Material(soil=from_name("van_genuchten_mualem", **SOIL), k_sat=K_SAT,
                    porosity=POROSITY, storage=storage, dim=1, k_unit="m/day",
                    name="Table 1 Example 4 soil")


def scene(*, dx: float = 0.02, t_end: float = 2.0, n_out: int = 4, q: float = 0.1,
          bottom: str = "head", h_min: float | None = None, name: str = "column_vg"):
    """The column (module docstring); ``h_min`` adds a drying limit to the surface flux."""
    # ---- Boundary conditions -------------------------------------------------------------------
    base = PrescribedHead(pressure_head=0.0) if bottom == "head" else FreeDrainage()
    top = Flux(q=q, ponding=True, h_max=0.0, h_min=h_min)
    # ---- Particles ------------------------------------------------------------------------------
    return column(height=HEIGHT, dx=dx, material=material(), top=top, bottom=base,
                  initial=lambda x: -x[:, -1], name=name,
                  output_times=np.linspace(0.0, t_end, n_out + 1)[1:],
                  probes={"surface": [HEIGHT - 0.5 * dx], "mid": [HEIGHT / 2]})


@parameters(
    dx=Param("m", "cell size", gt=0, le=0.3),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    q=Param("m/day", "surface flux (> 0 infiltration, < 0 evaporation)"),
    bottom=Param("", "base condition", choices=("head", "free")),
)
def setup(dx: float = 0.02, t_end: float = 2.0, n_out: int = 4, q: float = 0.1,
          bottom: str = "head"):
    # ---- Solver ---------------------------------------------------------------------------------
    # implicit Newton (HYDRUS's choice of an implicit step); -seepage_theta 0.5 for
    # Crank-Nicolson, -seepage_dt_max to bound the step
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out, q=q, bottom=bottom),
                       integrator="implicit", method="newton", dt0=1e-3)
