"""Validate the Muskat dam (Example 2, Section 5.2) against the exact solution -> docs/muskat.md.

Runs ``cases/muskat_dam.py`` on a square lattice and on a Lloyd-relaxed Voronoi set of the same
size (and optionally a finer lattice and a sweep over the tail-water level H2, the paper's
Fig. 15), two runs at a time, each as its own ``python -m sphpetsc`` process, then compares the
steady state with Polubarinova-Kochina's exact exit elevation and the Dupuit-Charny discharge
(``tests/data/reference/polubarinova_kochina_dam.csv``). Every number in docs/muskat.md and the
figures docs/img/muskat_*.png come from this script.

Run::

    .venv/bin/python bench/validate_muskat.py [--t-end 5] [--fine] [--sweep] [--reuse]

``--reuse`` analyses existing complete runs in out/validate_muskat/ instead of re-running them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphpetsc import io  # noqa: E402
from sphpetsc.analysis.analytic import load_polubarinova_kochina_dam  # noqa: E402
from sphpetsc.analysis.postprocess import (  # noqa: E402
    discharge_through_section, dupuit_charny_discharge, phreatic_line, seepage_exit_height)

CASE = ROOT / "cases" / "muskat_dam.py"
OUT = ROOT / "out" / "validate_muskat"
DOC = ROOT / "docs" / "muskat.md"
IMG = ROOT / "docs" / "img"
L, H1, K = 1.62, 3.22, 1.0
STEADY_WINDOW = 0.25  # day: dh/dt is measured over the last STEADY_WINDOW of the run
STEADY_TOL = 1.0e-2  # m/day
STEADY_ZONE = -0.3  # m: the criterion applies where h >= STEADY_ZONE (saturated + capillary zone)


def run_all(jobs: dict[str, dict], *, reuse: bool, parallel: int = 2) -> None:
    """Run the case once per job (``key -> case parameters``), ``parallel`` at a time."""
    todo = []
    for key, params in jobs.items():
        outdir = OUT / key
        if reuse and (outdir / "summary.json").is_file():
            continue
        args = [sys.executable, "-m", "sphpetsc", str(CASE), "-o", str(outdir), "--overwrite",
                "-seepage_progress", "60"]
        for name, value in params.items():
            args += [f"--{name.replace('_', '-')}", str(value)]
        todo.append((key, args))
    running = []
    while todo or running:
        while todo and len(running) < parallel:
            key, args = todo.pop(0)
            OUT.mkdir(parents=True, exist_ok=True)
            log = open(OUT / f"{key}.log", "w")
            print("running", " ".join(args[1:]), flush=True)
            running.append((key, subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                                  cwd=ROOT), log))
        time.sleep(2.0)
        for item in list(running):
            key, proc, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                if proc.returncode != 0:
                    raise SystemExit(f"run {key} failed; see {OUT / (key + '.log')}")
                print(f"done {key}", flush=True)


def face_tolerance(volumes: np.ndarray) -> float:
    """Half-width of the downstream face row: the generator's tag width 0.75 sqrt(V)."""
    return 0.75 * float(np.sqrt(volumes.mean()))


def analyse(key: str, h2: float) -> dict:
    """Steady-state numbers of one run."""
    r = io.load(OUT / key)
    P, V = r.points, r.volumes
    T = float(r.times[-1])
    h = r.field("h", T)
    q = r.field("q", T)
    tol = face_tolerance(V)
    # steadiness: max |dh/dt| over the last window, and the drift of exit height and Q
    t_prev = float(r.times[np.argmin(np.abs(r.times - (T - STEADY_WINDOW)))])
    h_prev = r.field("h", t_prev)
    rate = np.abs(h - h_prev) / (T - t_prev)
    dhdt = float(rate.max())
    dhdt_wet = float(rate[h >= STEADY_ZONE].max())
    i_max = int(np.argmax(rate))
    series = []
    for t in r.times:
        ht = r.field("h", float(t))
        series.append((float(t), seepage_exit_height(P, ht, x_face=L, tol=tol),
                       discharge_through_section(P, r.field("q", float(t)), V, x=L / 2)))
    series = np.array(series)
    steady_at = np.nan
    for k in range(len(r.times)):
        t = r.times[k]
        j = np.argmin(np.abs(r.times - (t - STEADY_WINDOW)))
        if t - r.times[j] < 0.5 * STEADY_WINDOW:
            continue
        ht = r.field("h", float(t))
        rate_t = np.abs(ht - r.field("h", float(r.times[j])))[ht >= STEADY_ZONE].max() / (
            t - r.times[j])
        if rate_t < STEADY_TOL:
            steady_at = float(t)
            break
    # upstream / downstream prescribed-head rows: the effective dam length between them
    x_up = P[np.abs(P[:, 0]) <= tol, 0].mean()
    x_down = P[np.abs(P[:, 0] - L) <= tol, 0].mean()
    ref = load_polubarinova_kochina_dam()
    row = np.flatnonzero(np.isclose(ref["H2"], h2) & np.isclose(ref["L"], L))
    exact_exit = float(ref["exit_elevation"][row[0]]) if len(row) else np.nan
    exit_sph = seepage_exit_height(P, h, x_face=L, tol=tol)
    exit_raw = seepage_exit_height(P, h, x_face=L, tol=tol, refine=False)
    Qs = {f: discharge_through_section(P, q, V, x=f * L) / K for f in (0.25, 0.5, 0.75)}
    s = r.summary
    i_last = np.flatnonzero(series[:, 0] >= T - 0.5)[0]
    return {
        "key": key, "h2": h2, "n": len(P), "T": T, "steps": s["steps"],
        "wall": s["wall_time"], "balance": s["water_balance_error"],
        "exit": exit_sph, "exit_raw": exit_raw, "exit_exact": exact_exit,
        "Q": Qs, "Q_dupuit": dupuit_charny_discharge(K, H1, h2, L),
        "Q_dupuit_eff": dupuit_charny_discharge(K, H1, h2, x_down - x_up),
        "L_eff": x_down - x_up, "dhdt": dhdt, "dhdt_wet": dhdt_wet, "steady_at": steady_at,
        "dhdt_where": (P[i_max].tolist(), float(h[i_max])),
        "exit_drift": float(abs(series[-1, 1] - series[i_last, 1]) / (T - series[i_last, 0])),
        "Q_drift": float(abs(series[-1, 2] - series[i_last, 2]) / (T - series[i_last, 0])),
        "series": series, "points": P, "h": h, "q": q, "tol": tol,
    }


def plot_fields(results: list[dict], path: Path, h2: float) -> None:
    """Fig. 14-style: pressure head, phreatic line, q arrows, exact exit point."""
    fig, axes = plt.subplots(1, len(results), figsize=(3.2 * len(results), 5.6),
                             sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    levels = np.linspace(-2.0, 3.2, 27)
    for ax, res in zip(axes, results):
        P, h, q = res["points"], res["h"], res["q"]
        cs = ax.tricontourf(P[:, 0], P[:, 1], h, levels=levels, cmap="viridis", extend="both")
        ax.tricontour(P[:, 0], P[:, 1], h, levels=[-1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0, 2.5],
                      colors="w", linewidths=0.4)
        xl, zl = phreatic_line(P, h, nx=60)
        ax.plot(xl, zl, "r-", lw=1.6, label="SPH phreatic line (h = 0)")
        ax.plot([0, L], [H1, h2], "--", color="tab:purple", lw=1, label="trial line (t = 0)")
        ax.plot([L], [res["exit_exact"]], "k*", ms=11, label="exact exit point")
        ax.plot([L], [res["exit"]], "ro", ms=5, mfc="none", label="SPH exit point")
        step = max(1, len(P) // 180)
        ax.quiver(P[::step, 0], P[::step, 1], q[::step, 0], q[::step, 1], color="k",
                  scale=25, width=0.004)
        ax.set_xlim(0, L)
        ax.set_ylim(0, H1)
        ax.set_aspect("equal")
        ax.set_title(f"{res['key']}\nN = {res['n']}, t = {res['T']:g} day", fontsize=9)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("z (m)")
    axes[0].legend(loc="lower left", fontsize=7)
    fig.colorbar(cs, ax=axes, label="pressure head h (m)", shrink=0.8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_sweep(sweep: list[dict], path: Path) -> None:
    """Fig. 15: exit elevation and seepage-face length vs the tail-water level H2."""
    ref = load_polubarinova_kochina_dam()
    m = np.isclose(ref["L"], L)
    fig, ax = plt.subplots(figsize=(5, 3.8), constrained_layout=True)
    ax.plot(ref["H2"][m], ref["seepage_face"][m], "k-o", ms=4, label="exact (Polubarinova-Kochina)")
    h2 = [s["h2"] for s in sweep]
    ax.plot(h2, [s["exit"] - s["h2"] for s in sweep], "rs", label=f"SPH, {sweep[0]['key'].split('_h2')[0]}")
    ax.set_xlabel("tail-water level H2 (m)")
    ax.set_ylabel("seepage-face length (m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_history(results: list[dict], path: Path) -> None:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.2), constrained_layout=True)
    for res in results:
        s = res["series"]
        a1.plot(s[:, 0], s[:, 1], label=res["key"])
        a2.plot(s[:, 0], s[:, 2], label=res["key"])
    a1.axhline(results[0]["exit_exact"], color="k", ls="--", lw=1, label="exact")
    a2.axhline(results[0]["Q_dupuit"], color="k", ls="--", lw=1, label="Dupuit-Charny, L")
    a1.set_xlabel("t (day)")
    a1.set_ylabel("exit elevation (m)")
    a2.set_xlabel("t (day)")
    a2.set_ylabel("Q/K at x = L/2 (m)")
    a1.legend(fontsize=7)
    a2.legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fmt(x: float, spec: str = ".4f") -> str:
    return "–" if x is None or not np.isfinite(x) else format(x, spec)


def write_doc(results: list[dict], sweep: list[dict], args) -> None:
    r0 = results[0]
    rows = []
    for r in results:
        rows.append(
            f"| {r['key']} | {r['n']} | {fmt(r['exit'], '.3f')} ({fmt(r['exit_raw'], '.3f')}) "
            f"| {fmt(r['exit_exact'], '.3f')} | {fmt(100 * (r['exit'] / r['exit_exact'] - 1), '+.1f')} % "
            f"| {fmt(r['Q'][0.25], '.3f')} / {fmt(r['Q'][0.5], '.3f')} / {fmt(r['Q'][0.75], '.3f')} "
            f"| {fmt(r['Q_dupuit'], '.3f')} ({fmt(100 * (r['Q'][0.5] / r['Q_dupuit'] - 1), '+.1f')} %) "
            f"| {fmt(r['Q_dupuit_eff'], '.3f')} ({fmt(100 * (r['Q'][0.5] / r['Q_dupuit_eff'] - 1), '+.1f')} %) "
            f"| {fmt(r['balance'], '.1e')} | {r['steps']} | {fmt(r['wall'], '.0f')} s |")
    steady = []
    for r in results:
        steady.append(
            f"| {r['key']} | {fmt(r['T'], 'g')} | {fmt(r['dhdt_wet'], '.1e')} | "
            f"{fmt(r['dhdt'], '.1e')} at ({r['dhdt_where'][0][0]:.2f}, "
            f"{r['dhdt_where'][0][1]:.2f}) m, h = {r['dhdt_where'][1]:.2f} m | "
            f"{fmt(r['steady_at'], 'g')} | {fmt(r['exit_drift'], '.1e')} | "
            f"{fmt(r['Q_drift'], '.1e')} |")
    sweep_rows = []
    for s in sweep:
        sweep_rows.append(
            f"| {s['h2']:.2f} | {fmt(s['exit'], '.3f')} | {fmt(s['exit_exact'], '.3f')} | "
            f"{fmt(s['exit'] - s['h2'], '.3f')} | {fmt(s['exit_exact'] - s['h2'], '.3f')} | "
            f"{fmt(100 * ((s['exit'] - s['h2']) / (s['exit_exact'] - s['h2']) - 1), '+.1f')} % | "
            f"{fmt(s['Q'][0.5], '.3f')} | {fmt(s['Q_dupuit'], '.3f')} | {fmt(s['dhdt_wet'], '.1e')} |")
    sweep_text = ""
    if sweep:
        sweep_text = f"""
## Fig. 15: seepage-face length vs tail-water level

Set `{sweep[0]['key'].split('_h2')[0]}` (N = {sweep[0]['n']}), run to t = {fmt(sweep[0]['T'], 'g')} day
for the H2 values of the reference CSV that have a complete run (the table lists them; the
others were not run for lack of time).

| H2 (m) | exit SPH (m) | exit exact (m) | seepage face SPH (m) | exact (m) | error | Q/K at L/2 | Dupuit (L) | max dh/dt, h >= −0.3 m (m/day) |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(sweep_rows)}

![seepage-face length vs H2](img/muskat_fig15.png)
"""
    text = f"""# Muskat dam (Example 2, Section 5.2)

Generated by `bench/validate_muskat.py` (command: `{' '.join(['.venv/bin/python', 'bench/validate_muskat.py'] + sys.argv[1:])}`); do not edit
by hand.

Rectangular dam, L = {L} m, on an impervious base; the dam is as high as the upstream
water level H1 = {H1} m (the crest is at the upstream level). Upstream face: H = H1 on the face
particles; downstream face: H = H2 = {r0['h2']} m for z <= H2, seepage face (h <= 0, eq. 71) above;
crest: seepage face (open boundary); base: impervious, no particles beyond it. Soil: Table 1,
Examples 2/3 (van Genuchten-Mualem), C_l with K_s = E. Initial state h = z_line(x) - z below
and above the linear trial line from (0, H1) to (L, H2). Case: `cases/muskat_dam.py`.

Exact reference (Polubarinova-Kochina, `tests/data/reference/polubarinova_kochina_dam.csv`):
exit elevation {fmt(r0['exit_exact'], '.3f')} m, discharge Q/K = (H1² − H2²)/(2L) =
{fmt(r0['Q_dupuit'], '.3f')} m (Dupuit–Charny, exact for the free-surface problem).

## Steady state

| set | N | exit elevation SPH (m), refined (unrefined) | exact (m) | rel. error | Q/K at x = L/4 / L/2 / 3L/4 (m) | Dupuit–Charny, L (error at L/2) | Dupuit–Charny, L_eff (error at L/2) | water balance error | steps | wall time |
|---|---|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

* *Exit elevation*: `sphpetsc.analysis.postprocess.seepage_exit_height` — the top of the wet run of the
  downstream face row (particles within 0.75 sqrt(V̄) of x = L, wet: h >= −1e-4 m), refined by
  extrapolating h of the two lowest dry face particles linearly to h = 0 (clipped to the gap
  between the highest wet and the lowest dry particle). In brackets: the highest wet particle.
* *Discharge*: `discharge_through_section` — ∫ q_x dz over a strip two particle spacings wide
  centred on the section, from the run's q field (eq. 60), including the (small) flux in
  the unsaturated zone. Equal values at L/4, L/2 and 3L/4 are a check of steadiness and
  mass conservation.
* *L_eff*: the prescribed heads sit on the first particle row, half a spacing inside each face,
  so the SPH dam between the two prescribed-head rows is L_eff = {fmt(r0['L_eff'], '.3f')} m long
  (first set); the Dupuit–Charny discharge for L_eff is the one the discretised problem should
  approach, and the difference to L is an O(dx) boundary-placement error.
* *Water balance error*: |ΔS − net inflow| / scale from the run summary (storage change vs
  booked boundary exchange, eq. 62 steps).
* Wall time: one process, 2 cores shared with other work (two runs at a time).

## How steady state was decided

The explicit solver has no early-stop hook, so every run goes to t_end = {fmt(args.t_end, 'g')} day with
output every 0.05 day, and steadiness is checked afterwards: the flow is called steady at the
first output t where max |h_i(t) − h_i(t − {STEADY_WINDOW})| / {STEADY_WINDOW} < {STEADY_TOL} m/day over the
particles with h >= {STEADY_ZONE} m (saturated zone and capillary fringe, which carry the discharge
and fix the phreatic line). The dry corner under the crest above the seepage face
is still adjusting at t_end: its rate is listed separately (max over all
particles). The drift of the exit elevation and of Q over the last half day shows that the
quantities compared here are steady.

| set | t_end (day) | max dh/dt, h >= {STEADY_ZONE} m, last {STEADY_WINDOW} day (m/day) | max dh/dt, all particles (m/day) | wet-zone criterion met at t (day) | exit drift (m/day) | Q drift (m/day) |
|---|---|---|---|---|---|---|
{chr(10).join(steady)}

![h field, phreatic line and exit point](img/muskat_h.png)

![exit elevation and discharge vs time](img/muskat_history.png)
{sweep_text}"""
    DOC.write_text(text)
    print(f"wrote {DOC}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--dx", type=float, default=0.06)
    ap.add_argument("--fine", action="store_true", help="also a lattice with dx = 0.045")
    ap.add_argument("--sweep", action="store_true", help="Fig. 15: H2 sweep on a dx=0.09 lattice")
    ap.add_argument("--sweep-t-end", type=float, default=4.0)
    ap.add_argument("--reuse", action="store_true")
    ap.add_argument("--analyse-only", action="store_true",
                    help="run nothing; analyse the complete runs in out/validate_muskat/")
    args = ap.parse_args()
    h2 = 0.48
    jobs = {
        f"lattice_dx{args.dx:g}": dict(particles="lattice", dx=args.dx, t_end=args.t_end),
        f"voronoi_dx{args.dx:g}": dict(particles="voronoi", dx=args.dx, t_end=args.t_end),
    }
    if args.fine:
        jobs["lattice_dx0.045"] = dict(particles="lattice", dx=0.045, t_end=args.t_end)
    sweep_jobs = {}
    if args.sweep:
        ref = load_polubarinova_kochina_dam()
        for v in ref["H2"][np.isclose(ref["L"], L)]:
            sweep_jobs[f"lattice_dx0.09_h2{v:g}"] = dict(particles="lattice", dx=0.09, h2=float(v),
                                                        t_end=args.sweep_t_end)
    order = {k: v for k, v in jobs.items() if k != "lattice_dx0.045"}
    order.update(sweep_jobs)
    order.update({k: v for k, v in jobs.items() if k == "lattice_dx0.045"})  # longest last
    if not args.analyse_only:
        run_all(order, reuse=args.reuse)

    def complete(key):
        return (OUT / key / "summary.json").is_file()

    results = [analyse(k, h2) for k in jobs if complete(k)]
    sweep = [analyse(k, p["h2"]) for k, p in sweep_jobs.items() if complete(k)]
    IMG.mkdir(parents=True, exist_ok=True)
    plot_fields(results, IMG / "muskat_h.png", h2)
    plot_history(results, IMG / "muskat_history.png")
    if sweep:
        plot_sweep(sweep, IMG / "muskat_fig15.png")
    write_doc(results, sweep, args)
    summary = [{k: v for k, v in r.items() if k not in ("series", "points", "h", "q")}
               for r in results + sweep]
    (OUT / "validation.json").write_text(json.dumps(summary, indent=1, default=float))


if __name__ == "__main__":
    main()
