"""3D on any number of ranks (tests/test_3d.py): the Muskat dam extruded to three rows, run
with Newton, and the rotated-tensor operator check of a 3D box; JSON of the heads in gid order,
the step count and the check's report.

``python -m mpi4py three_d.py OUT.json``
"""

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "cases"))
import muskat_dam as M  # noqa: E402
from test_3d import box3, rotated_tensor  # noqa: E402

from sphpetsc.problem import SeepageProblem  # noqa: E402
from sphpetsc.scene.extrude import extrude  # noqa: E402
from sphpetsc.time import make_solver  # noqa: E402

comm = MPI.COMM_WORLD
sc = extrude(M.muskat_scene(dx=0.18, t_end=0.2, out_every=0.2), spacing=0.18, n=3)
sim = make_solver(sc, integrator="implicit", method="newton", comm=comm)
s = sim.run(None)
p = sim.p
g = np.concatenate(comm.allgather(p.gid))
h = np.concatenate(comm.allgather(sim.h_final))[np.argsort(g)]
rep = SeepageProblem(box3(8, rotated_tensor()), scheme="lian2021",
                     comm=comm).discretisation["anisotropic_consistency"]
if comm.rank == 0:
    Path(sys.argv[1]).write_text(json.dumps({"h": h.tolist(), "steps": s["steps"],
                                             "report": rep}))
