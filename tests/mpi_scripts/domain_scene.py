"""Build a DomainScene (lattice: run it; voronoi: generate only) and dump it in gid order.

``python -m mpi4py domain_scene.py lattice|voronoi OUT.json`` (tests/test_domain_scene.py).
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
from sphpetsc.sph.generators.parallel import voronoi_local  # noqa: E402
from sphpetsc.time import ExplicitSolver  # noqa: E402


def gathered(comm, gid, *arrays):
    g = np.concatenate(comm.allgather(gid))
    order = np.argsort(g)
    return [np.concatenate(comm.allgather(a))[order] for a in arrays]


def main(kind, out):
    comm = MPI.COMM_WORLD
    if kind == "lattice":
        sim = ExplicitSolver(_muskat_like(Lattice(spacing=0.18)))
        sim.run(None)
        x, h = gathered(comm, sim.p.gid, sim.p.x, sim.h_final)
        res = {"x": x.tolist(), "h": h.tolist()}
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
