"""Evaporation with a drying limit (HYDRUS's hCritA): the column of ``column_vg.py``.

The same 3 m van Genuchten column over a water table (h = -z initially, h = 0 at the base);
from t = 0 a potential evaporation of 0.002 m/day leaves through the surface while the soil
can supply it; when it cannot, the surface holds at h_min = -1000 m and the actual
evaporation falls below the potential one. The switch is posed at the face itself
(docs/boundaries.md): ``summary.json`` reports the face state under ``surface``, and the water
balance books the potential flux as ``flux_in`` and the unmet part as ``runoff`` (< 0), so
``flux_in - runoff`` is the water that actually left.

The independent finite-volume reference (``bench/richards_fv.py``, arithmetic-mean K) puts
the switch at 0.39 / 0.23 / 0.18 day on 300 / 1200 / 4800 cells (it converges slowly: the dry
surface layer is thinner than any of them) and the actual evaporation at 2 days at 0.18 of
the potential one.

Run::

    python -m sphpetsc cases/column_evaporation.py -o out/column_evaporation [--dx 0.01]
        [--t-end 2] [--h-min -1000]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from column_vg import scene  # noqa: E402

from sphpetsc.app.params import Param, parameters  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402


@parameters(
    dx=Param("m", "cell size", gt=0, le=0.3),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    q=Param("m/day", "potential surface flux (< 0: evaporation)", lt=0),
    h_min=Param("m", "the surface's drying limit", lt=0),
)
def setup(dx: float = 0.01, t_end: float = 2.0, n_out: int = 20, q: float = -0.002,
          h_min: float = -1000.0):
    # ---- Solver ---------------------------------------------------------------------------------
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out, q=q, h_min=h_min,
                             name="column_evaporation"),
                       integrator="implicit", method="newton", dt0=1e-4, dt_max=0.02)
