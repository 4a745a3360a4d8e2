"""Ponded infiltration into dry soil over free drainage: a steep wetting front.

A 1 m column of the Table 1 Example 4 van Genuchten soil (``column_vg.py``) at h = -10 m
(k_r = 2e-7: the front is a near-shock) under a ponded surface, h = 0 at the face from t = 0,
with free drainage (unit gradient) at the base. The conditions act at the faces through
reflected images (docs/boundaries.md). ``bench/hydrus_style.py`` measures it against an
independent finite-volume solution.

Run::

    python -m sphpetsc cases/column_ponded_dry.py -o out/column_ponded_dry [--dx 0.01]
        [--t-end 0.2] [-seepage_theta 0.5]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from column_vg import material  # noqa: E402

from sphpetsc.app.params import Param, parameters  # noqa: E402
from sphpetsc.scene import FreeDrainage, PrescribedHead, column  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

H0 = -10.0  # m, initial pressure head
HEIGHT = 1.0  # m


def scene(*, dx: float = 0.01, t_end: float = 0.2, n_out: int = 2):
    # ---- Particles, soil, boundary conditions -------------------------------------------------
    # a specific storage of 1e-5 1/m: the cells under the ponded surface saturate
    return column(height=HEIGHT, dx=dx, material=material(storage=1e-5),
                  name="column_ponded_dry",
                  top=PrescribedHead(pressure_head=0.0), bottom=FreeDrainage(),
                  initial=lambda x: H0 + 0.0 * x[:, -1],
                  output_times=np.linspace(0.0, t_end, n_out + 1)[1:])


@parameters(
    dx=Param("m", "cell size", gt=0, le=0.1),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
)
def setup(dx: float = 0.01, t_end: float = 0.2, n_out: int = 2):
    # ---- Solver ---------------------------------------------------------------------------------
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out), integrator="implicit",
                       method="newton", dt0=1e-6)
