"""Accuracy against cost on HYDRUS-1D's home ground: 1D columns (issue 11, deliverables 2 and 5).

Two columns of the Table 1 Example 4 van Genuchten soil (alpha = 2.24 1/m, n = 2.286,
K_s = 1 m/day, theta_s = 0.36, theta_r = 0.0072, l = 0), each against an independent
converged solution: ``bench/richards_fv.py`` (cell-centred finite volumes, method of lines
with Radau, 2400 cells, rtol 1e-9), which shares no code with sphpetsc.

1. ``cases/column_vg.py``: 3 m over a water table, h = -z initially, q = 0.1 m/day at the
   surface, h = 0 at the base; to 8 days (the front reaches the base after about 5).
2. A dry-soil ponded column: 1 m, h = -10 m initially, h = 0 at the surface, free drainage at
   the base; to 0.2 day (both codes with a specific storage of 1e-5 1/m: the surface cells
   saturate).

Each sphpetsc run is a separate process (``python -m sphpetsc CASE ...``), so the wall time
includes the interpreter, the imports, the set-up and writing the output, as a user sees it.
Errors: max |h - h_ref| over the cells at the output times; the wetting-front height (where
theta - theta_0 crosses half its surface value) at 1, 2, 4 days (column 1) or 0.1, 0.2 day
(column 2); the water that left through the base by 8 days (column 1).

Tables: convergence in dx with Crank-Nicolson at dt_max = dx (time error below the space
error); the cost ladder (dx x {backward Euler, Crank-Nicolson} x dt_max) and the cheapest
run for max |dh| <= 0.1, 0.03, 0.01 m; the start-up (imports, set-up) of the smallest run.

Run: .venv/bin/python bench/hydrus_style.py [--quick]   (writes docs/hydrus-style.md and
docs/hydrus-style.png; on an idle machine: the times are the point)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import richards_fv as fv  # noqa: E402

DOC = ROOT / "docs" / "hydrus-style.md"
PLOT = ROOT / "docs" / "hydrus-style.png"
SOIL = {"model": "vgm", "alpha": 2.24, "n": 2.286, "Ks": 1.0, "theta_s": 0.36,
        "theta_r": 0.36 * 0.02, "l": 0.0}
ENV = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
COLUMNS = {
    "infiltration": dict(case="cases/column_vg.py", L=3.0, t_end=8.0, n_out=8,
                         times=[1.0, 2.0, 4.0, 8.0], front_times=[1.0, 2.0, 4.0],
                         top={"type": "flux", "q": 0.1, "h_max": 0.0},
                         bottom={"type": "head", "h": 0.0}, h0=lambda z: -z),
    "dry_ponded": dict(case="cases/column_ponded_dry.py", L=1.0, t_end=0.2, n_out=2,
                       times=[0.1, 0.2], front_times=[0.1, 0.2],
                       top={"type": "head", "h": 0.0}, bottom={"type": "free_drainage"},
                       h0=lambda z: -10.0 + 0.0 * z, Ss=1e-5, n_ref=1200),
}


def theta_of(h):
    return fv.Soil(SOIL).theta(np.asarray(h, float))


def reference(col: dict, n: int = 2400) -> dict:
    r = fv.solve(col["L"], n, SOIL, col["top"], col["bottom"], col["h0"], col["times"],
                 Ss=col.get("Ss", 0.0))  # the h form with a storage: saturated cells
    return r


def sph_run(col: dict, dx: float, theta: float, dt_max: float, workdir: Path) -> dict:
    """One sphpetsc run as a user makes it (a process); its errors are computed by run()."""
    out = workdir / f"{Path(col['case']).stem}_{dx:g}_{theta:g}_{dt_max:g}"
    cmd = [sys.executable, "-m", "sphpetsc", str(ROOT / col["case"]), "-o", str(out),
           "--overwrite", "--dx", repr(dx), "--t-end", repr(col["t_end"]),
           "--n-out", str(col["n_out"]), "-seepage_theta", repr(theta),
           "-seepage_dt_max", repr(dt_max), "-seepage_progress", "1e9"]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=ENV)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        return {"dx": dx, "theta": theta, "dt_max": dt_max, "error": p.stderr[-400:]}
    from sphpetsc.io import load

    run = load(out)
    s = run.summary
    z = run.points[:, -1]
    soil = (z > 0) & (z < col["L"])
    fields = {t: np.asarray(run.field("h", t))[soil] for t in col["times"]}
    return {"dx": dx, "theta": theta, "dt_max": dt_max, "wall": wall,
            "run_wall": s["wall_time"], "steps": s["steps"],
            "newton": s.get("nonlinear_iterations"), "balance": s["water_balance_error"],
            "z": z[soil], "h": fields, "records": s["water_balance"]}


def errors(col: dict, ref: dict, r: dict) -> dict:
    """max |dh|, front error and base outflow error of a run against the reference."""
    if "error" in r:
        return r
    z = r["z"]
    order = np.argsort(z)
    z = z[order]
    dh = 0.0
    for k, t in enumerate(col["times"]):
        h = r["h"][t][order]
        dh = max(dh, float(np.abs(h - fv.interp_profile(ref, z, k)).max()))
    front = 0.0
    for t in col["front_times"]:
        k = col["times"].index(t)
        f_ref = fv.front_position(ref["z"], ref["theta"][k], theta_of(col["h0"](ref["z"])))
        f_sph = fv.front_position(z, theta_of(r["h"][t][order]), theta_of(col["h0"](z)))
        front = max(front, abs(f_sph - f_ref))
    out = {k: v for k, v in r.items() if k not in ("z", "h", "records")}
    out.update(dh=dh, front=front)
    if col["bottom"]["type"] == "head":
        base = -r["records"][-1]["boundary_in"]  # the water table's exchange (outflow > 0)
        # the surface flux enters through flux_in: what the water table received is the rest
        out["base"] = abs(base - ref["cum_bottom"][-1])
        out["base_ref"] = float(ref["cum_bottom"][-1])
    return out


def orders(rows, key):
    o = ["–"]
    for a, b in zip(rows, rows[1:]):
        if a.get(key) and b.get(key) and a[key] > 0 and b[key] > 0:
            o.append(f"{np.log(a[key] / b[key]) / np.log(a['dx'] / b['dx']):.2f}")
        else:
            o.append("–")
    return o


def startup() -> dict:
    """Import and start-up costs (median of 3): python + petsc4py, + sphpetsc, in the
    environment ``python -m sphpetsc`` gives a single process (its Open MPI singleton
    defaults, sphpetsc/__main__.py)."""
    from sphpetsc.__main__ import SINGLETON_MCA

    env = dict(ENV, **SINGLETON_MCA)

    def t(code):
        w = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True, env=env)
            w.append(time.perf_counter() - t0)
        return float(np.median(w))
    return {"python": t("pass"),
            "petsc4py": t("import petsc4py; petsc4py.init([]); from petsc4py import PETSc"),
            "sphpetsc": t("import petsc4py; petsc4py.init([]); import sphpetsc.time, "
                          "sphpetsc.scene")}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--startup-only", action="store_true",
                    help="re-measure the start-up only; the runs come from "
                         "out/bench_hydrus_style.json")
    a = ap.parse_args()
    if a.startup_only:
        res = json.loads((ROOT / "out" / "bench_hydrus_style.json").read_text())
        res["startup"] = startup()
        (ROOT / "out" / "bench_hydrus_style.json").write_text(json.dumps(res, indent=1))
        write_doc(res)
        return
    dxs = [0.1, 0.05, 0.025] if a.quick else [0.1, 0.05, 0.025, 0.0125, 0.00625]
    ladder_dt = [0.2, 0.05, 0.0125]
    res = {"startup": startup(), "columns": {}}
    print("start-up", res["startup"], flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, col in COLUMNS.items():
            t0 = time.perf_counter()
            ref = reference(col, col.get("n_ref", 2400))
            ref_wall = time.perf_counter() - t0
            print(name, f"reference: {ref_wall:.1f} s, balance {np.max(ref['balance_error']):.1e}",
                  flush=True)
            conv = []
            for dx in dxs:
                dtm = dx * col["t_end"] / 8.0  # dt <= dx (column 1), scaled for column 2
                conv.append(errors(col, ref, sph_run(col, dx, 0.5, dtm, tmp)))
                print(name, "conv", conv[-1], flush=True)
            ladder = []
            if name == "infiltration":
                for dx in dxs:
                    for theta in (1.0, 0.5):
                        for dtm in ladder_dt:
                            ladder.append(errors(col, ref, sph_run(col, dx, theta, dtm, tmp)))
                            print(name, "ladder", ladder[-1], flush=True)
            res["columns"][name] = {"reference_wall": ref_wall,
                                    "reference_balance": float(np.max(ref["balance_error"])),
                                    "convergence": conv, "ladder": ladder}
    (ROOT / "out").mkdir(exist_ok=True)
    (ROOT / "out" / "bench_hydrus_style.json").write_text(json.dumps(res, indent=1))
    write_doc(res)


def write_doc(res):
    su = res["startup"]
    lines = ["# Accuracy against cost on 1D columns (HYDRUS-1D's home ground)", "",
             "*Generated by `bench/hydrus_style.py` — do not edit by hand.*", "",
             "Reference: `bench/richards_fv.py`, an independent cell-centred finite-volume "
             "Richards solver (method of lines, Radau, rtol 1e-9) on 2400 cells (1200 for "
             "the dry column); its own "
             "convergence is second order (its self-check). Soil: Table 1 Example 4 "
             "(van Genuchten–Mualem, α = 2.24 1/m, n = 2.286, K_s = 1 m/day, θ_s = 0.36, "
             "θ_r = 0.0072, l = 0). sphpetsc: cells tiling the column, the conditions at the "
             "faces through reflected images (docs/boundaries.md), implicit Newton. Each run "
             "is one process: *wall* includes the interpreter, imports, set-up and output; "
             "*run* is the time stepping alone.", "",
             f"Start-up on this machine (median of 3, a process as `python -m sphpetsc` "
             f"starts one): python alone {su['python']:.2f} s; python + petsc4py (MPI_Init "
             f"and PETSc) {su['petsc4py']:.2f} s; + the sphpetsc imports "
             f"{su['sphpetsc']:.2f} s. The rest of *wall − run* is the case's set-up "
             "(particles, operators, solver) and writing the output.",
             ""]
    for name, c in res["columns"].items():
        title = {"infiltration": "3 m column over a water table, q = 0.1 m/day "
                                 "(cases/column_vg.py), to 8 days",
                 "dry_ponded": "dry soil (h = −10 m) under a ponded surface, free drainage "
                               "(cases/column_ponded_dry.py), to 0.2 day"}[name]
        note = ("" if name == "infiltration" else
                "The front is a near-shock (h jumps from −10 m to −0.3 m within a few mm), so "
                "max |dh| measures where the shock is, not how accurate the profile is: it "
                "stays near the jump, 8–9 m, at every spacing; the front position is the "
                "measure here.")
        lines += [f"## {title}", "", *([note, ""] if note else []),
                  f"Reference: {c['reference_wall']:.1f} s, balance "
                  f"{c['reference_balance']:.1e}.", "",
                  "### Convergence in dx (Crank–Nicolson, dt_max ∝ dx)", "",
                  "| dx [m] | max abs dh [m] | order | front error [m] | order | "
                  + ("base outflow error [m] | order | " if name == "infiltration" else "")
                  + "steps | wall [s] | run [s] | balance |",
                  "|---:|---:|---:|---:|---:|" + ("---:|---:|" if name == "infiltration" else "")
                  + "---:|---:|---:|---:|"]
        rows = [r for r in c["convergence"] if "error" not in r]
        od, of, ob = orders(rows, "dh"), orders(rows, "front"), orders(rows, "base")
        for r, a, b, cc in zip(rows, od, of, ob):
            lines.append(f"| {r['dx']:g} | {r['dh']:.2e} | {a} | {r['front']:.2e} | {b} | "
                         + (f"{r['base']:.2e} | {cc} | " if name == "infiltration" else "")
                         + f"{r['steps']} | {r['wall']:.2f} | {r['run_wall']:.2f} | "
                         f"{r['balance']:.1e} |")
        for r in c["convergence"]:
            if "error" in r:
                lines.append(f"\nfailed: dx {r['dx']}: {r['error']}")
        if c["ladder"]:
            lad = [r for r in c["ladder"] if "error" not in r]
            lines += ["", "### Cost ladder", "",
                      "| dx [m] | θ | dt_max [day] | max abs dh [m] | front error [m] | "
                      "steps | Newton | wall [s] | run [s] |",
                      "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in lad:
                lines.append(f"| {r['dx']:g} | {r['theta']:g} | {r['dt_max']:g} | "
                             f"{r['dh']:.2e} | {r['front']:.2e} | {r['steps']} | "
                             f"{r['newton']} | {r['wall']:.2f} | {r['run_wall']:.2f} |")
            lines += ["", "Cheapest run (wall time, start-up included) for each target:", "",
                      "| max abs dh ≤ | dx | θ | dt_max | wall [s] | run [s] | dh [m] |",
                      "|---:|---:|---:|---:|---:|---:|---:|"]
            for target in (0.1, 0.03, 0.01):
                ok = [r for r in lad if r["dh"] <= target]
                if ok:
                    b = min(ok, key=lambda r: r["wall"])
                    lines.append(f"| {target:g} m | {b['dx']:g} | {b['theta']:g} | "
                                 f"{b['dt_max']:g} | {b['wall']:.2f} | {b['run_wall']:.2f} | "
                                 f"{b['dh']:.2e} |")
                else:
                    lines.append(f"| {target:g} m | none of the ladder | | | | | |")
        lines.append("")
    DOC.write_text("\n".join(lines) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(res["columns"]), figsize=(11, 4))
        for ax, (name, c) in zip(np.atleast_1d(axes), res["columns"].items()):
            rows = [r for r in c["convergence"] if "error" not in r]
            dx = np.array([r["dx"] for r in rows])
            for key, lab in (("dh", "max |dh|"), ("front", "front"), ("base", "base outflow")):
                v = np.array([r.get(key, np.nan) for r in rows], float)
                if np.isfinite(v).any():
                    ax.loglog(dx, v, "o-", label=lab)
            ax.loglog(dx, 0.5 * rows[0]["dh"] * (dx / dx[0]) ** 2, "k:", label="order 2")
            ax.set_xlabel("dx [m]")
            ax.set_ylabel("error [m]")
            ax.set_title(name)
            ax.legend()
        fig.tight_layout()
        fig.savefig(PLOT, dpi=110)
    except ImportError:
        pass


if __name__ == "__main__":
    main()
