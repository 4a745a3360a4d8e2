"""What one Newton iteration costs outside the Krylov solver (issue 10, deliverable 4).

    python bench/newton_cost.py [--sizes 1e5,1e6,4e6] [--ranks 2]   -> docs/newton-cost.md

Each size is one ``mpiexec`` run of this file as a worker on ``cases/ponded_box.py`` (the hard
unsaturated scene: two backward-Euler Newton steps of dt = 1e-3 day, sphpetsc's default
solver). Reported per Newton iteration, in units of one MatMult of W on the same particles:
the residual (all its evaluations, line-search ones included), the Jacobian, the PC set-up and
KSPSolve, from PETSc's event log of the run.

Then, at the run's last iterate and in the same process, two comparisons each measured in the
same run (medians of 5, each timed between barriers, a PC set-up between Jacobians as in a
Newton iteration, so that freed memory is churned as in the run):

* the isotropic Jacobian in place (sphpetsc.time.jacobian) against the three-scaled-copies
  assembly it replaced (re-implemented here: a fresh work Mat per Jacobian, 8 passes over the
  values); both Mats are compared entry by entry;
* the soil curves (van Genuchten: S_r, k_r, dS_r/dh and dk_r/dh) in one pass, as the Newton
  residual now evaluates them, against the residual's pass without dk_r/dh followed by the
  Jacobian's own pass (what sphpetsc did before).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))
ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
       "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1"}


def three_copies(P, W, WH, k, dk, H, kvec, tmp):
    """The Newton off-diagonal assembly of sphpetsc before this change (for comparison)."""
    from petsc4py import PETSc

    same = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
    Wt = W.duplicate(copy=False)
    WH.copy(P, structure=same)
    kvec.getArray()[:] = -k
    P.diagonalScale(kvec, None)
    W.copy(Wt, structure=same)
    kvec.getArray()[:] = k + H * dk
    Wt.diagonalScale(None, kvec)
    P.axpy(-0.5, Wt, structure=same)
    W.copy(Wt, structure=same)
    kvec.getArray()[:] = dk
    tmp.getArray()[:] = H
    Wt.diagonalScale(tmp, kvec)
    P.axpy(0.5, Wt, structure=same)
    Wt.destroy()


def worker(n: float):
    import petsc4py

    petsc4py.init([sys.argv[0], "-seepage_progress", "1e9"])
    import io
    from contextlib import redirect_stderr, redirect_stdout

    import numpy as np
    from mpi4py import MPI
    from petsc4py import PETSc

    import ponded_box
    from sphpetsc.problem import SeepageProblem
    from sphpetsc.time import ImplicitSolver
    from sphpetsc.time.jacobian import isotropic_offdiagonal

    comm = MPI.COMM_WORLD
    pb = SeepageProblem(ponded_box.scene(dx=10.0 / round(np.sqrt(n)), t_end=1.0, n_out=1),
                        comm=comm)
    sim = ImplicitSolver(pb, dt0=1e-3, dt_max=1e-3, rtol=0.0)
    sim.grow = 1.0
    PETSc.Log.begin()
    t0 = time.perf_counter()
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        s = sim.run(None, t_end=2e-3)
    res = {"particles": pb.p.n_global, "ranks": comm.size, "wall": time.perf_counter() - t0,
           "newton": s["nonlinear_iterations"], "ksp": s["linear_iterations"],
           "pc": s["pc_type"]}
    ev = {}
    for name in ("implicit_residual", "implicit_jacobian", "PCSetUp", "KSPSolve"):
        info = PETSc.Log.Event(name).getPerfInfo()
        ev[name] = {"time": comm.allreduce(info["time"], op=MPI.MAX), "count": info["count"]}
    res["events"] = ev

    def median(fn, reps=5, between=None):
        walls = []
        for _ in range(reps):
            comm.Barrier()
            t = time.perf_counter()
            fn()
            comm.Barrier()
            walls.append(time.perf_counter() - t)
            if between is not None:
                between()
        return float(np.median(walls))

    W = next(iter(pb.ops.W.values()))
    WH = pb.ops.laplacian_head_operator(pb.correct.getArray(readonly=True))
    X = pb.p.global_vector(sim.h_final)
    Y = pb.p.global_vector()
    res["matmult"] = median(lambda: W.mult(X, Y), reps=20)
    st = pb.state(sim.h_final.copy(), derivatives=True)
    ksat = pb.ksat[:, 0, 0]
    k, dk, H = st.kr * ksat, st.dkr * ksat, st.H
    kvec, tmp = pb.p.global_vector(), pb.p.global_vector()
    ksp = sim.snes.getKSP()
    P_new, P_old = W.duplicate(copy=False), W.duplicate(copy=False)
    sim._jacobian(None, X, sim.J, sim.J)
    Jc = sim.J.copy()

    def pc_setup(_P):  # a Newton iteration's PC set-up between two Jacobians (hypre's memory)
        Jc.scale(1.0)  # a new Mat state: the PC is rebuilt
        ksp.setOperators(Jc, Jc)
        ksp.getPC().setUp()

    walls = {"new": [], "old": []}
    for _ in range(5):
        for key, P, fn in (
                ("new", P_new, lambda: isotropic_offdiagonal(P_new, W, WH, k, dk, H, kvec, tmp,
                                                             comm)),
                ("old", P_old, lambda: three_copies(P_old, W, WH, k, dk, H, kvec, tmp))):
            comm.Barrier()
            t = time.perf_counter()
            fn()
            P.assemble()
            comm.Barrier()
            walls[key].append(time.perf_counter() - t)
            pc_setup(P)
    res["jac_new"] = float(np.median(walls["new"]))
    res["jac_old"] = float(np.median(walls["old"]))
    D = P_old.copy()
    D.axpy(-1.0, P_new)
    res["jac_diff"] = D.norm(PETSc.NormType.INFINITY) / P_old.norm(PETSc.NormType.INFINITY)
    soil = pb.retention.parts[0][0]
    h = sim.h_final.copy()
    res["soil_one"] = median(lambda: soil.state(h, derivatives=True))
    res["soil_two"] = median(lambda: (soil.state(h, derivatives=False), soil.newton_terms(h)))
    if comm.rank == 0:
        print("JSON " + json.dumps(res), flush=True)


def write_doc(rows: list, out: Path):
    L = ["# One Newton iteration outside the Krylov solver", "",
         f"Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on this machine "
         f"({os.cpu_count()} cores) by `bench/newton_cost.py`. Each row is one `mpiexec` run on "
         "`cases/ponded_box.py` (10 m box of van Genuchten soil at h = -z, ponded top), two "
         "backward-Euler Newton steps of dt = 1e-3 day, sphpetsc's default solver (GMRES + "
         "hypre BoomerAMG from 20,000 particles). *MM*: one MatMult of W on the same "
         "particles, measured in the same run; the costs are per Newton iteration, in MMs. "
         "*residual*: all evaluations of the iteration (the backtracking line search adds some; "
         "*F/it* is their number per iteration).", "",
         "| N | ranks | Newton its | KSP its | F/it | MM [ms] | residual | Jacobian | "
         "residual + Jacobian | PC set-up | KSPSolve | wall [s] |",
         "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        nn, mm, ev = r["newton"], r["matmult"], r["events"]

        def per(name):
            return ev[name]["time"] / nn / mm
        L.append(f"| {r['particles']:,} | {r['ranks']} | {nn} | {r['ksp']} | "
                 f"{ev['implicit_residual']['count'] / nn:.2f} | {1e3 * mm:.2f} | "
                 f"{per('implicit_residual'):.1f} | {per('implicit_jacobian'):.1f} | "
                 f"**{per('implicit_residual') + per('implicit_jacobian'):.1f}** | "
                 f"{per('PCSetUp'):.1f} | {per('KSPSolve'):.1f} | {r['wall']:.1f} |")
    both = [r["events"]["implicit_residual"]["time"] / r["newton"] / r["matmult"]
            + r["events"]["implicit_jacobian"]["time"] / r["newton"] / r["matmult"] for r in rows]
    pcs = [r["events"]["PCSetUp"]["time"] / r["newton"] / r["matmult"] for r in rows]
    over = [f"{r['particles']:,}" for r, b in zip(rows, both) if b >= 20]
    L += ["", f"Reading: residual and Jacobian together cost {min(both):.1f}–{max(both):.1f} "
          "MatMults per Newton iteration over these sizes (issue 10 asks for under 20: "
          + ("met at every size" if not over else "not met at N = " + ", ".join(over))
          + f"). The PC set-up is not in them: it adds {min(pcs):.1f}–{max(pcs):.1f} MatMults "
          "per iteration (PETSc logs PCSetUp apart from KSPSolve), so that everything outside "
          f"the Krylov iterations is {min(b + c for b, c in zip(both, pcs)):.1f}–"
          f"{max(b + c for b, c in zip(both, pcs)):.1f}. The residual's share grows with the "
          "line search's extra evaluations (*F/it*: the wetting front's backtracking). This "
          "machine's speed varies by up to 3x within minutes: MM is measured in the same run "
          "as the costs but not at the same moment, and a repeated run moves these ratios by "
          "several MMs.", ""]
    L += ["", "## Same-run comparisons at the last iterate", "",
          "*Jacobian*: the off-diagonal assembly in place in one Mat (sphpetsc.time.jacobian: 6 "
          "passes, no work Mat) against three scaled copies of W with a fresh work Mat (8 passes "
          "and a MatDuplicate: sphpetsc before 2026-12-22); *|ΔP|/|P|*: their difference, max "
          "norm. *Soil*: S_r, k_r, dS_r/dh and dk_r/dh of the van Genuchten soil in one pass (the "
          "Newton residual's, since 2026-12-22) against a pass without dk_r/dh and the "
          "Jacobian's own pass (before). Medians of 5, in ms and in MMs.", "",
          "| N | ranks | Jacobian in place | three copies | ratio | \\|ΔP\\|/\\|P\\| | "
          "soil, one pass | two passes | ratio |",
          "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        mm = r["matmult"]
        L.append(f"| {r['particles']:,} | {r['ranks']} | {1e3 * r['jac_new']:.1f} "
                 f"({r['jac_new'] / mm:.1f}) | {1e3 * r['jac_old']:.1f} "
                 f"({r['jac_old'] / mm:.1f}) | {r['jac_new'] / r['jac_old']:.2f} | "
                 f"{r['jac_diff']:.1e} | {1e3 * r['soil_one']:.1f} "
                 f"({r['soil_one'] / mm:.1f}) | {1e3 * r['soil_two']:.1f} "
                 f"({r['soil_two'] / mm:.1f}) | {r['soil_one'] / r['soil_two']:.2f} |")
    L.append("")
    out.write_text("\n".join(L))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="1e5,1e6,4e6")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--worker", type=float, default=None)
    ap.add_argument("--json", default=str(ROOT / "out" / "bench_newton_cost.json"))
    ap.add_argument("--doc", default=str(ROOT / "docs" / "newton-cost.md"))
    a = ap.parse_args()
    if a.worker is not None:
        worker(a.worker)
        return
    rows = []
    for n in [float(v) for v in a.sizes.split(",")]:
        cmd = ["mpiexec", "-n", str(a.ranks), sys.executable, str(Path(__file__).resolve()),
               "--worker", str(n)]
        print(f"N = {n:g} on {a.ranks} ranks", flush=True)
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                           env=dict(os.environ, **ENV), timeout=7200)
        line = [ln for ln in p.stdout.splitlines() if ln.startswith("JSON ")]
        if not line:
            raise SystemExit(f"worker failed:\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}")
        rows.append(json.loads(line[0][5:]))
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(rows, indent=1))
    write_doc(rows, Path(a.doc))
    print(Path(a.doc).read_text())


if __name__ == "__main__":
    main()
