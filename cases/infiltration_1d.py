"""1D infiltration toward a water table: the paper's Example 1 (Section 5.1, Table 3, Fig. 12).

A 3 m column of Gardner soil (eq. 75) with the water table at the bottom (h = 0 at z = 0),
initially in equilibrium (h = -z). From t = 0 a flux q = 0.1 m/day enters at the top. The
exact transient solution is Srivastava & Yeh (1991); it tends to the Gardner steady state.
Particles: every dx from z = 0 to 3 m, three prescribed-head layers below z = 0.

Run::

    python -m sphpetsc cases/infiltration_1d.py -o out/infiltration_1d [--dx 0.02] [--t-end 5]
        [--scheme lian2021|espanol-revenga|consistent] [-seepage_cfl 0.1]
        [-seepage_integrator implicit -seepage_method newton|picard|modified-picard
         -snes_monitor -ksp_type cg -pc_type gamg]
"""

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene.examples import EXAMPLE1_PARAMETERS, example1_column
from sphpetsc.time import make_solver


@parameters(**EXAMPLE1_PARAMETERS, q=Param("m/day", "flux at the top (> 0 infiltration)"))
def setup(dx: float = 0.02, t_end: float = 5.0, n_out: int = 10, q: float = 0.1,
          scheme: str = "lian2021"):
    """Infiltration q (m/day) into the column; dx particle spacing (m); t_end in days."""
    scene = example1_column(q=q, dx=dx, t_end=t_end, n_out=n_out, name="infiltration_1d")
    return make_solver(scene, scheme=scheme)  # explicit by default; -seepage_integrator
