"""A column whose top flux switches to its limit at the face (rain beyond the infiltration
capacity, or evaporation beyond what the soil supplies), run implicit; the final heads in gid
order, the face state and the water balance as JSON (tests/test_boundaries.py): equal on any
number of ranks, also when a rank owns none of the face's images.

``python -m mpi4py surface.py OUT.json rain|evaporation``
"""

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_boundaries import _switch_column  # noqa: E402

comm = MPI.COMM_WORLD
sim = _switch_column(sys.argv[2], "newton", 0.1)
s = sim.run(None)
p = sim.p
g = np.concatenate(comm.allgather(p.gid))
order = np.argsort(g)
h = np.concatenate(comm.allgather(sim.h_final))[order]
top = sim.pb._fimg["top"]["img"]
owners = comm.allgather(int(len(top)))
if comm.rank == 0:
    b = s["water_balance"][-1]
    Path(sys.argv[1]).write_text(json.dumps({
        "h": h.tolist(), "owners": owners, "surface": s["surface"],
        "runoff": b["runoff"], "balance": s["water_balance_error"]}))
