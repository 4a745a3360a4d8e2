"""The Muskat dam of Example 2 as a 3D slab: the 2D dam extruded along y (issue 14).

The scene of ``cases/muskat_dam.py`` (lattice ``dx``, the same soil, heads, seepage faces and
crest) copied to ``rows`` rows of ``dx`` along y, with impervious front and back faces (three
rows of mirror particles each, eq. 74; ``sphpetsc.scene.extrude``). Its heads do not depend on
y, so exit height and discharge per unit width are the 2D dam's up to the 3D kernel's
discretisation: measured at dx 0.18 m to 2 days, exit 2.2102 against 2.2154 m and outflow per
unit width 0.85 % below (tests/test_3d.py). Implicit Newton by default: the explicit step of
eq. (66) falls with dx² and a 3D set holds ``rows`` times the particles.

Run::

    mpiexec -n 2 python -m sphpetsc cases/muskat_dam_3d.py -o out/muskat3d [--dx 0.09]
        [--rows 4] [--t-end 5]

and open out/muskat3d/run.xdmf in ParaView (a Contour of h = 0 is the phreatic surface).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import muskat_dam  # noqa: E402

from sphpetsc.app.params import Param, parameters  # noqa: E402
from sphpetsc.scene.extrude import extrude  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402


@parameters(
    dx=Param("m", "particle spacing (also along y)", gt=0, le=0.4),
    rows=Param("", "rows of particles along y (>= 3)", ge=3, integer=True),
    t_end=Param("day", "simulated time", gt=0),
    out_every=Param("day", "interval between outputs", gt=0),
)
def setup(dx: float = 0.09, rows: int = 4, t_end: float = 5.0, out_every: float = 1.0):
    """Spacing ``dx`` (m), ``rows`` along y, ``t_end`` and output interval ``out_every``
    (days)."""
    # ---- Particles, soil, boundary conditions: the 2D scene, extruded --------------------------
    scene = extrude(muskat_dam.muskat_scene(dx=dx, t_end=t_end, out_every=out_every),
                    spacing=dx, n=rows, name="muskat_dam_3d")
    # ---- Solver ---------------------------------------------------------------------------------
    # -seepage_integrator explicit for the paper's leap-frog; -seepage_method, -ts_type as ever
    return make_solver(scene, integrator="implicit", method="newton")
