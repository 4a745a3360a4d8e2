"""Write a synthetic run with :mod:`sphpetsc.io` on any number of ranks (used by tests/test_io.py).

Run: ``mpiexec -n 3 python -m mpi4py tests/mpi_scripts/io_write.py OUTDIR [--empty-rank]``.

Every rank owns a different, shuffled subset of the global ids (uneven sizes; with
``--empty-rank`` rank 1 owns none), so the file is in a rank order unlike gid order. The global
data come from :func:`make_case`, which the test calls too, to compare with the file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

N_X, N_Y = 50, 40
SPACING = 0.25  # exact in binary, so probes half-way between particles are exact ties
TIMES = (0.0, 0.5, 1.25)
PROBE_NAMES = ("P1", "P2", "tie", "corner", "outside")
PROBE_POINTS = np.array(
    [[1.1, 2.3], [7.77, 4.01], [3.125, 5.0], [0.0, 0.0], [20.0, -3.0]]
)  # "tie": half-way between (3.0, 5.0) and (3.25, 5.0)
SUMMARY = {
    "wall_time": 12.5,
    "steps": 40,
    "rejected_steps": 2,
    "nonlinear_iterations": 95,
    "linear_iterations": 410,
    "water_balance_error": 3.5e-13,
    "active_effects": ["storage", "gravity", "retention"],
}
PETSC_OPTIONS = ["-ts_type", "beuler", "-ksp_rtol", "1e-9"]


def make_case(seed: int = 7) -> dict:
    """Global arrays in gid order: static data and the fields at every time in TIMES."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(N_X), np.arange(N_Y), indexing="ij")
    lattice = np.column_stack([i.ravel(), j.ravel()]) * SPACING
    n = lattice.shape[0]
    points = lattice[rng.permutation(n)]  # gid -> position is shuffled
    case = {
        "points": points,
        "volumes": rng.uniform(0.5, 1.5, n) * SPACING**2,
        "region": rng.integers(0, 3, n),
        "soil": rng.integers(0, 5, n).astype(np.int16),
        "fields": [],
    }
    for _ in TIMES:
        case["fields"].append(
            {
                "h": rng.normal(size=n),
                "H": rng.normal(size=n),
                "Sr": rng.uniform(0, 1, n),
                "k": rng.uniform(1e-7, 1e-5, n),
                "q": rng.normal(size=(n, 2)),
                "seepage_face": rng.random(n) < 0.1,
            }
        )
    return case


def owned_gids(n: int, size: int, rank: int, *, empty_rank: bool, seed: int = 11) -> np.ndarray:
    """This rank's shuffled subset of 0..n-1; sizes are uneven (rank r gets about (r+1) shares)."""
    permutation = np.random.default_rng(seed).permutation(n)
    shares = np.arange(1, size + 1, dtype=float)
    if empty_rank and size > 1:
        shares[1] = 0.0
    bounds = np.round(np.concatenate([[0], np.cumsum(shares)]) / shares.sum() * n).astype(int)
    return permutation[bounds[rank] : bounds[rank + 1]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--empty-rank", action="store_true")
    parser.add_argument("--hdf5", default="auto", choices=("auto", "serial", "mpio"))
    parser.add_argument("--rank-state", action="store_true",
                        help="restart states whose JSON differs in length between ranks (as "
                             "a per-rank wall time does), and an interrupt checkpoint")
    args = parser.parse_args()

    import petsc4py

    petsc4py.init(PETSC_OPTIONS)
    from mpi4py import MPI
    from petsc4py import PETSc

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from sphpetsc import io

    comm = PETSc.COMM_WORLD  # a petsc4py communicator: the writers accept both kinds
    rank, size = MPI.COMM_WORLD.rank, MPI.COMM_WORLD.size
    case = make_case()
    gid = owned_gids(case["points"].shape[0], size, rank, empty_rank=args.empty_rank)
    writer = io.RunWriter(
        comm,
        args.outdir,
        gid=gid,
        points=case["points"][gid],
        volumes=case["volumes"][gid],
        region=case["region"][gid],
        time_unit="h",
        extra_static={"soil": case["soil"][gid]},
        region_names={0: "embankment", 1: "core", 2: "foundation"},
        hdf5_driver=args.hdf5,
    )
    probes = io.ProbeWriter(
        comm,
        args.outdir / "probes_H.csv",
        PROBE_NAMES,
        PROBE_POINTS,
        points=case["points"][gid],
        gid=gid,
    )
    for time, fields in zip(TIMES, case["fields"]):
        restart = None
        if args.rank_state:
            restart = ({"kind": "test", "wall_time": 1.0 / 3.0 * 10 ** rank, "rank": rank},
                       {"active": (fields["h"][gid] > 0).astype(np.int8)})
        writer.write(time, {name: value[gid] for name, value in fields.items()}, restart=restart)
        probes.write(time, fields["H"][gid])
    if args.rank_state:
        writer.write_interrupt(2.0, {"wall_time": 2.0 / 3.0 * 10 ** rank, "rank": rank},
                               {"active": np.ones(len(gid), np.int8)})
    q_at_probes = io.nearest_values(
        comm, case["points"][gid], case["fields"][-1]["q"][gid], PROBE_POINTS, gid=gid
    )
    every_rank = MPI.COMM_WORLD.allgather(q_at_probes)
    assert all(np.array_equal(q, every_rank[0]) for q in every_rank), "probe values differ by rank"
    if rank == 0:
        np.save(args.outdir / "q_at_probes.npy", q_at_probes)
    writer.close(SUMMARY)


if __name__ == "__main__":
    main()
