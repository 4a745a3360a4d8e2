"""Transient 3D infiltration into a dry Gardner box with an exact solution (Tracy 2006, 3D).

The 15.24 m cube of ``cases/tracy_2d.py``'s soil (Gardner, alpha = 0.328 1/m, theta_r =
0.15, theta_s = 0.45, K_s = 0.864 m/day, rigid), dry at h_r = -15.24 m. From t = 0 the top
face holds h = ln(e^(alpha h_r) + (1 - e^(alpha h_r)) sin(pi x / a) sin(pi y / b)) / alpha
(saturated at its centre), the other five faces h = h_r. ``bench/tracy2006.py`` (``head3d``)
evaluates the series solution; it is checked there against the 3D equation itself
(``check3d``: the residual of central differences falls 4x per halving of their step).

A lattice box (``sphpetsc.scene.box``) with reflected-head images across all six faces, so
every head acts at its face. Implicit Newton with Crank-Nicolson and error-controlled steps.

Run::

    mpiexec -n 2 python -m sphpetsc cases/tracy_3d.py -o out/tracy3d [--dx 0.762]
        [--t-end 0.5]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene import PrescribedHead
from sphpetsc.scene.box import box
from sphpetsc.scene.materials import Material
from sphpetsc.scene.soils import from_name
from sphpetsc.sph.generators import lloyd_box
from sphpetsc.time import make_solver

# ---- Parameters (Tracy 2006, as in bench/tracy2006.py) ---------------------------------------
SIDE = 15.24  # m: a = b = L
ALPHA = 0.328  # 1/m
H_R = -15.24  # m
THETA_R, THETA_S = 0.15, 0.45
K_SAT = 0.864  # m/day

__all__ = ["scene", "setup", "top_head"]


def top_head(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The pressure head held on the top face z = SIDE (m)."""
    e_r = np.exp(ALPHA * H_R)
    s = np.sin(np.pi * np.asarray(x) / SIDE) * np.sin(np.pi * np.asarray(y) / SIDE)
    return np.log(e_r + (1.0 - e_r) * np.maximum(s, 0.0)) / ALPHA


def scene(*, dx: float = 0.762, t_end: float = 0.5, n_out: int = 1, particles: str = "lattice",
          seed: int = 0):
    """The cube, spacing ``dx``; ``n_out`` outputs to ``t_end``; ``particles`` "lattice" or
    "lloyd" (as many centroidal Voronoi particles as the lattice has, 15 Lloyd iterations)."""
    # ---- Particles: a lattice (or Lloyd) cube, reflected images beyond every face (top first:
    # the edge and corner images of the top hold its head, equal to h_r at its edges) ---------
    faces = {f: "reflected" for f in ("top", "left", "right", "front", "back", "bottom")}
    kw = {}
    if particles == "lloyd":
        n = int(round(SIDE / dx)) ** 3
        x, v, _ = lloyd_box(n, (SIDE, SIDE, SIDE), iterations=15, seed=seed)
        kw = {"points": x, "volumes": v}
    sc = box((SIDE, SIDE, SIDE), dx, faces=faces, name="tracy_3d",
             initial=lambda x: np.full(len(x), H_R),
             output_times=np.linspace(0.0, t_end, n_out + 1)[1:], **kw)
    # ---- Soil -------------------------------------------------------------------------------------
    soil = from_name("gardner", S_sat=1.0, S_res=THETA_R / THETA_S, alpha=ALPHA)
    sc.set_material(0, Material(soil=soil, k_sat=K_SAT, porosity=THETA_S, storage=0.0, dim=3,
                                k_unit="m/day", name="Tracy (2006) Gardner soil"))
    # ---- Boundary conditions: heads at every face -----------------------------------------------
    for f in ("left", "right", "front", "back", "bottom"):
        sc.add_condition(f"{f}_layers", PrescribedHead(pressure_head=H_R))
    sc.add_condition("top_layers",
                     PrescribedHead(pressure_head=lambda t, x: top_head(x[:, 0], x[:, 1])))
    return sc


@parameters(
    dx=Param("m", "particle spacing", gt=0, le=3.0),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    particles=Param("", "particle set", choices=("lattice", "lloyd")),
)
def setup(dx: float = 0.762, t_end: float = 0.5, n_out: int = 1, particles: str = "lattice"):
    """Spacing ``dx`` (m), ``t_end`` (day), ``n_out`` outputs, ``particles``."""
    # ---- Solver: implicit Newton, Crank-Nicolson, error-controlled steps (command line wins) --
    return make_solver(scene(dx=dx, t_end=t_end, n_out=n_out, particles=particles),
                       integrator="implicit", method="newton", theta=0.5, rtol=1e-2)
