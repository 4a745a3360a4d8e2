"""A 2D DomainScene with reflected prescribed heads on two faces, run implicit; the final
heads in gid order as JSON (tests/test_boundaries.py): equal on any number of ranks.

``python -m mpi4py reflected.py OUT.json [lattice|voronoi]``
"""

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_boundaries import reflected_box  # noqa: E402

from sphpetsc.time import ImplicitSolver  # noqa: E402

comm = MPI.COMM_WORLD
sim = ImplicitSolver(reflected_box(sys.argv[2] if len(sys.argv) > 2 else "lattice"),
                     method="newton", comm=comm)
s = sim.run(None)
p = sim.p
g = np.concatenate(comm.allgather(p.gid))
order = np.argsort(g)
h = np.concatenate(comm.allgather(sim.h_final))[order]
x = np.concatenate(comm.allgather(p.x))[order]
refl = np.concatenate(comm.allgather(sim.pb.reflect))[order]
owners = comm.allgather(int(sim.pb.reflect.sum()))
if comm.rank == 0:
    Path(sys.argv[1]).write_text(json.dumps({
        "h": h.tolist(), "x": x.tolist(), "reflect": refl.tolist(),
        "owners": owners,
        "balance": s["water_balance_error"]}))
