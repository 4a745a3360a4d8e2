"""Build a DomainScene (lattice: run it; voronoi: generate only) and dump it in gid order.

``python -m mpi4py domain_scene.py lattice|voronoi|lloyd|lloyd-density OUT.json``
(tests/test_domain_scene.py). ``lloyd*``: the parallel Lloyd iteration from a fixed start
(the same on every rank count), to compare with the serial one from that start.
"""

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_domain_scene import _muskat_like  # noqa: E402

from sphpetsc.scene import Lattice  # noqa: E402
from sphpetsc.scene.geometry import Domain  # noqa: E402
from sphpetsc.sph.generators.parallel import parallel_lloyd, voronoi_local  # noqa: E402
from sphpetsc.time import ExplicitSolver  # noqa: E402


def gathered(comm, gid, *arrays):
    g = np.concatenate(comm.allgather(gid))
    order = np.argsort(g)
    return [np.concatenate(comm.allgather(a))[order] for a in arrays]


def lloyd_problem(kind):
    """A domain, a random start of 4000 points and (``lloyd-density``) the density of a
    two-band multi-resolution set (spacing 0.0625 below y = 1, 0.125 above: rho = a^-2)."""
    dom = Domain.rectangle(0.0, 0.0, 4.0, 2.0)
    rng = np.random.default_rng(11)
    start = np.column_stack([rng.uniform(0.0, 4.0, 4000), rng.uniform(0.0, 2.0, 4000)])
    density = None
    if kind == "lloyd-density":  # graded start: 4x the points in the fine band
        start = np.column_stack([rng.uniform(0.0, 4.0, 4000),
                                 np.where(np.arange(4000) < 3200, rng.uniform(0.0, 1.0, 4000),
                                          rng.uniform(1.0, 2.0, 4000))])

        def density(p):
            return np.where(p[:, 1] < 1.0, 0.0625, 0.125) ** -4.0  # a^-2 with a = dx^2
    return dom, start, density


def main(kind, out):
    comm = MPI.COMM_WORLD
    if kind == "lattice":
        sim = ExplicitSolver(_muskat_like(Lattice(spacing=0.18)))
        sim.run(None)
        x, h = gathered(comm, sim.p.gid, sim.p.x, sim.h_final)
        res = {"x": x.tolist(), "h": h.tolist()}
    elif kind.startswith("lloyd"):
        dom, start, density = lloyd_problem(kind)
        gid = np.arange(len(start))
        mine = gid % comm.size == comm.rank  # scattered: the iteration migrates them by RCB
        x, gid, vol, hist = parallel_lloyd(comm, start[mine], gid[mine], dom, max_iter=12,
                                           tol=0.0, density=density,
                                           spacing=0.125 if density else None)
        x, vol = gathered(comm, gid, x, vol)
        res = {"x": x.tolist(), "volumes": vol.tolist(), "history": hist.tolist()}
    else:
        dom = Domain.rectangle(0.0, 0.0, 1.62, 3.22)
        x, vol, _, gid, hist = voronoi_local(comm, dom, counts={"domain": 1500}, seed=3,
                                             max_iter=10)
        x, vol = gathered(comm, gid, x, vol)
        res = {"x": x.tolist(), "volumes": vol.tolist(), "history": hist.tolist()}
    if comm.rank == 0:
        Path(out).write_text(json.dumps(res))


if __name__ == "__main__":
    main(*sys.argv[1:3])
