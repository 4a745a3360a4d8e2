"""Large dams on many ranks (issue 10): memory, scaling, generation, linear solvers, output.

Runs every measurement in its own ``mpiexec`` subprocess (``bench/scale_worker.py``: ru_maxrss
is then the peak of that configuration alone) and writes ``docs/scaling.md``:

* memory per rank and per particle at 1e6, 2e6 (1 and 2 ranks) and 4e6 (2 ranks), with where
  the bytes go; the 2-rank / 1-rank ratio of the per-rank peak at 2e6;
* strong scaling 1 -> 2 ranks at 1e6: set-up and a fixed number of explicit rate
  evaluations, and the cost of div(k grad H) in MatMults of W;
* parallel Lloyd generation: particles per second per core at 1e6 and 4e6;
* the linear solver on the ponded box (cases/ponded_box.py) at 1e4 ... 4e6 particles on
  2 ranks: KSP iterations per Newton step for four preconditioners, and one Newton
  iteration broken down in MatMults of W;
* HDF5 output of 4e6 particles, serial token scheme against MPI-IO;
* a cost model for a 1e8-particle dam on 64-1024 ranks built from these per-rank figures.

Usage::

    .venv/bin/python bench/large_scale.py [--quick] [--only memory,solver,...]

``--quick`` uses 1e5/2e5 particles (a few minutes) to check the script itself.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORKER = ROOT / "bench" / "scale_worker.py"
DOC = ROOT / "docs" / "scaling.md"
ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
       "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1",
       "OPENBLAS_NUM_THREADS": "1"}

PCS = {
    "ILU / block Jacobi": ["-pc_type", "bjacobi"],
    "GAMG, Chebyshev/Jacobi smoothing (PETSc's defaults)": [
        "-pc_type", "gamg", "-mg_levels_ksp_type", "chebyshev", "-mg_levels_pc_type", "jacobi"],
    "GAMG, SOR smoothing (sphpetsc's default without hypre)": ["-pc_type", "gamg"],
    "hypre BoomerAMG (sphpetsc's default from 20,000 particles)": ["-pc_type", "hypre"],
    # the preconditioner kept for two Newton iterations: PC set-up halves, KSP grows (one size)
    "hypre BoomerAMG, rebuilt every 2nd Newton iteration": [
        "-pc_type", "hypre", "-snes_lag_preconditioner", "2"],
}
#: configurations measured at one size only (a comparison, not a weak-scaling row)
ONE_SIZE = {"hypre BoomerAMG, rebuilt every 2nd Newton iteration": 1e6}
DEFAULT_LARGE = "hypre BoomerAMG (sphpetsc's default from 20,000 particles)"
GAMG_SOR = "GAMG, SOR smoothing (sphpetsc's default without hypre)"
#: the Muskat dam at a large step: where ILU's iteration count grows like 1/dx
DAM_DX = {"ILU / block Jacobi": (0.02, 0.01, 0.005),
          GAMG_SOR: (0.02, 0.01, 0.005, 0.0025),
          DEFAULT_LARGE: (0.02, 0.01, 0.005, 0.0025)}


def run(np_: int, args: list[str], timeout: float = 7200) -> dict:
    env = dict(os.environ)
    env.update(ENV)
    cmd = [shutil.which("mpiexec"), "-n", str(np_), sys.executable, "-m", "mpi4py", str(WORKER),
           *map(str, args)]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                           cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:g} s"}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("JSON ")]
    if p.returncode != 0 or not lines:
        err = [ln for ln in (p.stdout + p.stderr).splitlines()
               if "error" in ln.lower() and "MCA parameter" not in ln]
        return {"error": (err or p.stderr.strip().splitlines() or ["?"])[-1][:300]}
    r = json.loads(lines[-1][5:])
    r["total_wall"] = time.perf_counter() - t0
    return r


def bytes_table(r: dict, title: str, *, solver: str, solver_rest: str, setup: str) -> list:
    """The "where the bytes go" table of one implicit worker run (its phases' resident sets
    and the sizes it measured), per rank and per particle, as Markdown lines."""
    b, cur, ph = r["bytes"], r["held_mib"], r["rss_mib"]
    per_rank = r["particles"] / r["ranks"]
    mib = 2.0 ** 20
    rows = [("Python, numpy, PETSc and MPI at start", cur["start"] * mib),
            (f"operator Mats ({r.get('mat_label', 'G_x, G_y, W')})", b["mats"]),
            ("particle arrays", b["particle_arrays"]),
            ("the rest of the problem (its arrays and Vecs, allocator slack)",
             (cur["problem"] - cur["start"]) * mib - b["mats"] - b["particle_arrays"]),
            (solver, b["solver_mats"]),
            (solver_rest, (cur["solver"] - cur["problem"]) * mib - b["solver_mats"]),
            ("stepping, at its peak: the Jacobian's scratch Mat, the preconditioner, "
             "Krylov Vecs, retention arrays", (ph["steps"] - cur["solver"]) * mib)]
    L = [title, "", "| item | bytes/rank | bytes/particle |", "|---|---:|---:|"]
    L += [f"| {name} | {v:,.0f} | {v / per_rank:,.0f} |" for name, v in rows]
    return L + [f"| **peak RSS** | **{ph['steps'] * mib:,.0f}** | "
                f"**{ph['steps'] * mib / per_rank:,.0f}** |",
                f"| ({setup}) | {ph['problem'] * mib:,.0f} | "
                f"{ph['problem'] * mib / per_rank:,.0f} |", ""]


def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def fmt(x, spec=".3g"):
    return "–" if x is None else format(x, spec)


def dam_run(dx: float, timeout: float, log: bool = False, options=()) -> dict:
    """cases/zoned_dam.py on 2 ranks to 400 days (its default): the summary's figures,
    peak memory included."""
    out = ROOT / "out" / f"bench_zoned_dam_{dx:g}"
    cmd = [shutil.which("mpiexec"), "-n", "2", sys.executable, "-m", "sphpetsc",
           str(ROOT / "cases" / "zoned_dam.py"), "-o", str(out), "--overwrite", "--dx", str(dx),
           "-seepage_progress", "300" if log else "1e9", *options]
    env = dict(os.environ)
    env.update(ENV)
    print(f"zoned dam dx={dx:g} (load {load()})", flush=True)
    t0 = time.perf_counter()
    logfile = ROOT / "out" / f"bench_zoned_dam_{dx:g}.log"  # progress lines of a long run
    with open(logfile, "w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                             env=env)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            # the graceful stop: SIGUSR1 to mpiexec reaches every rank, which finish the step,
            # write a checkpoint and the summary (status "interrupted") and exit with 130
            p.send_signal(signal.SIGUSR1)
            try:
                p.wait(timeout=900)
            except subprocess.TimeoutExpired:
                p.kill()
                return {"dx": dx, "error": f"timeout after {timeout:g} s, no checkpoint"}
    wall = time.perf_counter() - t0
    stdout = logfile.read_text()
    if not log:
        logfile.unlink()
    sfile = out / "summary.json"
    if p.returncode not in (0, 130) or not sfile.is_file():
        return {"dx": dx, "error": stdout[-300:]}
    r = dam_result(sfile, dx, wall, options)
    shutil.rmtree(out, ignore_errors=True)
    return r


def dam_result(sfile: Path, dx: float, wall, options=()) -> dict:
    """The figures of a zoned-dam run from its summary.json (a run that was stopped and
    continued from its checkpoints sums its wall time and counts over the segments)."""
    s = json.loads(sfile.read_text())
    last = s["water_balance"][-1]
    r = {"dx": dx, "total_wall": wall, "t_end": s["t_final"], "ranks": s.get("n_ranks", 2),
         "options": " ".join(options), "restarted": s.get("restarted_from") is not None,
         "through_flow": None, **{k: s.get(k) for k in (
             "n_particles", "steps", "rejected_steps", "nonlinear_iterations",
             "linear_iterations", "wall_time", "output_wall_time", "water_balance_error",
             "storage_rate_rel", "pc_type", "status", "peak_memory_mib")}}
    if len(s["water_balance"]) >= 2:
        a = s["water_balance"][-2]
        r["through_flow"] = (last["seepage_out"] - a["seepage_out"]) / (last["time"] - a["time"])
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only",
                    default="comm,memory,generation,quality,solver,dam_solver,output,dam")
    ap.add_argument("--big-dam-dx", type=float, default=1.0 / 136,
                    help="spacing of the big zoned-dam run (--only big_dam): 1/136 m gives "
                    "4.25e6 particles and divides the crest height, base and crest ends (the "
                    "lattice tags a face only within 0.75 dx: issue 11)")
    ap.add_argument("--big-dam-options", default="-pc_type hypre",
                    help="PETSc options of the big dam (hypre: 7 GMRES iterations per Newton "
                    "iteration on the zoned dam at 2.3e4 particles against 28 with GAMG)")
    ap.add_argument("--big-dam-timeout", type=float, default=4 * 3600,
                    help="s; then SIGUSR1: the run stops with a checkpoint and its summary")
    ap.add_argument("--big-dam-from", default=None,
                    help="directory of a finished big zoned-dam run (run by hand, possibly "
                    "continued with -seepage_restart): record its summary as the big_dam row "
                    "instead of running it")
    ap.add_argument("--solver-sizes", default=None,
                    help="comma-separated N of the solver section to (re)measure; the rows "
                    "of other sizes are kept from the JSON")
    ap.add_argument("--json", default=str(ROOT / "out" / "bench_large_scale.json"))
    a = ap.parse_args()
    only = set(a.only.split(","))
    big = [1e5, 2e5] if a.quick else [1e6, 2e6]
    results = {"machine": {"cpu": platform.processor() or platform.machine(),
                           "cores": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M UTC",
                                                                           time.gmtime())},
               "comm": {}, "memory": [], "generation": [], "solver": [], "output": [],
               "quality": [], "dam_solver": [], "dam": [], "big_dam": []}
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    old = {}
    if Path(a.json).is_file():
        old = json.loads(Path(a.json).read_text())
        for k in ("comm", "memory", "generation", "quality", "solver", "dam_solver", "output",
                  "dam", "big_dam"):
            if k not in only:
                results[k] = old.get(k, results[k])

    def save():
        Path(a.json).write_text(json.dumps(results, indent=1))

    if "comm" in only:
        results["comm"] = run(2, ["comm", 0])
        save()
    if "memory" in only:
        cases = [(n, r) for n in big for r in (1, 2)] + [(2 * big[-1], 2)]
        for n, ranks in cases:
            print(f"explicit N={n:g} ranks={ranks} (load {load()})", flush=True)
            r = run(ranks, ["explicit", n, "--steps", 20])
            r["load"] = load()
            results["memory"].append(r)
            save()
    if "generation" in only:
        for n in ([2e5, 4e5] if a.quick else [1e6, 4e6]):
            print(f"generate N={n:g} (load {load()})", flush=True)
            r = run(2, ["generate", n])
            results["generation"].append(r)
            save()
    if "quality" in only:  # parallel (2 ranks) against serial Lloyd, same N, several seeds
        results["quality"] = []
        runs = ([(1e5, 1), (1e5, 2)] if a.quick
                else [(2e5, 1), (2e5, 2), (2e5, 3), (1e6, 7)])
        for n, seed in runs:
            print(f"quality N={n:g} seed={seed} (load {load()})", flush=True)
            npz = ROOT / "out" / "bench_parallel_set.npz"
            r = run(2, ["generate", n, "--seed", seed, "--out", npz])
            if "error" in r:
                results["quality"].append({"n": n, "seed": seed, "error": r["error"]})
                continue
            p = subprocess.run([sys.executable, str(ROOT / "bench" / "quality_compare.py"),
                                str(npz), str(int(n)), str(seed),
                                *(["--same-start"] if n <= 2e5 else [])], capture_output=True,
                               text=True, cwd=ROOT, timeout=7200)
            lines = [ln for ln in p.stdout.splitlines() if ln.startswith("JSON ")]
            q = (json.loads(lines[-1][5:]) if lines
                 else {"n": n, "seed": seed, "error": p.stderr[-300:]})
            q["parallel_wall"] = r.get("wall")
            results["quality"].append(q)
            save()
    if "solver" in only:
        sizes = [1e4, 1e5] if a.quick else [1e4, 1e5, 1e6, 4e6]
        if a.solver_sizes:
            sizes = [float(v) for v in a.solver_sizes.split(",")]
            kept = [r for r in old.get("solver", [])
                    if r.get("n_requested") is not None and r["n_requested"] not in sizes]
            results["solver"] = kept
        for n in sizes:
            for name, opts in PCS.items():
                if "Chebyshev" in name and n > 1.5e6:
                    continue  # diverges from 1e5 on (see the rows below): 500 costly iterations
                if "ILU" in name and n > 1.5e6:
                    continue  # its iterations grow like 1/dx (rows below); an hour at 4e6
                if name in ONE_SIZE and n != ONE_SIZE[name]:
                    continue
                print(f"newton N={n:g} {name} (load {load()})", flush=True)
                r = run(2, ["newton", n, "--steps", 2, "--", "-seepage_max_retries", "0",
                            "-seepage_progress", "1e9", "-ksp_max_it", "500", *opts],
                        timeout=3600)
                r["pc_name"] = name
                r.setdefault("n_requested", int(n))
                results["solver"].append(r)
                results["solver"].sort(key=lambda r: (r.get("n_requested", 0),
                                                      list(PCS).index(r["pc_name"])
                                                      if r.get("pc_name") in PCS else 99))
                save()
    if "dam_solver" in only:
        results["dam_solver"] = []
        for name, dxs in DAM_DX.items():
            for dx in (dxs[:2] if a.quick else dxs):
                out = ROOT / "out" / "bench_dam_solver"
                cmd = [shutil.which("mpiexec"), "-n", "2", sys.executable, "-m", "sphpetsc",
                       str(ROOT / "cases" / "muskat_dam.py"), "-o", str(out), "--overwrite",
                       "--dx", str(dx), "--t-end", "0.05", "--out-every", "0.05",
                       "-seepage_integrator", "implicit", "-seepage_method", "newton",
                       "-seepage_dt0", "0.05", "-seepage_dt_max", "0.05",
                       "-seepage_max_retries", "0", "-snes_max_it", "6", "-ksp_max_it", "3000",
                       "-ksp_converged_reason", *PCS[name]]
                print(f"dam solver dx={dx:g} {name} (load {load()})", flush=True)
                env = dict(os.environ)
                env.update(ENV)
                t0 = time.perf_counter()
                p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env,
                                   timeout=7200)
                wall = time.perf_counter() - t0
                its = [int(ln.split()[-1]) for ln in p.stdout.splitlines()
                       if "Linear solve converged" in ln]
                bad = sum("Linear solve did not converge" in ln for ln in p.stdout.splitlines())
                n = round(1.62 / dx) * round(3.22 / dx)
                results["dam_solver"].append({"pc_name": name, "dx": dx, "particles": n,
                                              "solves": len(its) + bad, "failed_solves": bad,
                                              "its": its, "wall": wall})
                save()
        shutil.rmtree(ROOT / "out" / "bench_dam_solver", ignore_errors=True)
    if "output" in only:
        n = 4e5 if a.quick else 4e6
        for driver in ("serial", "mpio"):
            out = ROOT / "out" / f"bench_h5_{driver}"
            shutil.rmtree(out, ignore_errors=True)
            r = run(2, ["output", n, "--steps", 3, "--out", out, "--driver", driver])
            r["driver"] = driver
            results["output"].append(r)
            save()
            shutil.rmtree(out, ignore_errors=True)
    if "dam" in only:  # the zoned dam to steady state: steps and Newton iterations against N
        results["dam"] = []
        for dx in ((0.5, 0.25) if a.quick else (0.25, 0.1, 0.05, 0.025)):
            results["dam"].append(dam_run(dx, timeout=7200))
            save()
        for dx in ((0.25,) if a.quick else (0.1, 0.05)):  # the default without hypre
            results["dam"].append(dam_run(dx, timeout=7200, options=["-pc_type", "gamg"]))
            save()
    if a.big_dam_from:
        results["big_dam"] = [dam_result(Path(a.big_dam_from) / "summary.json", a.big_dam_dx,
                                         None, a.big_dam_options.split())]
        save()
    elif "big_dam" in only:  # deliverable 4: >= 4e6 particles on 2 ranks to steady state
        results["big_dam"] = [dam_run(a.big_dam_dx, timeout=a.big_dam_timeout, log=True,
                                      options=a.big_dam_options.split())]
        save()
    ms = ROOT / "docs" / "muskat-steady.md"  # explicit steps measured by bench/muskat_steady.py
    if ms.is_file():
        import re

        txt = ms.read_text()
        mn = re.search(r"\(([0-9]+) particles\)", txt)
        ml = re.search(r"^\| explicit \| ([0-9]+) \|", txt, re.M)
        if mn and ml:
            results["muskat_explicit_steps"] = {"n_particles": int(mn.group(1)),
                                                "steps": int(ml.group(1))}
    save()
    write_doc(results)


# ----------------------------------------------------------------------------------------------
def write_doc(res: dict):
    from cost_model import model_section

    m = res["machine"]
    L = ["# Large dams on many ranks: memory, scaling, solvers, output", "",
         "*Generated by `bench/large_scale.py` — do not edit by hand; rerun the script.*", "",
         f"Machine: {m['cpu']}, {m['cores']} cores, sections last (re)measured {m['date']}. Every row is one `mpiexec` run of "
         "`bench/scale_worker.py` (peak RSS = `ru_maxrss` of that run), on the ponded box of "
         "`cases/ponded_box.py` built as a `DomainScene` lattice (isotropic: one Laplacian W; "
         "the gradient G_x, G_y of eq. (36) held as Mats below 500,000 particles, streamed "
         "from there on: `-seepage_gradient_storage`).", ""]
    mem = [r for r in res["memory"] if "error" not in r]
    if mem:
        L += ["## Memory and strong scaling (explicit)", "",
              "*set-up*: the `SeepageProblem` (particle generation on each rank, partition, halo, "
              "operators); *rate*: one explicit rate evaluation (retention curves, "
              "∇·(k∇H), sources); *div*: ∇·(k∇H) alone; *MatMult*: one W·x. Peak RSS is per "
              "rank, the whole process, set-up included.", "",
              "| N | ranks | set-up [s] | rate [ms] | div [ms] | MatMult [ms] | div / MatMult | "
              "peak RSS/rank [MiB] | peak per particle [B] | Mats [B/particle] | load |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in mem:
            n, k = r["particles"], r["ranks"]
            peak = r["rss_mib"]["steps"]
            L.append(f"| {n:,} | {k} | {r['setup_wall']:.1f} | {1e3 * r['rate_wall']:.1f} | "
                     f"{1e3 * r['div_wall']:.1f} | {1e3 * r['matmult_wall']:.1f} | "
                     f"{r['div_in_matmults']:.2f} | {peak:,.0f} | "
                     f"{peak * 2**20 * k / n:,.0f} | {r['bytes']['mats'] * k / n:,.0f} | "
                     f"{r.get('load', '')} |")
        by = {(r["particles"], r["ranks"]): r for r in mem}
        notes = []
        for n in sorted({r["particles"] for r in mem}):
            if (n, 1) in by and (n, 2) in by:
                a, b = by[(n, 1)], by[(n, 2)]
                notes.append(
                    f"- N = {n:,}: per-rank peak 2 ranks / 1 rank = "
                    f"{b['rss_mib']['steps'] / a['rss_mib']['steps']:.3f}; set-up speed-up "
                    f"{a['setup_wall'] / b['setup_wall']:.2f}×, rate speed-up "
                    f"{a['rate_wall'] / b['rate_wall']:.2f}×, div speed-up "
                    f"{a['div_wall'] / b['div_wall']:.2f}×.")
        L += ["", *notes, ""]
        r0 = mem[-1]
        b = r0["bytes"]
        k = r0["ranks"]
        n = r0["particles"]
        peak = r0["rss_mib"]["steps"] * 2**20
        rest = peak - b["mats"] - b["halo"] - b["particle_arrays"] - 70 * 2**20
        L += [f"Where the bytes go at N = {n:,} on {k} ranks (per rank, MAX over ranks):", "",
              "| item | bytes/rank | bytes/particle |", "|---|---:|---:|",
              f"| Mats ({r0.get('mat_label', 'G_x, G_y, W')}: "
              f"{b['mat_nonzeros'] / b['rows']:.1f} nonzeros per row, "
              f"12 B each) | {b['mats']:,.0f} | {b['mats'] / b['rows']:,.0f} |",
              f"| halo (ghost coordinates, volumes, h, ids) | {b['halo']:,.0f} | "
              f"{b['halo'] / b['rows']:,.1f} |",
              f"| particle arrays (coordinates, volume, h, region, tag, ids) | "
              f"{b['particle_arrays']:,.0f} | {b['particle_arrays'] / b['rows']:,.0f} |",
              f"| Python, numpy, PETSc and MPI at start | {70 * 2**20:,.0f} | – |",
              f"| the rest: Vecs (state, work, dense blocks), retention and problem arrays, "
              f"allocator slack | {rest:,.0f} | {rest / b['rows']:,.0f} |",
              f"| **peak RSS** | **{peak:,.0f}** | **{peak / b['rows']:,.0f}** |", ""]
    gen = [r for r in res["generation"] if "error" not in r]
    if gen:
        L += ["## Parallel Lloyd generation", "",
              "Voronoi particles relaxed by Lloyd's algorithm (Table 2, 15 iterations) on a 2 × 1 "
              "rectangle, each rank relaxing its own generators with a halo "
              "(`sph/generators/parallel.py`).", "",
              "| N | ranks | wall [s] | particles/s/core | E_r first → last | peak RSS/rank "
              "[MiB] |", "|---:|---:|---:|---:|---|---:|"]
        for r in gen:
            L.append(f"| {r['particles']:,} | {r['ranks']} | {r['wall']:.1f} | "
                     f"{r['per_s_per_core']:,.0f} | {r['history'][0]:.3f} → "
                     f"{r['history'][-1]:.4f} | {r['rss_mib']['generated']:,.0f} |")
        L.append("")
    qual = [q for q in res.get("quality", []) if "error" not in q]
    if qual:
        keys = ("neighbours_mean", "volume_ratio_p99", "laplacian_rms_interior",
                "neighbours_min", "neighbours_max", "volume_ratio_max", "nn_distance_min",
                "laplacian_error_interior")
        L += ["## Parallel against serial Lloyd: quality", "",
              "The same N relaxed by the serial generator (`generate(\"voronoi\")`, one "
              "process) and by the parallel one on 2 ranks, from their own random starts with "
              "the same seed (the two start differently: the parallel start is drawn tile by "
              "tile). docs/particles.md metrics; the first three are means or percentiles, the "
              "rest extremes over all particles — one outlier each — so they are compared with "
              "the spread between seeds of the serial generator itself.", ""]
        for n in sorted({q["n"] for q in qual}):
            rows = [q for q in qual if q["n"] == n]
            seeds = ", ".join(str(q["seed"]) for q in rows)
            L += [f"N = {n:,} (seeds {seeds}; serial {sum(q['serial_wall'] for q in rows) / len(rows):.0f} s per set on "
                  f"1 core, parallel {sum(q['parallel_wall'] or 0 for q in rows) / len(rows):.0f} s on 2 ranks):", "",
                  "| metric | serial (min – max over seeds) | parallel (min – max) | "
                  "parallel / serial − 1 (means) |", "|---|---|---|---:|"]
            for key in keys:
                sv = [q["serial"][key] for q in rows if q["serial"].get(key) is not None]
                pv = [q["parallel"][key] for q in rows if q["parallel"].get(key) is not None]
                if not sv or not pv:
                    continue
                ms, mp = sum(sv) / len(sv), sum(pv) / len(pv)
                L.append(f"| {key} | {ms:.4g} ({min(sv):.4g} – {max(sv):.4g}) | {mp:.4g} "
                         f"({min(pv):.4g} – {max(pv):.4g}) | {100 * (mp - ms) / ms:+.2f} % |")
            L.append("")
            same = [q for q in rows if q.get("same_start")]
            if same:
                L += ["From the *same* start (the parallel run's tile-by-tile random points "
                      "relaxed by the serial `lloyd`), the two iterations give the same set: "
                      + "; ".join(f"seed {q['seed']}: positions differ by at most "
                                  f"{q['same_start']['max_dx']:.1e} m, volumes by "
                                  f"{q['same_start']['max_dv_rel']:.1e} of the mean"
                                  for q in same)
                      + ". Every quality figure of a parallel set is therefore the serial "
                      "generator's for that start; the differences in the table are those "
                      "between random starts.", ""]
    sol = [r for r in res["solver"]]
    if sol:
        L += ["## The linear solver on the hard unsaturated scene", "",
              "`cases/ponded_box.py`: a 10 m box of van Genuchten soil (α = 2.24 1/m, n = 2.286) at "
              "h = −z with a ponded top, water compressibility only (C_l = 1.8e-6 1/m), two "
              "backward-Euler Newton steps of dt = 1e-3 day, GMRES with KSP rtol 1e-10, 2 ranks. "
              "*KSP/Newton*: linear iterations per Newton iteration; the breakdown is per Newton "
              "iteration in units of one MatMult of W on the same particles (the residual and "
              "Jacobian columns as of the date above; docs/newton-cost.md measures them after "
              "the in-place Jacobian of 2026-12-22).", "",
              "| N | preconditioner | Newton its | KSP its | KSP/Newton | residual | Jacobian | PC "
              "set-up | KSP | wall [s] |", "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in sol:
            if "error" in r:
                L.append(f"| {r.get('n_requested', 0):,.0f} | {r.get('pc_name')} | failed: "
                         f"{r['error'][:80]} | | | | | | | |")
                continue
            nn = max(r["nonlinear_iterations"], 1)
            mm = r["matmult_wall"]
            ev = r.get("events", {})

            def per(name):
                e = ev.get(name)
                return f"{e['time'] / nn / mm:.0f}" if e else "–"
            L.append(f"| {r['particles']:,} | {r['pc_name']} | {r['nonlinear_iterations']} | "
                     f"{r['linear_iterations']} | {r['ksp_per_newton']:.1f} | "
                     f"{per('implicit_residual')} | {per('implicit_jacobian')} | "
                     f"{per('PCSetUp')} | {per('KSPSolve')} | {r['run_wall']:.1f} |")
        L.append("")
        ok = [r for r in sol if "error" not in r]
        big = [r for r in ok if r["pc_name"] == DEFAULT_LARGE and "solver_mats" in r["bytes"]]
        if big:  # deliverable 3 for the implicit path: where the bytes go
            r = max(big, key=lambda r: r["particles"])
            n, ranks = r["particles"], r["ranks"]
            stream = r.get("gradient_storage") == "stream"
            L += bytes_table(
                r, f"Where the bytes go, implicit Newton with {r['pc_name']}, N = {n:,} on "
                f"{ranks} ranks (per rank, MAX over ranks; held = the resident set at the end "
                "of each phase, the last row up to the run's peak `ru_maxrss`):",
                solver=("the solver's Mats (J" + (")" if stream else " and the constant W_H)")),
                solver_rest="the rest of the solver's set-up (SNES/KSP Vecs, W_H's freed work "
                "Mat)", setup="set-up's own peak, neighbour search and assembly; not held")
            if "discharge_wall" in r:
                L += [f"One output's discharge q (eq. 60) at this size: "
                      f"{r['discharge_wall']:.2f} s = {r['discharge_wall'] / r['matmult_wall']:.0f}"
                      f" MatMults of W ({'the streamed pair pass' if r.get('gradient_storage') == 'stream' else 'MatMults of G'}); "
                      f"the run's {r['nonlinear_iterations']} Newton iterations took "
                      f"{r['run_wall']:.0f} s.", ""]
        both = sorted({r["particles"] for r in ok if r["pc_name"] == DEFAULT_LARGE}
                      & {r["particles"] for r in ok if r["pc_name"].startswith("ILU")})
        if both:
            n = both[-1]
            w = {r["pc_name"]: r["run_wall"] for r in ok if r["particles"] == n}
            L += [f"At {n:,} particles ILU takes {w['ILU / block Jacobi']:.0f} s against "
                  f"{w[DEFAULT_LARGE]:.0f} s for the default BoomerAMG and "
                  f"{w.get(GAMG_SOR, float('nan')):.0f} s for GAMG: with dt = 1e-3 day this "
                  "scene's Jacobian is dominated by its storage diagonal, where one-level "
                  "ILU is cheap; the default is chosen for dams at large steps (next section), "
                  "where ILU's iterations grow like 1/dx. `-pc_type bjacobi` (or `ilu` on one "
                  "rank) restores it.", ""]
    ds = res.get("dam_solver", [])
    if ds:
        L += ["## The linear solver on a dam at a large time step", "",
              "`cases/muskat_dam.py` (Example 2), Newton, first step of dt = 0.05 day, 2 ranks: "
              "GMRES iterations of each of the first six Newton iterations (KSP rtol 1e-10). "
              "With k dt / dx² ≫ C̃ the Jacobian is an elliptic operator: one-level ILU needs "
              "iterations growing like 1/dx, AMG does not. This is why sphpetsc switches its "
              "default preconditioner to AMG from 20,000 particles (BoomerAMG where PETSc has "
              "hypre, GAMG otherwise).", "",
              "| dx [m] | N | preconditioner | GMRES iterations per Newton iteration | mean | "
              "wall [s] |", "|---:|---:|---|---|---:|---:|"]
        for r in sorted(ds, key=lambda r: (r["pc_name"], -r["dx"])):
            its = r["its"]
            mean = sum(its) / len(its) if its else float("nan")
            fail = f" ({r['failed_solves']} not converged)" if r["failed_solves"] else ""
            L.append(f"| {r['dx']:g} | {r['particles']:,} | {r['pc_name']} | "
                     f"{', '.join(map(str, its))}{fail} | {mean:.0f} | {r['wall']:.0f} |")
        L.append("")
    out = [r for r in res["output"] if "error" not in r]
    if out:
        L += ["## HDF5 output", "", "One output time (h, H, S_r, k, q: 48 bytes per particle) "
              "of the particles in global-id blocks.", "",
              "| N | ranks | writes | wall per output [s] | MB/s |", "|---:|---:|---|---:|---:|"]
        for r in out:
            mb = r["particles"] * 48 / 1e6
            L.append(f"| {r['particles']:,} | {r['ranks']} | {r['driver']} | "
                     f"{r['write_wall']:.2f} | {mb / r['write_wall']:.0f} |")
        L.append("")
    dams = [r for r in res.get("dam", []) + res.get("big_dam", []) if "error" not in r]
    bad = [r for r in res.get("dam", []) + res.get("big_dam", []) if "error" in r]
    if dams or bad:
        L += ["## The zoned dam to steady state", "",
              "`cases/zoned_dam.py` (a 40 m × 10 m embankment, clay core 100× less permeable "
              "than the shells, reservoir 8.5 m, seepage faces, first filling from a water table "
              "at 0.5 m) with its defaults: Newton, backward Euler from dt = 1e-3 day × "
              "min(1, (dx / 0.1)²) to 400 days, 20 outputs, 2 ranks, sphpetsc's default preconditioner for the size "
              "(BoomerAMG) unless the PC column says otherwise. "
              "*steady*: the storage change over the last 20 days relative to the through-flow "
              "(`storage_rate_rel`); *q*: seepage outflow over the last interval. "
              "*(restarted)*: the run was stopped (SIGUSR1) and continued from its checkpoints "
              "with `-seepage_restart`; its counts and wall time sum the segments, its peak "
              "memory is the last segment's.", "",
              "| dx [m] | N | PC | t reached [day] | steps | rejected | Newton its | KSP its | "
              "KSP/Newton | balance | steady | q [m²/day] | peak/rank [MiB] | B/particle | "
              "wall [s] |",
              "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in sorted(dams, key=lambda r: (r["n_particles"], r["pc_type"] != "hypre")):
            mem = r.get("peak_memory_mib") or {}
            L.append(f"| {r['dx']:.4g} | {r['n_particles']:,} | {r['pc_type']} | "
                     f"{r['t_end']:g}{'' if r['status'] == 'completed' else ' (' + r['status'] + ')'}"
                     f"{' (restarted)' if r.get('restarted') else ''} | {r['steps']} | "
                     f"{r['rejected_steps']} | {r['nonlinear_iterations']:,} | "
                     f"{r['linear_iterations']:,} | "
                     f"{r['linear_iterations'] / max(r['nonlinear_iterations'], 1):.1f} | "
                     f"{fmt(r['water_balance_error'], '.1e')} | "
                     f"{fmt(r['storage_rate_rel'], '.1e')} | {fmt(r['through_flow'], '.4f')} | "
                     f"{fmt(mem.get('max_rank'), ',.0f')} | "
                     f"{fmt(mem.get('total', 0) * 2**20 / r['n_particles'], ',.0f')} | "
                     f"{r['wall_time']:.0f} |")
        for r in bad:
            L.append(f"| {r['dx']:.4g} | failed: {r['error'][-120:]} | | | | | | | | | | | | | |")
        L.append("")
    L += model_section(res, default_pc=DEFAULT_LARGE)
    DOC.write_text("\n".join(L) + "\n")
    print(f"wrote {DOC}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
