"""Operator demo: the paper's Figs. 3-5 test on a distributed, disordered particle set.

Builds a jittered square lattice in [0, 1]^2 on all ranks (each rank generates only its
share), partitions it by recursive coordinate bisection into a DMSwarm, assembles the SPH
operators of every scheme as PETSc Mats and applies them to f = x^2 + y^2 and to
f = sin(3x) cos(2y). Writes ``summary.json`` with the maximum errors (interior particles, full
kernel support) and the set-up times.

Paper: Lian et al. (2021), Section 3.1-3.2, eqs. (37)-(39), (52).

Run::

    mpiexec -n 2 python -m mpi4py -m sphpetsc cases/operators_demo.py -o out/demo [--n 100] [--jitter 0.2]
"""

import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from sphpetsc.app.params import Param, parameters
from sphpetsc.sph import operators as ops
from sphpetsc.sph.assembly import SPHOperators
from sphpetsc.sph.particles import DistributedParticles, lattice_slice


class OperatorDemo:
    def __init__(self, n: int, jitter: float, kernel: str):
        self.n, self.jitter, self.kernel = n, jitter, kernel

    def run(self, outdir, **_):
        comm = MPI.COMM_WORLD
        # ---- Particles ------------------------------------------------------------------
        dx = 1.0 / self.n
        h = 1.3 * dx
        t0 = time.perf_counter()
        x, vol, gid = lattice_slice(comm, [0, 0], [1, 1], dx, jitter=self.jitter, seed=1)
        p = DistributedParticles(comm, x, vol, h, gid=gid)
        t_part = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        inner = (p.x.min(axis=1) > 2 * h + dx) & (p.x.max(axis=1) < 1 - 2 * h - dx)
        fields = {
            "x2+y2": (lambda X: X[:, 0] ** 2 + X[:, 1] ** 2, lambda X: (2.0, 2.0, 0.0)),
            "sin3x*cos2y": (
                lambda X: np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1]),
                lambda X: (-9 * np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1]),
                           -4 * np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1]),
                           -6 * np.cos(3 * X[:, 0]) * np.sin(2 * X[:, 1])),
            ),
        }
        # ---- Operators ------------------------------------------------------------------
        result = {"partition": p.summary(), "t_partition": t_part, "schemes": {}}
        for scheme in ops.SECOND_DERIVATIVE_SCHEMES:
            o = SPHOperators(p, scheme=scheme, kernel=self.kernel, anisotropic=True)
            out = o.new_vector()
            errs = {}
            for name, (f, d2f) in fields.items():
                fv = p.global_vector(f(p.x))
                exact = np.broadcast_arrays(*d2f(p.x))
                e = 0.0
                for k, c in enumerate(o.components):
                    o.second_derivative(c, fv, out)
                    diff = np.abs(out.getArray() - exact[k])[inner]
                    e = max(e, float(diff.max()) if diff.size else 0.0)
                errs[name] = comm.allreduce(e, op=MPI.MAX)
            t = {k: comm.allreduce(v, op=MPI.MAX) for k, v in o.timings.items()}
            result["schemes"][scheme] = {"max_error": errs, "timings": t, "pairs": o.n_pairs}
            o.destroy()
        # ---- Output ---------------------------------------------------------------------
        if comm.rank == 0:
            print(json.dumps(result["schemes"], indent=1))
            if outdir:
                Path(outdir).mkdir(parents=True, exist_ok=True)
                (Path(outdir) / "summary.json").write_text(json.dumps(result, indent=1))
                print(f"wrote {Path(outdir) / 'summary.json'}")
        comm.Barrier()


@parameters(
    n=Param("", "particles per direction in the unit square", ge=8, integer=True),
    jitter=Param("", "random displacement, in units of dx", ge=0, lt=0.5),
    kernel=Param("", "SPH kernel", choices=("cubic", "wendland")),
)
def setup(n: int = 100, jitter: float = 0.2, kernel: str = "cubic"):
    """n particles per direction in the unit square, jitter in units of dx."""
    return OperatorDemo(n, jitter, kernel)
