"""Rainfall infiltration into an anisotropic slope: the paper's Example 6 (Section 5.6).

Geometry (issue 12): the soil tank (0, 0)-(1.3, 0)-(1.3, 0.2)-(0.6, 0.8)-(0, 0.8) m, a
horizontal top 0.6 m wide, a slope falling 0.6 m over 0.7 m to a vertical toe face 0.2 m
high. Soil of Table 1, Example 6 (van Genuchten-Mualem, k_sat = 0.047 m/min, S_res = 0.0623,
g_a = 3.73 1/m, g_n = 1.96, g_l = 2.25, porosity 0.6, C_l from K_w = 2e6 kPa and
K_s = E = 1000 kPa: 3.927e-3 1/m). Time in minutes. Boundary conditions (Section 4, Fig. 24):

* top z = 0.8 m, 0 <= x <= 0.6 m: rain, an inflow flux q = 0.003 m/min (4b, eq. 69), held
  at h <= 0 should it ever pond, on the particles of the top row with x <= 0.6 m (each takes
  q sqrt(V): on the lattice exactly 0.6 q);
* the slope and the toe face x = 1.3 m, z <= 0.2 m: seepage face h <= 0 (4c, eq. 71);
* left x = 0 and base z = 0: impervious (4d).

Initially a uniform pore pressure of -8 kPa (h = -8/9.81 m). 120 minutes.

Three soils (``--variant``): ``isotropic`` (k = 0.047 m/min); ``anisotropic``,
k_x = 0.4 k_z with k_z = 0.047 m/min (the paper's k_x = 0.4 k_y, y vertical); ``rotated``,
the same principal values with the k_x direction turned 30 degrees counter-clockwise from
the x axis (k_xz = (k_x - k_z) sin 30 cos 30 = -0.00916 m/min, which the paper does not
show).

Monitoring points (pore pressure in kPa, written to ``probes.csv`` at every output, the
value of the particle nearest to the point): No. 1-5 at x = 0.10 m and No. 6-10 at
x = 0.35 m, both at z = 0.05, 0.20, 0.40, 0.60, 0.75 m; No. 11 (0.80, 0.05), No. 12
(0.80, 0.30), No. 13 (1.05, 0.05), No. 14 (1.05, 0.20), No. 15 (0.55, 0.75).

Particles: a square lattice of cell centres at ``dx`` (0.02 m: 2,065 particles; the paper
used 2,050 on a lattice of the same spacing) or as many Lloyd-relaxed Voronoi particles.
The conditions sit on the particles within 0.75 dx of each face, the paper's layout.

Reference: ``bench/rainfall_slope_fe.py``, an independent P1 finite-element solution of this
tank (0.005 m mesh); ``bench/examples.py`` compares the two (docs/examples.md). Measured (lattice
0.02 m, the conservative scheme, Newton + backward Euler, default ``-seepage_rtol 1e-2``,
1 rank; pore pressure interpolated to the points; front: a base particle's S_r up by 0.05):

===========  =============  ================  ===================  =======  =====
soil         front [min]    FE front [min]    max / RMS dp [kPa]   steps    wall
===========  =============  ================  ===================  =======  =====
isotropic    61.4           61.9              0.79 / 0.09          317      10 s
anisotropic  59.5           60.4              1.53 / 0.11          306      14 s
rotated      67.3           68.6              1.13 / 0.12          269      14 s
===========  =============  ================  ===================  =======  =====

No water leaves by 120 min in either solution; the balance closes to 1e-12. The errors fall
with dx (isotropic 1.84 / 0.79 / 0.36 kPa, rotated 1.88 / 1.13 / 0.57 kPa at 0.04 / 0.02 /
0.01 m).

Scheme (``--scheme``, default ``conservative``): the symmetric pair weights that are exact
for quadratic heads (sphpetsc/sph/conservative.py). The paper's eq. (52) (``lian2021``) acts
on a lattice with another permeability for an anisotropic soil: its direction factor
integrates to the exact second derivatives only in the isotropic combination (the lattice's
fourth moments), so div(K grad H) of H = xz comes out at 0.861 of the exact value for the
rotated soil, and that soil does not converge (3.94 / 4.09 / 4.10 kPa at 0.04 / 0.02 /
0.01 m); the anisotropic one is off by 2.33 kPa at 0.02 m. The run warns when its scheme
misses an anisotropic tensor.

Run::

    mpiexec -n 2 python -m sphpetsc cases/rainfall_slope.py -o out/ex6 [--variant anisotropic]
        [--dx 0.02] [--particles voronoi] [-seepage_progress 10]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.errors import InputError
from sphpetsc.scene import DomainScene, Flux, Lattice, SeepageFace, Voronoi, on, where
from sphpetsc.scene.geometry import Domain
from sphpetsc.scene.materials import (GAMMA_W, Material, permeability_tensor,
                                      skeleton_bulk_modulus, storage_coefficient)
from sphpetsc.scene.soils import from_name
from sphpetsc.sph.operators import SECOND_DERIVATIVE_SCHEMES
from sphpetsc.time import make_solver

# ---- Geometry and parameters (Section 5.6, Table 1 Example 6) -------------------------------
OUTLINE = [(0.0, 0.0), (1.3, 0.0), (1.3, 0.2), (0.6, 0.8), (0.0, 0.8)]  # m
AREA = 1.3 * 0.2 + 0.6 * 0.6 + 0.5 * 0.7 * 0.6  # m^2
RAIN = 0.003  # m/min on the top surface
P0 = -8.0  # kPa: initial pore pressure
K_SAT = 0.047  # m/min
ANISOTROPY = 0.4  # k_x / k_z
ROTATION = 30.0  # degrees, the rotated variant
SOIL = dict(S_sat=1.0, S_res=0.0623, g_a=3.73, g_n=1.96, g_l=2.25)
POROSITY = 0.6
K_W, E = 2.0e6, 1000.0  # kPa
T_END = 120.0  # min
VARIANTS = ("isotropic", "anisotropic", "rotated")
#: monitoring points No. 1-15 (Fig. 24), m
PROBES = {f"No{i + 1}": p for i, p in enumerate(
    [(0.10, z) for z in (0.05, 0.20, 0.40, 0.60, 0.75)]
    + [(0.35, z) for z in (0.05, 0.20, 0.40, 0.60, 0.75)]
    + [(0.80, 0.05), (0.80, 0.30), (1.05, 0.05), (1.05, 0.20), (0.55, 0.75)])}

__all__ = ["scene", "setup", "tank_domain", "k_tensor", "PROBES", "VARIANTS", "OUTLINE"]


def tank_domain() -> Domain:
    """The tank with boundary segments ``base``, ``toe``, ``slope``, ``top``, ``left``."""
    a, b, c, d, e = OUTLINE
    return Domain(OUTLINE, boundaries={"base": [a, b], "toe": [b, c], "slope": [c, d],
                                       "top": [d, e], "left": [e, a]})


def _under_the_top(x: np.ndarray) -> np.ndarray:
    """The particles below the top face's 0.6 m: the rain falls on that width only (the
    particle at the slope's upper corner is also within 0.75 dx of the top, and with it the
    rain would fall on 0.62 m at dx 0.02: 3 % too much water)."""
    return x[:, 0] <= OUTLINE[3][0]


def k_tensor(variant: str) -> np.ndarray:
    """Saturated permeability (m/min) of a variant (see the module docstring)."""
    if variant == "isotropic":
        return permeability_tensor(K_SAT, K_SAT)
    if variant == "anisotropic":
        return permeability_tensor(ANISOTROPY * K_SAT, K_SAT)
    if variant == "rotated":
        return permeability_tensor(ANISOTROPY * K_SAT, K_SAT, ROTATION)
    raise InputError(f"unknown variant {variant!r}; valid: {', '.join(VARIANTS)}")


def scene(*, variant: str = "isotropic", particles: str = "lattice", dx: float = 0.02,
          t_end: float = T_END, n_out: int = 120, seed: int = 0) -> DomainScene:
    """The scene of Example 6 (see the module docstring); ``n_out`` outputs to ``t_end``."""
    k = k_tensor(variant)
    # ---- Particles ----------------------------------------------------------------------------
    if particles == "lattice":
        spec = Lattice(spacing=dx)
    elif particles == "voronoi":
        spec = Voronoi(n=int(round(AREA / dx**2)), seed=seed, iterations=15)
    else:
        raise InputError(f"unknown particle set {particles!r}; valid: lattice, voronoi")
    # ---- Boundary conditions (disjoint: the rain wins the top corner of the slope) ------------
    sc = DomainScene(
        domain=tank_domain(), particles=spec, name=f"rainfall_slope_{variant}",
        boundaries={"rain": on("top") & where(_under_the_top),
                    "seepage": (on("slope") | on("toe")) & ~on("top") & ~on("base")},
        initial=lambda x: np.full(x.shape[0], P0 / GAMMA_W),
        output_times=np.linspace(0.0, t_end, n_out + 1)[1:],
        probes=dict(PROBES))
    # ---- Soil ---------------------------------------------------------------------------------
    soil = from_name("van_genuchten_mualem", **SOIL)
    storage = storage_coefficient(K_W, skeleton_bulk_modulus(E, 1.0 / 3.0), POROSITY)
    sc.set_material("domain", Material(soil=soil, k_sat=k, porosity=POROSITY, storage=storage,
                                       k_unit="m/min", name=f"Table 1, Example 6 ({variant})"))
    sc.add_condition("rain", Flux(q=RAIN, ponding=True, h_max=0.0))
    sc.add_condition("seepage", SeepageFace(h_max=0.0))
    return sc


@parameters(
    variant=Param("", "soil permeability", choices=VARIANTS),
    particles=Param("", "particle set", choices=("lattice", "voronoi")),
    dx=Param("m", "particle spacing", gt=0, le=0.1, valid="0 < dx <= 0.1 (8 particles or more "
             "across the 0.8 m tank)"),
    t_end=Param("min", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    seed=Param("", "random seed of the Voronoi set", ge=0, integer=True),
    scheme=Param("", "second-derivative scheme of eq. (57)", choices=SECOND_DERIVATIVE_SCHEMES),
)
def setup(variant: str = "isotropic", particles: str = "lattice", dx: float = 0.02,
          t_end: float = T_END, n_out: int = 120, seed: int = 0, scheme: str = "conservative"):
    """``variant`` isotropic|anisotropic|rotated, ``particles`` lattice|voronoi at spacing
    ``dx`` (m), ``t_end`` (min) with ``n_out`` outputs, Voronoi ``seed``, ``scheme``."""
    # ---- Solver ---------------------------------------------------------------------------------
    # the conservative scheme (pair weights exact for quadratic heads): on a lattice eq. (52)
    # acts with another permeability for an anisotropic soil (the module docstring);
    # implicit Newton with the time-error control by default (a transient: -seepage_rtol sets
    # the accuracy); -seepage_integrator explicit gives the paper's leap-frog
    sc = scene(variant=variant, particles=particles, dx=dx, t_end=t_end, n_out=n_out, seed=seed)
    return make_solver(sc, integrator="implicit", method="newton", scheme=scheme, dt0=1e-2)
