"""1D infiltration toward a water table: the paper's Example 1 (Section 5.1, Table 3, Fig. 12).

A 3 m soil column of Gardner soil (eq. 75) with the water table at the bottom (h = 0 at
z = 0), initially in equilibrium (h = -z). From t = 0 a flux q = 0.1 m/day enters at the top.
The exact transient solution is Srivastava & Yeh (1991); it tends to the Gardner steady state.

Run::

    python -m sphpetsc cases/infiltration_1d.py -o out/infiltration_1d [--dx 0.02] [--t-end 5]
        [-seepage_scheme lian2021|espanol-revenga|consistent]
"""

import numpy as np

from sphpetsc.materials import Material, storage_coefficient
from sphpetsc.seepage import ExplicitSolver, Flux, PrescribedHead, Scene
from sphpetsc.soils import from_name

# ---- Parameters (Table 3) ------------------------------------------------------------------
HEIGHT = 3.0  # m
K_SAT = 1.0  # m/day
ALPHA = 2.0  # 1/m
S_SAT, S_RES = 1.0, 0.23
POROSITY = 0.4
K_W, K_S = 2.0e6, 2.0e5  # kPa


def column_scene(*, q: float, dx: float, t_end: float, n_out: int, name: str) -> Scene:
    # ---- Particles: a uniform column, one particle every dx from z = 0 to z = HEIGHT, plus
    # three layers of prescribed-head boundary particles below the water table (Section 4a) -
    z = dx * np.arange(-3, int(round(HEIGHT / dx)) + 1)
    # ---- Soil ---------------------------------------------------------------------------------
    soil = from_name("gardner", S_sat=S_SAT, S_res=S_RES, alpha=ALPHA)
    material = Material(soil=soil, k_sat=K_SAT, porosity=POROSITY, dim=1, name="Table 3",
                        storage=storage_coefficient(K_W, K_S, POROSITY), k_unit="m/day")
    scene = Scene(points=z[:, None], volumes=dx, h=1.3 * dx, name=name,
                  boundaries={"water_table": z <= 0.5 * dx, "top": z >= HEIGHT - 0.5 * dx},
                  initial=lambda x: -x[:, -1],
                  output_times=np.linspace(0, t_end, n_out + 1)[1:])
    scene.set_material(0, material)
    # ---- Boundary conditions --------------------------------------------------------------------
    scene.add_condition("water_table", PrescribedHead(H=0.0))  # h = 0 at z = 0
    scene.add_condition("top", Flux(q=q, ponding=True))
    return scene


def setup(dx: float = 0.02, t_end: float = 5.0, n_out: int = 10, q: float = 0.1,
          scheme: str = "lian2021"):
    """Infiltration q (m/day) into the column; dx particle spacing (m); t_end in days."""
    # ---- Solver ---------------------------------------------------------------------------------
    return ExplicitSolver(column_scene(q=q, dx=dx, t_end=t_end, n_out=n_out,
                                       name="infiltration_1d"), scheme=scheme)
