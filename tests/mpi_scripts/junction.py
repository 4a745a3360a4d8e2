"""Example 3 (cases/nonhomogeneous_dam.py) at dx 0.5, implicit to 1 day: the final heads in
position order, the seepage outflow and the balance as JSON (tests/test_boundaries.py), to compare
1, 2 and 4 ranks; ``owners`` counts each rank's junction pairs (_setup_junctions).

``python -m mpi4py junction.py OUT.json``
"""

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_boundaries import _ex3  # noqa: E402

comm = MPI.COMM_WORLD
sim = _ex3(dx=0.5, t_end=1.0)
s = sim.run(None)
p = sim.p
# image ids depend on the partition: order every particle by its position
x = np.concatenate(comm.allgather(p.x))
order = np.lexsort((np.round(x[:, 1], 9), np.round(x[:, 0], 9)))
h = np.concatenate(comm.allgather(sim.h_final))[order]
J = sim.pb._junction
owners = comm.allgather(int(len(J["a"])) if J is not None else 0)
if comm.rank == 0:
    b = s["water_balance"][-1]
    Path(sys.argv[1]).write_text(json.dumps({
        "h": h.tolist(), "owners": owners, "seepage_out": b["seepage_out"],
        "balance": s["water_balance_error"]}))
