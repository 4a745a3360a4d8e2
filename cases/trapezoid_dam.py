"""Steady seepage through a trapezoidal embankment: the paper's Example 4 (Section 5.4).

Geometry (issue 12, fixed where the paper's text does not fix it): the trapezoid
(0, 0)-(24, 0)-(14, 10)-(10, 10) m, upstream slope 1:1, crest 4 m wide at z = 10 m,
downstream slope 1:1, on an impervious base. Soil of Table 1, Example 4 (van Genuchten-Mualem,
k_sat = 1 m/day, S_res = 0.02, g_a = 2.24 1/m, g_n = 2.286, g_l = 0, porosity 0.36, C_l from
K_w = 2e6 kPa and K_s = E = 300 kPa). Boundary conditions (Section 4, Fig. 18):

* upstream slope below the reservoir level H1 = 8 m: total head H = 8 m (4a);
* downstream slope below the tail water H2 = 1 m: H = 1 m;
* the rest of both slopes and the crest: seepage face h <= 0 (4c, eq. 71);
* base: impervious (4d).

Initially hydrostatic below a trial line falling linearly from H1 at x = 8 m (where the
reservoir meets the upstream slope) to H2 at x = 23 m (the tail water on the downstream
slope). Implicit Newton to ``t_end`` days.

Particles: a square lattice of cell centres at ``dx`` (0.3 m: about 1,550 particles; the
paper used 1,524) or as many Lloyd-relaxed Voronoi particles (WVT, 15 iterations). The
conditions sit on the particles within 0.75 dx of each face, the paper's layout ("imposed
directly on soil particles located on the boundaries"; images across inclined faces meeting
at non-right corners are not built yet, docs/boundaries.md).

Reference: ``bench/trapezoid_fe.py``, an independent P1 finite-element solution of this dam
(Nz = 10 ... 1280): Q = 1.91530 +- 1.3e-4 m^2/day, exit point on the downstream slope at
z = 3.1344 +- 0.0012 m, 4.4327 m along the slope from the toe
(tests/data/reference/trapezoid_fe.csv). Measured (Newton, 300 days, 1 rank; Q through
x = 9 / 12 / 15 m, exit = highest wet particle of the downstream slope row):

========  =====  ===========================  ===========  =======  ======
set       N      Q [m^2/day]                  exit z [m]   balance  wall
========  =====  ===========================  ===========  =======  ======
dx 0.6    408    1.9515 / 1.9465 / 1.9563     2.647        1e-13    0.3 s
dx 0.3    1,518  1.9419 / 1.9462 / 1.9503     3.182        2e-13    0.8 s
dx 0.15   6,298  1.9192 / 1.9209 / 1.9228     3.060        2.9e-4   4.6 s
WVT 0.3   1,556  1.9184 / 1.9288 / 1.9201     3.326        1.2e-4   2.6 s
========  =====  ===========================  ===========  =======  ======

(Q at x = 12 m: +1.63, +1.61, +0.29 % on the lattices, +0.70 % on the WVT set; the exit
moves in steps of a particle row, so its error, -0.49, +0.05, -0.07 m, has no order yet.)

Run::

    mpiexec -n 2 python -m sphpetsc cases/trapezoid_dam.py -o out/ex4 [--dx 0.3]
        [--particles voronoi] [--t-end 100] [-seepage_progress 10]
"""

from __future__ import annotations

import numpy as np

from sphpetsc.app.params import Param, parameters
from sphpetsc.errors import InputError
from sphpetsc.scene import DomainScene, Lattice, PrescribedHead, SeepageFace, Voronoi, above, \
    below, on
from sphpetsc.scene.geometry import Domain
from sphpetsc.scene.materials import Material, skeleton_bulk_modulus, storage_coefficient
from sphpetsc.scene.soils import from_name
from sphpetsc.sph.operators import SECOND_DERIVATIVE_SCHEMES
from sphpetsc.time import make_solver

# ---- Geometry and parameters (Section 5.4, Table 1 Example 4) -------------------------------
OUTLINE = [(0.0, 0.0), (24.0, 0.0), (14.0, 10.0), (10.0, 10.0)]  # m
AREA = 0.5 * (24.0 + 4.0) * 10.0  # m^2
H1, H2 = 8.0, 1.0  # m: reservoir and tail water
K_SAT = 1.0  # m/day
SOIL = dict(S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0)
POROSITY = 0.36
K_W, E = 2.0e6, 300.0  # kPa

__all__ = ["scene", "setup", "dam_domain", "trial_head", "H1", "H2", "OUTLINE"]


def dam_domain() -> Domain:
    """The trapezoid with boundary segments ``base``, ``downstream``, ``crest``,
    ``upstream``."""
    (a, b, c, d) = OUTLINE
    return Domain(OUTLINE, boundaries={"base": [a, b], "downstream": [b, c],
                                       "crest": [c, d], "upstream": [d, a]})


def trial_head(x: np.ndarray) -> np.ndarray:
    """Total head of the initial state: H1 up to x = 8 m, H2 from x = 23 m, linear between."""
    s = np.clip((np.asarray(x, float) - H1) / ((24.0 - H2) - H1), 0.0, 1.0)
    return H1 + (H2 - H1) * s


def scene(*, particles: str = "lattice", dx: float = 0.3, t_end: float = 100.0,
          n_out: int = 20, seed: int = 0) -> DomainScene:
    """The scene of Example 4 (see the module docstring); ``n_out`` outputs to ``t_end``."""
    # ---- Particles ----------------------------------------------------------------------------
    if particles == "lattice":
        spec = Lattice(spacing=dx)
    elif particles == "voronoi":
        spec = Voronoi(n=int(round(AREA / dx**2)), seed=seed, iterations=15)
    else:
        raise InputError(f"unknown particle set {particles!r}; valid: lattice, voronoi")
    # ---- Boundary conditions (disjoint: the heads win the corners) ----------------------------
    up = on("upstream") & ~on("base")
    down = on("downstream") & ~on("base")
    sc = DomainScene(
        domain=dam_domain(), particles=spec, name="trapezoid_dam",
        boundaries={"reservoir": up & below(H1), "upstream_face": up & above(H1),
                    "tail": down & below(H2), "downstream_face": down & above(H2),
                    "crest": on("crest") & ~on("upstream") & ~on("downstream")},
        initial=lambda x: trial_head(x[:, 0]) - x[:, 1],
        output_times=np.linspace(0.0, t_end, n_out + 1)[1:])
    # ---- Soil ---------------------------------------------------------------------------------
    soil = from_name("van_genuchten_mualem", **SOIL)
    storage = storage_coefficient(K_W, skeleton_bulk_modulus(E, 1.0 / 3.0), POROSITY)
    sc.set_material("domain", Material(soil=soil, k_sat=K_SAT, porosity=POROSITY,
                                       storage=storage, dim=2, k_unit="m/day",
                                       name="Table 1, Example 4"))
    sc.add_condition("reservoir", PrescribedHead(H=H1))
    sc.add_condition("tail", PrescribedHead(H=H2))
    for face in ("upstream_face", "downstream_face", "crest"):
        sc.add_condition(face, SeepageFace(h_max=0.0))
    return sc


@parameters(
    particles=Param("", "particle set", choices=("lattice", "voronoi")),
    dx=Param("m", "particle spacing", gt=0, le=1.0, valid="0 < dx <= 1 (10 particles or more "
             "across the 10 m dam)"),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    seed=Param("", "random seed of the Voronoi set", ge=0, integer=True),
    scheme=Param("", "second-derivative scheme of eq. (57)", choices=SECOND_DERIVATIVE_SCHEMES),
)
def setup(particles: str = "lattice", dx: float = 0.3, t_end: float = 100.0, n_out: int = 20,
          seed: int = 0, scheme: str = "lian2021"):
    """``particles`` lattice|voronoi at spacing ``dx`` (m), ``t_end`` (days) with ``n_out``
    outputs, Voronoi ``seed``, second-derivative ``scheme``."""
    # ---- Solver ---------------------------------------------------------------------------------
    # implicit Newton by default (a dam to steady state); -seepage_integrator explicit gives
    # the paper's leap-frog, -seepage_method / -ts_type other implicit methods
    sc = scene(particles=particles, dx=dx, t_end=t_end, n_out=n_out, seed=seed)
    return make_solver(sc, integrator="implicit", method="newton", scheme=scheme, dt0=1e-4)
