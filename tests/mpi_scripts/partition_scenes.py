"""Scenes whose partition leaves a rank without something: run one and print the result.

``python -m mpi4py partition_scenes.py NAME INTEGRATOR OUT.json [OUTDIR]`` runs scene NAME with
``explicit``, ``implicit`` (Newton), ``implicit-rtol`` (Newton, steps by the time error,
-seepage_rtol 1e-3) or ``implicit-steady`` (-seepage_steady) and writes, from rank 0, the final head in global-id
order, the probe values, the water balance and the partition. The tests run each on 1, 2 and
3 ranks (tests/test_faults.py) and compare: a rank that owns no particle, none of a material,
none of a boundary or probe, or every boundary particle must take the same path as the others
(a skipped collective hangs, so the tests have a timeout) and give the 1-rank answer.
"""

import json
import sys

import numpy as np
from mpi4py import MPI

from sphpetsc.scene import Flux, PrescribedHead, Scene, SeepageFace, constant
from sphpetsc.scene.materials import Material, permeability_tensor
from sphpetsc.scene.soils import from_name
from sphpetsc.time import make_solver

SOIL = from_name("van_genuchten_mualem", S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0)


def material(k=1.0, name="iso"):
    return Material(soil=SOIL, k_sat=k, porosity=0.36, storage=1e-3, dim=2, name=name)


def box(dx=0.1, layers=3):
    n = int(round(1.0 / dx))
    i = np.arange(-layers, n + layers)
    X, Z = np.meshgrid((i + 0.5) * dx, (i + 0.5) * dx, indexing="ij")
    return np.column_stack([X.ravel(), Z.ravel()])


def two_materials():
    """Isotropic left half, rotated anisotropic right half (k_xz != 0 only on the right):
    on 2 ranks the RCB cut at x = 0.5 leaves rank 0 without the anisotropic material."""
    pts = box()
    inside = np.all((pts > 0) & (pts < 1), axis=1)
    sc = Scene(points=pts, volumes=0.01, h=0.13, region=(pts[:, 0] > 0.5).astype(int),
               name="two_materials", boundaries={"layers": ~inside}, initial=constant(-1.0),
               output_times=[0.01, 0.02], probes={"left": [0.25, 0.55], "right": [0.75, 0.45]})
    sc.set_material(0, material())
    sc.set_material(1, material(permeability_tensor(1.0, 0.01, 30.0), "rotated"))
    sc.add_condition("layers", PrescribedHead(pressure_head=0.0))
    return sc


def two_particles():
    """A 1D column of two particles: on 3 ranks one rank owns nothing at all."""
    z = np.array([0.0, 0.1])
    soil = from_name("gardner", S_sat=1.0, S_res=0.23, alpha=2.0)
    mat = Material(soil=soil, k_sat=1.0, porosity=0.4, storage=1e-4, dim=1)
    sc = Scene(points=z[:, None], volumes=0.1, h=0.13, name="two_particles",
               boundaries={"bottom": z < 0.05, "top": z > 0.05}, initial=lambda x: -x[:, 0],
               output_times=[0.01, 0.02], probes={"top": [0.1]})
    sc.set_material(0, mat)
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    sc.add_condition("top", Flux(q=0.1))
    return sc


def one_sided_boundaries():
    """Every boundary, probe and mirror layer on the left: on 2 ranks (RCB cut at x = 0.5)
    rank 0 owns every boundary particle and rank 1 none, nor any probe or mirror particle."""
    dx = 0.1
    n = 10
    i = np.arange(-3, n)
    X, Z = np.meshgrid((i + 0.5) * dx, (np.arange(n) + 0.5) * dx, indexing="ij")
    pts = np.column_stack([X.ravel(), Z.ravel()])
    soil = pts[:, 0] > 0
    mirror = np.full(len(pts), -1)
    # a layer particle mirrors the nearest soil particle: column 0 of its row (eq. 74)
    col = np.round(pts[:, 0] / dx - 0.5).astype(int)
    row = np.round(pts[:, 1] / dx - 0.5).astype(int)
    index = {(c, r): k for k, (c, r) in enumerate(zip(col, row))}
    for k in np.flatnonzero(~soil):
        mirror[k] = index[(0, row[k])]
    left = soil & (col == 0)
    sc = Scene(points=pts, volumes=dx * dx, h=1.3 * dx, name="one_sided",
               boundaries={"inflow": left & (row < 5), "face": left & (row >= 5) & (row < 9),
                           "rain": left & (row == 9)}, mirror=mirror,
               initial=lambda x: 0.3 - x[:, 1], output_times=[0.01, 0.02],
               probes={"near_inflow": [0.05, 0.25], "near_face": [0.15, 0.65]})
    sc.set_material(0, material())
    sc.add_condition("inflow", PrescribedHead(H=0.6))
    sc.add_condition("face", SeepageFace())
    sc.add_condition("rain", Flux(q=0.05))
    return sc


SCENES = {"two_materials": two_materials, "two_particles": two_particles,
          "one_sided": one_sided_boundaries}


def main(name, integrator, out, outdir=None):
    comm = MPI.COMM_WORLD
    sc = SCENES[name]()
    if name == "one_sided" and integrator == "explicit":
        # the explicit step of its saturated storage is ~2e-6 day (11,836 steps to 0.02 day,
        # 11 s a run on 1 rank); its face stays inactive to 0.02 day either way (seepage_out
        # 0), so a quarter of the horizon exercises the same collective paths
        sc.output_times = np.array([0.0025, 0.005])
    kw = {"dt0": 1e-3, "dt_max": 2e-3} if integrator == "implicit" else {}
    if integrator == "implicit-rtol":  # steps by the time error (collective estimates)
        from petsc4py import PETSc

        PETSc.Options()["seepage_rtol"] = 1e-3
        integrator, kw = "implicit", {"dt0": 1e-4}
    elif integrator == "implicit-steady":  # pseudo-transient continuation to steady state
        from petsc4py import PETSc

        PETSc.Options()["seepage_steady"] = "true"
        integrator, kw = "implicit", {"dt0": 1e-3}
    sim = make_solver(sc, integrator=integrator, **kw)
    s = sim.run(outdir)  # with an output directory: writer, probes and discharge too
    p = sim.p
    gid = np.concatenate(comm.allgather(p.gid))
    h = np.concatenate(comm.allgather(sim.h_final))
    q = np.concatenate(comm.allgather(sim.pb.discharge(sim.pb.state(sim.h_final))))
    from sphpetsc.io import nearest_values
    probes = nearest_values(comm, p.x, sim.h_final, np.array(list(sc.probes.values())),
                            gid=p.gid)
    if comm.rank == 0:
        order = np.argsort(gid)
        json.dump({"h": h[order].tolist(), "q": q[order].tolist(), "probes": probes.tolist(),
                   "balance": s["water_balance"][-1], "steps": s["steps"],
                   "per_rank": s["partition"]["per_rank"]}, open(out, "w"))


if __name__ == "__main__":
    main(*sys.argv[1:5])
