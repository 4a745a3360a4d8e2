"""Hard case 5: highly disordered, unrelaxed random particles (``generate("random")``).

A 0.5 m × 1 m box of Table 1 Examples 2/3 soil (van Genuchten–Mualem, k_sat = 1 m/day) on
``n`` uniformly random points (no Lloyd relaxation, Voronoi volumes, global h = 1.3 √V_max),
initially in equilibrium with a water table at the base (h = -z): bottom H = 0, top ponded
h = 0, impervious sides. The flow is 1D (vertical). Two layouts (``--boundary``):

* ``tagged`` (default): the conditions sit on the tagged real particles of the first row
  (``Scene.from_particles``), whose supports are truncated (eq. 72);
* ``reflected``: ``DomainScene(Voronoi(n, iterations=0))``, the same kind of unrelaxed set,
  whose clipped Voronoi cells tile the box, with mirror images across every face: the
  heads act at z = 0 and z = 1 (docs/boundaries.md).

Bounds (comparison principle): h = -z (the initial equilibrium) and h ≡ 0 are steady
solutions bracketing the data, so -z <= h <= 0 on the particles of the box. Reference: the
independent 1D finite-volume solution of the same column (tests/data/reference/
hard_random_column_fv.csv, bench/hard_random_reference.py); the error is that of the
infiltrated volume. The column is saturated (h ≡ 0, the steady state) by about 0.1 day.

Measured (n = 300, 0.1 day, Newton): tagged, volume error 0.447, 56 steps, bounds kept;
reflected, volume error 0.021 (0.0027 at 0.2 day), 695 steps, bounds left by 5.2e-3 m (odd
images are not monotone on a random set), physical balance 1.8e-3 (eq. 57 is not
conservative there) against a discrete one of 1.7e-8.

Run::

    python -m sphpetsc cases/hard_random_particles.py [--n 2000] [--t-end 0.2]
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hard_common import ALL, table1_material, hard_parameters  # noqa: E402

from sphpetsc.app.params import Param  # noqa: E402
from sphpetsc.sph.generators import generate  # noqa: E402
from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.scene import (DomainScene, PrescribedHead, Scene, Voronoi,  # noqa: E402
                            equilibrium)
from sphpetsc.time import make_solver  # noqa: E402

# ---- Parameters -------------------------------------------------------------------------------
WIDTH, HEIGHT = 0.5, 1.0
TEST = dict(n=300, t_end=0.1, n_out=1, dt_max=2e-3)
FULL = dict(n=1000, t_end=0.2, n_out=2, dt_max=1e-3)
INTEGRATORS = ALL
TEST_INTEGRATORS = [ALL[0], ALL[3]]  # Picard 26 s, modified Picard 8 s: bench only
#: bench-only rows with other operators (integrator, method, PETSc options, label): eq. (39)
#: is monotone and conservative but not consistent; "conservative" is consistent and
#: conservative but not monotone (sphpetsc.sph.conservative)
EXTRA = [("implicit", "newton", {"seepage_scheme": "espanol-revenga"}, "newton, eq. 39"),
         ("implicit", "newton", {"seepage_scheme": "conservative"}, "newton, conservative"),
         # the heads at the faces through images (docs/boundaries.md), at the TEST size: at
         # n = 1000 the saturated end state (h -> 0 on the kink of g_n < 2) makes Newton cut
         # dt to 1e-5 day and the run outlasts the bench's timeout
         ("implicit", "newton", {}, "newton, images (n 300, 0.1 day)",
          {"boundary": "reflected", "n": 300, "t_end": 0.1, "n_out": 1, "dt_max": 2e-3}),
         ("implicit", "newton", {"seepage_scheme": "espanol-revenga"},
          "newton, eq. 39, images (n 300, 0.1 day)",
          {"boundary": "reflected", "n": 300, "t_end": 0.1, "n_out": 1, "dt_max": 2e-3})]
FORCED_DT0 = 0.1
FORCED_MAX_IT = 5


@lru_cache(maxsize=4)
def particles(n: int, seed: int = 0):
    return generate("random", Domain.rectangle(0.0, 0.0, WIDTH, HEIGHT), n=n, seed=seed)


def scene(*, n=300, t_end=0.1, n_out=1, seed=0, boundary="tagged", **_):
    if boundary == "reflected":
        return _reflected_scene(n=n, t_end=t_end, n_out=n_out, seed=seed)
    if boundary != "tagged":
        raise ValueError(f"boundary must be 'reflected' or 'tagged', got {boundary!r}")
    # ---- Particles ----------------------------------------------------------------------------
    pset = particles(n, seed)
    sc = Scene.from_particles(pset, initial=equilibrium(0.0),
                              output_times=np.linspace(0, t_end, n_out + 1)[1:],
                              name="hard_random_particles",
                              domain=Domain.rectangle(0.0, 0.0, WIDTH, HEIGHT))
    sc.boundaries["top"] &= ~sc.boundaries["bottom"]
    # ---- Soil ---------------------------------------------------------------------------------
    sc.set_material(0, table1_material("ex23", dim=2))
    # ---- Boundary conditions ------------------------------------------------------------------
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    sc.add_condition("top", PrescribedHead(pressure_head=0.0))
    return sc


def _reflected_scene(*, n, t_end, n_out, seed):
    """The same box with its conditions at the faces (docs/boundaries.md): ``n`` random,
    unrelaxed points whose clipped Voronoi cells tile the box (``Voronoi(n, iterations=0)``),
    and on every face the mirror images of the particles within their support of it. The
    bottom and top images hold 2 H_b - H of their particle (the head acts at z = 0 and
    z = 1), the side images copy H and k (impervious)."""
    dom = Domain.rectangle(0.0, 0.0, WIDTH, HEIGHT)
    sc = DomainScene(domain=dom, particles=Voronoi(n=n, seed=seed, iterations=0),
                     layers={s: "reflected" for s in dom.boundary_names},
                     boundaries={}, initial=equilibrium(0.0),
                     output_times=np.linspace(0, t_end, n_out + 1)[1:],
                     name="hard_random_particles")
    sc.set_material(0, table1_material("ex23", dim=2))
    sc.add_condition("bottom_layers", PrescribedHead(H=0.0))
    sc.add_condition("top_layers", PrescribedHead(pressure_head=0.0))
    return sc


@hard_parameters(boundary=Param("", "where the heads act: at the faces through images, "
                                 "or on the tagged particles of the first row",
                                 choices=("reflected", "tagged")))
def setup(integrator="implicit", method="newton", dt0=1e-4, dt_max=None, cfl=0.1,
          n=1000, t_end=0.2, n_out=2, seed=0, boundary="tagged", **_):
    # ---- Solver ---------------------------------------------------------------------------------
    sc = scene(n=n, t_end=t_end, n_out=n_out, seed=seed, boundary=boundary)
    return make_solver(sc, integrator=integrator, method=method, dt0=dt0, dt_max=dt_max,
                       cfl=cfl)


def bounds(sim, params):
    """-z <= h <= 0 on the particles of the box (images outside it carry no bound)."""
    z = sim.p.x[:, 1]
    img = np.asarray(sim.pb.mirror, bool)
    return np.where(img, -np.inf, -z), np.where(img, np.inf, 0.0)


def diagnostics(sim, s, params):
    from sphpetsc.sph.generators import quality
    q = {}
    if params.get("boundary", "tagged") == "tagged":  # the set of particles() is the run's
        try:
            q = quality(particles(params.get("n", 300), params.get("seed", 0))).as_dict()
        except Exception:  # quality() is a diagnostic only
            q = {}
    return {"particles": len(sim.h_final),
            **{k: v for k, v in q.items() if isinstance(v, float)}}


REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "reference" / \
    "hard_random_column_fv.csv"


def reference(params):
    """err(sim) = relative error of the infiltrated volume per unit width against the
    independent 1D finite-volume solution of the same column (H = 0 at z = 0, h = 0 at z = 1,
    from h = -z; storage C_l dh/dt as eq. 29): ``tests/data/reference/
    hard_random_column_fv.csv``, written by ``bench/hard_random_reference.py`` (400 cells,
    halving the cells changes the volume by 2e-7 and h by 1e-7 m). The column is at its steady state by t = 0.1 day.

    The pointwise value max |h - h_FV(z)| over the particles that are not prescribed is
    ``err.pointwise(sim)``.
    """
    t_end = float(params["t_end"])
    meta = {}
    for line in REFERENCE.read_text().splitlines():
        if line.startswith("# ") and "=" in line and line[2:].startswith("infiltrated_"):
            k, v = line[2:].split("=")
            meta[k] = float(v)
    key = f"infiltrated_{t_end:g}"
    if key not in meta:
        raise ValueError(f"no finite-volume reference at t = {t_end:g} day in {REFERENCE} "
                         "(rerun bench/hard_random_reference.py with that time)")
    data = np.loadtxt(REFERENCE, delimiter=",")
    header = [ln[2:] for ln in REFERENCE.read_text().splitlines() if ln.startswith("# z,")]
    z1, h1 = data[:, 0], data[:, header[0].split(",").index(f"h_{t_end:g}")]
    inflow_1d = meta[key]

    def err(sim):
        s = sim.summary["water_balance"][-1]["storage_change"] / WIDTH
        return abs(s - inflow_1d) / abs(inflow_1d)

    def pointwise(sim):
        free = ~(sim.pb.fixed | sim.pb.mirror)
        return float(np.abs(sim.h_final[free] - np.interp(sim.p.x[free, 1], z1, h1)).max())
    err.pointwise = pointwise
    err.what = ("|ΔS − ΔS_1D| / ΔS_1D (infiltrated volume); 1D finite volumes, 400 cells "
                "(bench/hard_random_reference.py)")
    return err
