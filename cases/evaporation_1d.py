"""1D evaporation from a column over a water table: the paper's Example 1 (Section 5.1).

The column of cases/infiltration_1d.py (3 m Gardner soil, Table 3, water table at z = 0,
initially h = -z) with an evaporation flux q = -0.002 m/day at the top. The exact transient
solution is Srivastava & Yeh (1991); the Gardner steady state is reached after ~1.5 days.

Run::

    python -m sphpetsc cases/evaporation_1d.py -o out/evaporation_1d [--dx 0.02] [--t-end 5]
"""

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene.examples import EXAMPLE1_PARAMETERS, example1_column
from sphpetsc.time import make_solver


@parameters(**EXAMPLE1_PARAMETERS, q=Param("m/day", "flux at the top (< 0 evaporation)"))
def setup(dx: float = 0.02, t_end: float = 5.0, n_out: int = 10, q: float = -0.002,
          scheme: str = "lian2021"):
    """Evaporation q (m/day, negative) at the top; dx particle spacing (m); t_end in days."""
    scene = example1_column(q=q, dx=dx, t_end=t_end, n_out=n_out, name="evaporation_1d")
    return make_solver(scene, scheme=scheme)  # explicit by default; -seepage_integrator
