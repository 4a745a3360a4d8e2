"""Set-up and apply benchmark of the SPH operators (project issue 2, deliverable 8).

For a jittered square lattice of N particles in 2D (N = 10⁵, 3·10⁵, 10⁶ by default) on 1 and
2 MPI ranks, measures

* set-up: partition (the :class:`~sphpetsc.sph.particles.DistributedParticles` constructor: RCB +
  DMSwarm migrate + halo), neighbour search, weight computation and Mat assembly (from
  ``SPHOperators.timings``), each the MAX over ranks;
* apply: the median over ``--reps`` repetitions of (a) one ``W[(0,0)].mult``, (b) one
  isotropic ``div_k_grad`` (xx, yy, lian2021 correction), (c) one anisotropic ``div_k_grad``
  (xx, yy, xy with k_xy ≠ 0), and the ratios (b)/(a), (c)/(a) — same run, same particles;
* partition quality (particles per rank max/mean, ghosts), pairs per particle and the peak
  resident memory per rank (``ru_maxrss``).

Each (N, ranks) case runs in its own ``mpiexec`` subprocess (so ``ru_maxrss`` is the peak of
that case) which prints one JSON line; the driver collects them, prints a table and rewrites
``docs/performance.md``.

Run (from the repository root)::

    .venv/bin/python bench/bench_operators.py        # 10⁵, 3·10⁵, 10⁶ on 1, 2 ranks
    .venv/bin/python bench/bench_operators.py --sizes 1e5 --ranks 1 2 --reps 20 --no-doc

One case by hand (what the driver launches)::

    mpiexec -n 2 .venv/bin/python -m mpi4py bench/bench_operators.py --worker --n 100000
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "performance.md"
JSON_TAG = "BENCH_JSON "
MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    "OMPI_MCA_rmaps_base_oversubscribe": "1",
    "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}


# --------------------------------------------------------------------------------------------
# worker: one (N, ranks) case inside MPI
# --------------------------------------------------------------------------------------------
def _cpu_seconds() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _maxrss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _timed_reps(comm, fns: dict, reps: int, warmup: int = 2) -> dict:
    """Median over ranks-MAX of ``reps`` calls of each fn, interleaved (same machine load)."""
    for _ in range(warmup):
        for f in fns.values():
            f()
    samples = {k: np.empty(reps) for k in fns}
    for r in range(reps):
        for k, f in fns.items():
            comm.Barrier()
            t0 = time.perf_counter()
            f()
            comm.Barrier()
            samples[k][r] = time.perf_counter() - t0
    out = {}
    for k, s in samples.items():
        smax = np.empty_like(s)
        comm.Allreduce(s, smax, op=_mpi().MAX)
        out[k] = {"median": float(np.median(smax)), "min": float(smax.min())}
    return out


def _mpi():
    from mpi4py import MPI

    return MPI


def run_worker(n_target: int, reps: int, seed: int) -> dict:
    MPI = _mpi()
    from petsc4py import PETSc

    from sphpetsc.sph.assembly import SPHOperators
    from sphpetsc.sph.particles import DistributedParticles, lattice_slice

    comm = MPI.COMM_WORLD
    size = comm.size
    tmax = lambda t: comm.allreduce(t, op=MPI.MAX)  # noqa: E731
    rss = {}

    t0 = time.perf_counter()
    # each rank generates only its own block of a jittered lattice (sphpetsc.sph.particles)
    nx = max(int(round(np.sqrt(n_target))), 2)
    dx = 1.0 / nx
    pts, _, gid = lattice_slice(comm, [0.0, 0.0], [1.0, 1.0], dx, jitter=0.2, seed=seed)
    t_gen = tmax(time.perf_counter() - t0)

    comm.Barrier()
    cpu0, wall0 = _cpu_seconds(), time.perf_counter()
    t0 = time.perf_counter()
    particles = DistributedParticles(comm, pts, dx * dx, 1.3 * dx, gid=gid, partition="rcb")
    comm.Barrier()
    t_partition = tmax(time.perf_counter() - t0)
    del pts, gid
    summary = particles.summary()
    rss["particles"] = _maxrss_mib()

    def build(anisotropic):
        comm.Barrier()
        t0 = time.perf_counter()
        op = SPHOperators(particles, scheme="lian2021", kernel="cubic", anisotropic=anisotropic)
        comm.Barrier()
        wall = tmax(time.perf_counter() - t0)
        t = {k: tmax(v) for k, v in op.timings.items()}
        t["constructor_wall"] = wall
        return op, t

    iso, t_iso = build(False)
    # CPU time / wall time of this rank over partition + isotropic set-up: < 1 when the OS
    # gave the core to other jobs (shared machine), the figure that says a run was disturbed
    cpu_share_setup = comm.allreduce(
        (_cpu_seconds() - cpu0) / (time.perf_counter() - wall0), op=MPI.MIN)
    rss["iso_operators"] = _maxrss_mib()
    aniso, t_aniso = build(True)
    rss["aniso_operators"] = _maxrss_mib()

    # fields: a smooth head and a heterogeneous, anisotropic (positive definite) permeability
    x, y = particles.x[:, 0], particles.x[:, 1]
    H = iso.new_vector()
    H.getArray()[:] = 1.0 + x + 0.5 * y * y + 0.1 * np.sin(3 * x)

    def vec(values):
        v = iso.new_vector()
        v.getArray()[:] = values
        return v

    kxx = vec(1.0 + 0.5 * np.sin(2 * np.pi * x))
    kyy = vec(0.5 + 0.25 * np.cos(2 * np.pi * y))
    kxy = vec(0.2 * (1.0 + 0.5 * np.sin(2 * np.pi * x)) * (0.5 + 0.25 * np.cos(2 * np.pi * y)))
    k_iso = {(0, 0): kxx, (1, 1): kyy}
    k_aniso = {(0, 0): kxx, (1, 1): kyy, (0, 1): kxy}
    y_w, out_iso, out_aniso = iso.new_vector(), iso.new_vector(), iso.new_vector()
    W00 = iso.W[(0, 0)]
    # the three products W H, W (kH), W k of one component (DESIGN.md), as 3 MatMults or as
    # one MatMatMult with a dense N x 3 block (reads W once): a measured engine proposal
    three = [H, kxx * H, kxx]
    three_out = [iso.new_vector() for _ in range(3)]
    block = PETSc.Mat().createDense(((particles.n_local, particles.n_global), (PETSc.DECIDE, 3)),
                                    comm=comm)
    block.setUp()
    arr = block.getDenseArray()
    for c, v in enumerate(three):
        arr[:, c] = v.getArray()
    block.assemble()
    block_out = W00.matMult(block)

    cpu0, wall0 = _cpu_seconds(), time.perf_counter()
    apply = _timed_reps(
        comm,
        {
            "matmult_W00": lambda: W00.mult(H, y_w),
            "div_k_grad_iso": lambda: iso.div_k_grad(k_iso, H, out_iso),
            "div_k_grad_aniso": lambda: aniso.div_k_grad(k_aniso, H, out_aniso),
            "matmult_W00_x3": lambda: [W00.mult(v, o) for v, o in zip(three, three_out)],
            "matmatmult_W00_dense3": lambda: W00.matMult(block, result=block_out),
        },
        reps,
    )
    cpu_share_apply = comm.allreduce(
        (_cpu_seconds() - cpu0) / (time.perf_counter() - wall0), op=MPI.MIN)
    # a number that shows the results are real (collective: computed on all ranks)
    norms = {"iso": out_iso.norm(), "aniso": out_aniso.norm()}
    nnz_W = W00.getInfo(PETSc.Mat.InfoType.GLOBAL_SUM)["nz_used"]
    fused_err = max(
        float(np.abs(block_out.getDenseArray()[:, c] - three_out[c].getArray()).max(initial=0))
        for c in range(3)
    )
    fused_err = comm.allreduce(fused_err, op=MPI.MAX)

    def mib_per_rank(nbytes):
        return comm.allreduce(nbytes, op=MPI.MAX) / 2**20

    def geom_bytes(op):
        g = getattr(op, "geom", None)
        if g is None:
            return 0
        return sum(a.nbytes for a in vars(g).values() if isinstance(a, np.ndarray))

    def mat_bytes(op):  # AIJ storage: 8 B value + 4 B column index per nonzero, + row pointers
        mats = list(op.G) + list(op.W.values())
        info = [A.getInfo(PETSc.Mat.InfoType.LOCAL) for A in mats]
        return sum(i["nz_allocated"] * (8 + PETSc.IntType(0).nbytes) for i in info) + sum(
            4 * (particles.n_local + 1) for _ in mats
        )

    retained = {
        "iso_pair_geometry": mib_per_rank(geom_bytes(iso)),
        "iso_mats": mib_per_rank(mat_bytes(iso)),
        "aniso_pair_geometry": mib_per_rank(geom_bytes(aniso)),
        "aniso_mats": mib_per_rank(mat_bytes(aniso)),
    }
    rss["final"] = _maxrss_mib()
    rss_max = {k: comm.allreduce(v, op=MPI.MAX) for k, v in rss.items()}
    rss_per_rank = comm.allgather(rss["final"])

    setup_total = t_partition + t_iso["neighbours"] + t_iso["weights"] + t_iso["assembly"]
    result = {
        "ranks": size,
        "n_target": n_target,
        "particles": summary["particles"],
        "nx": nx,
        "generate": t_gen,
        "partition": t_partition,
        "iso": t_iso,
        "aniso": t_aniso,
        "setup_total": setup_total,
        "setup_total_aniso": t_partition + sum(t_aniso[k] for k in ("neighbours", "weights",
                                                                      "assembly")),
        "load_balance": summary["load_balance_max_over_mean"],
        "per_rank": summary["per_rank"],
        "ghosts_per_rank": summary["ghosts_per_rank"],
        "pairs": int(iso.n_pairs),
        "pairs_per_particle": iso.n_pairs / summary["particles"],
        "nnz_W00": int(nnz_W),
        "apply": apply,
        "reps": reps,
        "ratio_iso": apply["div_k_grad_iso"]["median"] / apply["matmult_W00"]["median"],
        "ratio_aniso": apply["div_k_grad_aniso"]["median"] / apply["matmult_W00"]["median"],
        "norms": norms,
        "maxrss_mib": rss_max,
        "retained_mib": retained,
        "cpu_share_setup": cpu_share_setup,
        "cpu_share_apply": cpu_share_apply,
        "fused_ratio": apply["matmult_W00_x3"]["median"] / apply["matmatmult_W00_dense3"]["median"],
        "fused_max_abs_diff": fused_err,
        "maxrss_mib_per_rank": rss_per_rank,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "loadavg": os.getloadavg(),
    }
    block.destroy()
    block_out.destroy()
    iso.destroy()
    aniso.destroy()
    particles.destroy()
    return result


# --------------------------------------------------------------------------------------------
# driver
# --------------------------------------------------------------------------------------------
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _nproc() -> str:
    # not `nproc`: it honours OMP_NUM_THREADS, which the Makefile sets to 1
    return str(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count())


def _mem_total_gib() -> float:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return float("nan")


def run_case(n: int, ranks: int, reps: int, seed: int, timeout: float, mpiexec: str) -> dict:
    cmd = [mpiexec, "-n", str(ranks), sys.executable, "-m", "mpi4py", str(Path(__file__)),
           "--worker", "--n", str(n), "--reps", str(reps), "--seed", str(seed)]
    env = {**os.environ, **MPI_ENV}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout,
                              cwd=REPO)
    except subprocess.TimeoutExpired:
        return {"ranks": ranks, "n_target": n, "error": f"timeout after {timeout:.0f} s",
                "load_before": load_before}
    wall = time.perf_counter() - t0
    for line in proc.stdout.splitlines():
        if line.startswith(JSON_TAG):
            res = json.loads(line[len(JSON_TAG):])
            res.update(process_wall=wall, load_before=load_before)
            return res
    tail = (proc.stderr.strip().splitlines() or ["(no stderr)"])[-5:]
    return {"ranks": ranks, "n_target": n, "error": f"rc={proc.returncode}: " + " | ".join(tail),
            "load_before": load_before}


def _ms(t: float) -> str:
    return f"{1e3 * t:.2f}"


def _s(t: float) -> str:
    return f"{t:.2f}"


def tables(results: list[dict]) -> tuple[str, str, str]:
    ok = [r for r in results if "error" not in r]
    setup = [
        "| N | ranks | partition [s] | neighbours [s] | weights [s] | assembly [s] | "
        "set-up total [s] | aniso set-up total [s] | load balance max/mean | ghosts/rank | "
        "pairs/particle | peak RSS/rank [MiB] | CPU share |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in ok:
        setup.append(
            f"| {r['particles']:,} | {r['ranks']} | {_s(r['partition'])} | "
            f"{_s(r['iso']['neighbours'])} | {_s(r['iso']['weights'])} | "
            f"{_s(r['iso']['assembly'])} | **{_s(r['setup_total'])}** | "
            f"{_s(r['setup_total_aniso'])} | {r['load_balance']:.4f} | "
            f"{max(r['ghosts_per_rank']):,} | {r['pairs_per_particle']:.2f} | "
            f"{r['maxrss_mib']['final']:.0f} | {r['cpu_share_setup']:.2f} |"
        )
    apply = [
        "| N | ranks | (a) MatMult W_xx [ms] | (b) div_k_grad iso [ms] | "
        "(c) div_k_grad aniso [ms] | (b)/(a) | (c)/(a) | reps | "
        "3 MatMults W_xx [ms] | 1 MatMatMult W_xx·[N×3] [ms] | speed-up | CPU share |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in ok:
        a = r["apply"]
        apply.append(
            f"| {r['particles']:,} | {r['ranks']} | {_ms(a['matmult_W00']['median'])} | "
            f"{_ms(a['div_k_grad_iso']['median'])} | {_ms(a['div_k_grad_aniso']['median'])} | "
            f"**{r['ratio_iso']:.1f}** | **{r['ratio_aniso']:.1f}** | {r['reps']} | "
            f"{_ms(a['matmult_W00_x3']['median'])} | {_ms(a['matmatmult_W00_dense3']['median'])} | "
            f"{r['fused_ratio']:.2f} | {r['cpu_share_apply']:.2f} |"
        )
    memory = [
        "| N | ranks | after partition | after iso operators | after aniso operators | "
        "final, per rank | iso Mats | iso pair geometry | aniso Mats | aniso pair geometry |"
        " iso set-up peak B/pair |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in ok:
        m, k = r["maxrss_mib"], r["retained_mib"]
        peak_b_pair = (m["iso_operators"] - m["particles"]) * 2**20 * r["ranks"] / r["pairs"]
        per = ", ".join(f"{v:.0f}" for v in r["maxrss_mib_per_rank"])
        memory.append(
            f"| {r['particles']:,} | {r['ranks']} | {m['particles']:.0f} | "
            f"{m['iso_operators']:.0f} | {m['aniso_operators']:.0f} | {per} | "
            f"{k['iso_mats']:.0f} | {k['iso_pair_geometry']:.0f} | {k['aniso_mats']:.0f} | "
            f"{k['aniso_pair_geometry']:.0f} | {peak_b_pair:.0f} |"
        )
    for r in results:
        if "error" in r:
            line = f"| {r['n_target']:,} | {r['ranks']} | failed: {r['error']} |"
            setup.append(line)
            apply.append(line)
    return "\n".join(setup), "\n".join(apply), "\n".join(memory)


def derived(results: list[dict]) -> str:
    """Scaling figures computed from the measured table (largest vs smallest N, 1 vs p ranks)."""
    ok = [r for r in results if "error" not in r]
    phases = [("partition", lambda r: r["partition"]),
              ("neighbours", lambda r: r["iso"]["neighbours"]),
              ("weights", lambda r: r["iso"]["weights"]),
              ("assembly", lambda r: r["iso"]["assembly"]),
              ("set-up total", lambda r: r["setup_total"]),
              ("MatMult W_xx", lambda r: r["apply"]["matmult_W00"]["median"]),
              ("div_k_grad iso", lambda r: r["apply"]["div_k_grad_iso"]["median"]),
              ("div_k_grad aniso", lambda r: r["apply"]["div_k_grad_aniso"]["median"])]
    lines = []
    ranks = sorted({r["ranks"] for r in ok})
    by = {(r["ranks"], r["particles"]): r for r in ok}
    for p in ranks:
        ns = sorted(n for q, n in by if q == p)
        if len(ns) >= 2:
            a, b = by[(p, ns[0])], by[(p, ns[-1])]
            head = (f"Growth from N = {ns[0]:,} to {ns[-1]:,} (×{ns[-1] / ns[0]:.1f} particles) "
                    f"on {p} rank(s): ")
            lines.append("- " + head + ", ".join(f"{name} ×{f(b) / f(a):.1f}" for name, f in phases
                                                 if f(a) > 0) + ".")
    for n in sorted({r["particles"] for r in ok}):
        for p in ranks[1:]:
            if (1, n) in by and (p, n) in by:
                a, b = by[(1, n)], by[(p, n)]
                lines.append(f"- N = {n:,}, speed-up 1 → {p} ranks: " + ", ".join(
                    f"{name} {f(a) / f(b):.2f}" for name, f in phases if f(b) > 0) + ".")
    for r in ok:
        t = {name: f(r) for name, f in phases[1:4]}
        top = max(t, key=t.get)
        lines.append(f"- N = {r['particles']:,}, {r['ranks']} rank(s): largest set-up phase "
                     f"*{top}* ({100 * t[top] / r['setup_total']:.0f} % of the set-up); set-up "
                     f"{1e6 * r['setup_total'] * r['ranks'] / r['pairs']:.2f} µs per pair × rank;"
                     " "
                     f"set-up = {r['setup_total'] / r['apply']['div_k_grad_iso']['median']:.0f} "
                     "isotropic ∇·(k∇H) applications.")
    return "\n".join(lines)


def write_doc(results: list[dict], command: str, started: str, path: Path) -> None:
    setup, apply, memory = tables(results)
    ok = [r for r in results if "error" not in r]
    petsc = ok[0]["petsc"] if ok else "unknown"
    try:
        import petsc4py

        p4p = petsc4py.__version__
    except ImportError:
        p4p = "unknown"
    loads = "; ".join(
        f"N={r.get('particles', r['n_target']):,}/{r['ranks']} rank(s): "
        + " ".join(f"{v:.2f}" for v in r["load_before"])
        for r in results
    )
    text = f"""# Performance of the SPH operators

*Generated by `bench/bench_operators.py` — do not edit by hand; rerun the script.*

Benchmark of project issue 2, deliverable 8: set-up time (partition + neighbour search +
assembly) of the 2D operators and the cost of one ∇·(k∇H) application (eqs. 54–57, DESIGN.md
"operator algebra") relative to one MatMult of a pair-weight Mat of the same size, measured in
the same run on the same particles.

## Machine and run

| | |
|---|---|
| date | {started} |
| CPU | {_cpu_model()} |
| cores available | {_nproc()} |
| memory | {_mem_total_gib():.1f} GiB |
| PETSc / petsc4py | {petsc} / {p4p} |
| Python / numpy | {platform.python_version()} / {np.__version__} |
| load average (1, 5, 15 min) before each case | {loads} |

The machine may be shared with other jobs: the load averages above and the *CPU share* columns
below say how busy it was. Each case is set up once per run (single shot); apply times are
medians over the repetitions.

Reproduce (from the repository root):

```
{command}
```

## Particles

Jittered square lattice on the unit square: `nx = round(sqrt(N))`, `dx = 1/nx`, each
particle moved by up to ±0.2·dx per axis (a counter-based hash of its global id, so the set
does not depend on the number of ranks), V = dx², h = 1.3·dx, cubic spline kernel (support
2h), scheme `lian2021` (eq. 52). Each rank generates only its own block of global ids
(`sphpetsc.sph.particles.lattice_slice`);
`DistributedParticles(partition="rcb")` then re-partitions them.

## Set-up

Seconds, MAX over ranks. *partition* = the `DistributedParticles` constructor (RCB + DMSwarm
migrate + halo exchange, barriers around it); *neighbours*, *weights*, *assembly* =
`SPHOperators.timings` of the isotropic operators (components xx, yy: `G[x]`, `G[y]`,
`W[xx]`, `W[yy]`); *set-up total* = their sum. *aniso set-up total* is the same for
`anisotropic=True` (adds `W[xy]`). Load balance = max/mean owned particles per rank.
*CPU share* = CPU time / wall time of the partition + isotropic set-up, MIN over ranks: below
1 the operating system gave the core to other jobs and the times are inflated.

{setup}

## Apply

Median over ranks-MAX of the repetitions (barrier before and after each call; the three
operations interleaved so they see the same machine load). (a) one `W[(0,0)].mult(x, y)`;
(b) one `div_k_grad` with k_xx, k_yy (3 MatMults per component + 2 gradient MatMults for the
eq. 57 correction: 8 MatMults); (c) one `div_k_grad` with `anisotropic=True` and k_xy ≠ 0
(11 MatMults). The last columns time the three products W H, W(kH), W k of one component as
3 MatMults and as one MatMatMult of W with a dense N×3 block (same numbers, W read once).
*CPU share* as above, over the timed repetitions.

Reading the ratios: (b) and (c) cannot be below the number of MatMults they do (8 and 11; the
`G` Mats have one more nonzero per row than `W`) — the rest is vector work and Python call
overhead. When one `W` fits in the last-level cache but the 4–5 Mats of `div_k_grad` together
do not (small N), the lone MatMult (a) runs from cache and the ratios come out larger; at
the largest N everything streams from memory and the ratio is the out-of-cache one. With a
CPU share well below 1 on several ranks, a descheduled rank stalls the ghost exchange of each
MatMult the others wait in; the ratios of such rows are unreliable.

{apply}

## Peak memory per rank

`ru_maxrss` in MiB (MAX over ranks; peak so far at each point of the run: both the isotropic
and the anisotropic operators are alive at the end).

{memory}

*iso/aniso Mats* = AIJ storage of `G[x], G[y]` and the `W` Mats (12 B per nonzero + row
pointers); *pair geometry* = the arrays of `SPHOperators.geom` kept after assembly (0 since
the engine drops them unless `keep_geometry=True`); both MiB
per rank (MAX). *iso set-up peak B/pair* = (peak RSS after the isotropic set-up − peak after
partition) × ranks / pairs: the high-water mark of `SPHOperators` construction per pair.

## Derived (computed by the script from the tables above)

{derived(results)}
"""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e5, 3e5, 1e6],
                    help="target particle counts (default: 1e5 3e5 1e6)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reps", type=int, default=30, help="apply repetitions (>= 20)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=1800.0, help="per case, seconds")
    ap.add_argument("--mpiexec", default="mpiexec")
    ap.add_argument("--output", type=Path, default=DOC)
    ap.add_argument("--no-doc", action="store_true", help="print only, do not write the doc")
    ap.add_argument("--json", type=Path, help="also dump the raw results here")
    ap.add_argument("--from-json", type=Path, metavar="FILE",
                    help="do not measure: rewrite the doc from results saved with --json")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.worker:
        sys.path.insert(0, str(REPO))
        res = run_worker(args.n, args.reps, args.seed)
        if _mpi().COMM_WORLD.rank == 0:
            print(JSON_TAG + json.dumps(res), flush=True)
        return

    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        if isinstance(saved, list):  # bare result list: run with the default command
            written = datetime.datetime.fromtimestamp(args.from_json.stat().st_mtime)
            saved = {
                "results": saved,
                "command": ".venv/bin/python bench/bench_operators.py",
                "started": written.astimezone().strftime("%Y-%m-%d %H:%M %Z")
                + " (results written)",
            }
        write_doc(saved["results"], saved["command"], saved["started"], args.output)
        print(f"wrote {args.output} from {args.from_json}")
        return

    started = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    command = " ".join(
        [".venv/bin/python", "bench/bench_operators.py"]
        + (["--sizes", *[str(int(s)) for s in args.sizes]] if args.sizes != [1e5, 3e5, 1e6]
           else [])
        + (["--ranks", *map(str, args.ranks)] if args.ranks != [1, 2] else [])
        + (["--reps", str(args.reps)] if args.reps != 30 else [])
    )
    results = []
    for n in sorted(int(s) for s in args.sizes):
        for ranks in args.ranks:
            print(f"running N={n:,} on {ranks} rank(s) ...", flush=True)
            r = run_case(n, ranks, args.reps, args.seed, args.timeout, args.mpiexec)
            if "error" in r:
                print(f"  FAILED: {r['error']}", flush=True)
            else:
                print(f"  set-up {r['setup_total']:.2f} s, ratios {r['ratio_iso']:.1f} / "
                      f"{r['ratio_aniso']:.1f}, peak {r['maxrss_mib']['final']:.0f} MiB/rank, "
                      f"process {r['process_wall']:.1f} s", flush=True)
            results.append(r)
    setup, apply, memory = tables(results)
    print("\n" + setup + "\n\n" + apply + "\n\n" + memory)
    if args.json:
        args.json.write_text(
            json.dumps({"started": started, "command": command, "results": results}, indent=1)
        )
    if not args.no_doc:
        write_doc(results, command, started, args.output)
        print(f"\nwrote {args.output}")
    print("reproduce: " + shlex.join(shlex.split(command)))


if __name__ == "__main__":
    main()
