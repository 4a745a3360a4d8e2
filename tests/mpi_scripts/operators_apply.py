"""Apply every assembled operator on a distributed jittered lattice; each rank saves its rows.

Usage: mpiexec -n N python -m mpi4py operators_apply.py OUTPREFIX
Writes OUTPREFIX.rank<r>.npz with the owned gids and the results, plus the partition summary.
"""

import json
import sys

import numpy as np
from mpi4py import MPI

from sphpetsc.sph import operators as ops
from sphpetsc.sph.assembly import SPHOperators
from sphpetsc.sph.particles import DistributedParticles, lattice_slice

comm = MPI.COMM_WORLD
prefix = sys.argv[1]
dx = 1.0 / 30
x, vol, gid = lattice_slice(comm, [0, 0], [1, 1], dx, jitter=0.25, seed=3)
h = 1.3 * dx * (1.0 + 0.2 * np.sin(7 * x[:, 0]))  # per-particle smoothing length
p = DistributedParticles(comm, x, vol, h, gid=gid)
summary = p.summary()
# no rank holds all particles unless alone
assert comm.size == 1 or max(summary["per_rank"]) < summary["particles"]

f = np.sin(3 * p.x[:, 0]) * np.cos(2 * p.x[:, 1]) + p.x[:, 0] ** 3
res = {"gid": p.gid}
for scheme in ops.SECOND_DERIVATIVE_SCHEMES:
    o = SPHOperators(p, scheme=scheme, anisotropic=True)
    out = o.new_vector()
    fv = p.global_vector(f)
    for c in o.components:
        o.second_derivative(c, fv, out)
        res[f"{scheme}_{c[0]}{c[1]}"] = out.getArray().copy()
    if scheme == "lian2021":
        for m in range(2):
            o.gradient(fv, m, out)
            res[f"grad{m}"] = out.getArray().copy()
        k = {(0, 0): p.global_vector(1 + p.x[:, 0] ** 2), (1, 1): p.global_vector(2 + p.x[:, 1]),
             (0, 1): p.global_vector(0.3 + 0 * p.x[:, 0])}
        o.div_k_grad(k, fv, out)
        res["div_k_grad"] = out.getArray().copy()
    o.destroy()
np.savez(f"{prefix}.rank{comm.rank}.npz", **res)
if comm.rank == 0:
    with open(f"{prefix}.json", "w") as fh:
        json.dump(summary, fh)
