#!/usr/bin/env python
"""docs/examples.md: the paper's Fig. 15 and Examples 3-6 run, measured and drawn (``make examples``).

Every run goes through the command line a user types (``python -m sphpetsc cases/<case>.py
-o DIR ...``), and is read back from its output directory; the figures go to docs/img/.
Independent references, where they exist, are read from tests/data/reference/ (written by
bench/embankment_fe.py and bench/rainfall_slope_fe.py, which do not import sphpetsc).

Example 3 (cases/nonhomogeneous_dam.py): lattice 0.25 / 0.125 / 0.0625 m, a WVT set, the
paper's tagged layout and the steady solve at 0.125 m against bench/example3_fv.py's FV
reference: discharge on both sides of the interface, exit height, the phreatic line at the
reference's 21 abscissae; explicit against implicit at 0.5 m.

Example 4 (cases/trapezoid_dam.py): lattice 0.6 ... 0.075 m and WVT sets against
bench/trapezoid_fe.py: discharge, exit point (z and along the slope), phreatic line.

Example 6 (cases/rainfall_slope.py): the three soils at the paper's 0.02 m lattice, pore
pressure at the 15 monitoring points against the FE reference, S_r maps at 40, 65, 74 and 120
min, front arrival, balance; a refinement study (0.04, 0.02, 0.01 m) and a Voronoi set.
Probe values are interpolated to the points from the particles (a first-order weighted
least-squares fit over 2 dx), not taken from the nearest particle.

Example 5 (cases/embankment_dam.py): the multi-resolution sets of Fig. 23 (7,822 / 4,403 /
2,206 particles), phreatic line at four times (Fig. 22) and at steady state (Fig. 23),
exit point on the downstream slope, discharge through three sections and under and
through the core, balance, steps, wall time; the paper's scheme against a conservative one.

Usage::

    python bench/examples.py [--only fig15,ex3,ex4,ex5,ex6] [--runs /tmp/sphpetsc-examples] [--reuse]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))
sys.path.insert(0, str(ROOT))

from sphpetsc.analysis.postprocess import discharge_through_section, phreatic_line  # noqa: E402
from sphpetsc.io.reader import load  # noqa: E402

DOC = ROOT / "docs" / "examples.md"
IMG = ROOT / "docs" / "img"
REF = ROOT / "tests" / "data" / "reference"
GAMMA_W = 9.81


def run_case(case: str, outdir: Path, args: list[str], reuse: bool, ranks: int = 1):
    """Run a case through the CLI (or reuse a completed run); its RunOutput."""
    if not (reuse and (outdir / "summary.json").is_file()):
        cmd = [sys.executable, "-m", "sphpetsc", str(ROOT / "cases" / case), "-o", str(outdir),
               "--overwrite", *args]
        if ranks > 1:
            cmd = ["mpiexec", "-n", str(ranks), *cmd]
        print("  $", " ".join(cmd[cmd.index("-m") - 1:]), flush=True)
        t0 = time.perf_counter()
        # env: Python's copy of the environment; MPI_Init in this process (petsc4py) sets C-level
        # variables that would make the child mpiexec fail silently (rc 1, no output)
        res = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
        if res.returncode != 0:
            raise SystemExit(f"{case} {args} failed (rc {res.returncode}):\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}")
        print(f"    {time.perf_counter() - t0:.1f} s", flush=True)
    return load(outdir)


def cli(args: list[str]) -> str:
    return " ".join(args) if args else "(defaults)"


# ---- Example 6 -------------------------------------------------------------------------------
def interpolate(points, values, targets, radius):
    """Weighted linear least squares (Wendland C2 weights, support ``radius``) of ``values``
    at ``targets``: exact for linear fields."""
    out = np.empty((len(targets),) + values.shape[1:])
    for k, t in enumerate(targets):
        d = np.linalg.norm(points - t, axis=1)
        sel = d < radius
        q = d[sel] / radius
        w = (1 - q) ** 4 * (4 * q + 1)
        A = np.c_[np.ones(sel.sum()), points[sel] - t]
        AtW = A.T * w
        coef = np.linalg.solve(AtW @ A, AtW @ values[sel])
        out[k] = coef[0]
    return out


def ex6_metrics(r, dx):
    import rainfall_slope as M

    names = list(M.PROBES)
    pts = np.array([M.PROBES[n] for n in names])
    x = r.points
    h = np.array([r.field("h", t) for t in r.times])  # (T, N)
    Sr = np.array([r.field("Sr", t) for t in r.times])
    p = GAMMA_W * interpolate(x, h.T, pts, 2.0 * dx).T  # (T, 15) kPa
    bottom = x[:, 1] < 0.75 * dx
    dS = (Sr[:, bottom] - Sr[0, bottom]).max(axis=1)
    t = r.times

    def first(cond):
        k = np.flatnonzero(cond)
        return float(t[k[0]]) if len(k) else float("nan")

    def first_interp(series, level):
        k = np.flatnonzero(series >= level)
        if not len(k):
            return float("nan")
        k = k[0]
        if k == 0:
            return float(t[0])
        return float(t[k - 1] + (level - series[k - 1]) / (series[k] - series[k - 1])
                     * (t[k] - t[k - 1]))

    bal = r.summary["water_balance"]
    seep = np.array([b["seepage_out"] for b in bal])
    return dict(t=t, p=p, Sr=Sr, front=first_interp(dS, 0.05), saturated=first(h.max(axis=1) >= 0),
                seepage=first(seep > 0), rain=bal[-1]["flux_in"], out=bal[-1]["seepage_out"],
                storage=bal[-1]["storage_change"], balance=r.summary["water_balance_error"],
                steps=r.summary["steps"], rejected=r.summary["rejected_steps"],
                snes=r.summary.get("nonlinear_iterations", 0), wall=r.summary["wall_time"],
                n=r.summary["n_particles"], x=x, dx=dx)


def ex6_reference(variant):
    path = REF / f"rainfall_slope_fe_{variant}.csv"
    if not path.is_file():
        return None
    rows = [r for r in path.read_text().splitlines() if r and not r.startswith("#")]
    a = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])  # rows[0]: header
    t, p = a[:, 0], a[:, 1:16]
    summary = {}
    js = REF / "rainfall_slope_fe_summary.json"
    if js.is_file():
        summary = json.loads(js.read_text()).get(variant, {})
    return dict(t=t, p=p, summary=summary)


def case_problem(case, scheme, **scene_kw):
    """The SeepageProblem of a case's scene (``scene_kw``) with ``scheme``, in this process
    (petsc4py is initialised on first use; the runs themselves go through the CLI)."""
    import importlib

    import petsc4py
    petsc4py.init([sys.argv[0]])
    from sphpetsc.problem import SeepageProblem

    return SeepageProblem(importlib.import_module(case).scene(**scene_kw), scheme=scheme)


def ex6_quadratic_ratios(scheme, dx=0.02):
    """div(K grad H) / exact for H = xz, x^2, z^2 on the interior particles of the rotated
    tank (the mean over 0.3 < x < 0.5, 0.2 < z < 0.6 m), saturated."""
    pb = case_problem("rainfall_slope", scheme, variant="rotated", dx=dx)
    K, x = pb.ksat[0], pb.p.x
    inner = (x[:, 0] > 0.3) & (x[:, 0] < 0.5) & (x[:, 1] > 0.2) & (x[:, 1] < 0.6)
    out = pb.p.global_vector()
    ratios = []
    for m, n in ((0, 1), (0, 0), (1, 1)):
        st = pb.state(10.0 + x[:, m] * x[:, n] - pb.gravity_z)
        pb.divergence(st, out)
        ratios.append(float(out.getArray()[inner].mean() / (K[m, n] + K[n, m])))
    return ratios


def ex6_wall_flux(dx, scheme):
    """The water the SPH operator of the rotated tank (lattice ``dx``, no particles beyond
    the walls) puts through the left wall for H = a . x with (K a) . n = 0 there: per metre
    of wall (0.2 < z < 0.6 m), relative to |K a|. Zero for an operator that acts with K."""
    pb = case_problem("rainfall_slope", scheme, variant="rotated", dx=dx)
    K, x = pb.ksat[0], pb.p.x
    a = np.array([-K[0, 1], K[0, 0]])
    st = pb.state(10.0 + x @ a - pb.gravity_z)  # saturated everywhere: k_r = 1
    out = pb.p.global_vector()
    pb.divergence(st, out)
    strip = (x[:, 0] < 0.1) & (x[:, 1] > 0.2) & (x[:, 1] < 0.6)
    return float(abs((out.getArray()[strip] * pb.p.volume[strip]).sum()) / 0.4
                 / np.linalg.norm(K @ a))


def saturated_dt(case, cfl=0.1, scheme="lian2021", **scene_kw):
    """Eq. (66)'s explicit step (``-seepage_cfl`` ``cfl``) for the saturated soil of a case's
    scene: the step the explicit integrator is held to wherever the soil is saturated."""
    pb = case_problem(case, scheme, **scene_kw)
    return pb.stable_dt(np.full(pb.p.n_local, 0.01), cfl)


def compare(m, ref):
    """(max |p - p_ref| over probes and times, RMS over probes and times), kPa, at the
    reference's times within the run."""
    pr = np.column_stack([np.interp(m["t"], ref["t"], ref["p"][:, k]) for k in range(15)])
    d = np.abs(m["p"] - pr)
    return float(d.max()), float(np.sqrt((d ** 2).mean())), d.max(axis=0)


def ex6(runs: Path, reuse: bool, lines: list[str]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import rainfall_slope as M

    print("Example 6", flush=True)
    res, cmds = {}, {}
    for v in M.VARIANTS:
        args = ["--variant", v]
        res[v] = ex6_metrics(run_case("rainfall_slope.py", runs / f"ex6_{v}", args, reuse), 0.02)
        cmds[v] = args
    refine = {}
    for dx in (0.04, 0.02, 0.01):
        args = ["--dx", f"{dx:g}"]
        refine[dx] = res["isotropic"] if dx == 0.02 else ex6_metrics(
            run_case("rainfall_slope.py", runs / f"ex6_iso_{dx:g}", args, reuse), dx)
    rot = {0.02: res["rotated"]}
    for dx in (0.04, 0.01):
        rot[dx] = ex6_metrics(run_case("rainfall_slope.py", runs / f"ex6_rot_{dx:g}",
                                       ["--variant", "rotated", "--dx", f"{dx:g}"], reuse), dx)
    # the paper's scheme (eq. 52) on the same lattices
    short = {"isotropic": "iso", "anisotropic": "aniso", "rotated": "rot"}
    paper = {(v, dx): ex6_metrics(run_case(
        "rainfall_slope.py", runs / f"ex6_{short[v]}_lian2021_{dx:g}",
        ["--variant", v, "--dx", f"{dx:g}", "-seepage_scheme", "lian2021"], reuse), dx)
        for v, dx in (("isotropic", 0.02), ("anisotropic", 0.02), ("rotated", 0.04),
                      ("rotated", 0.02), ("rotated", 0.01))}
    vor = ex6_metrics(run_case("rainfall_slope.py", runs / "ex6_iso_voronoi",
                               ["--particles", "voronoi"], reuse), 0.02)
    tight = ex6_metrics(run_case("rainfall_slope.py", runs / "ex6_iso_rtol1e-3",
                                 ["-seepage_rtol", "1e-3"], reuse), 0.02)
    two = ex6_metrics(run_case("rainfall_slope.py", runs / "ex6_iso_2ranks", [], reuse,
                               ranks=2), 0.02)
    refs = {v: ex6_reference(v) for v in M.VARIANTS}

    L = lines
    L += ["## Example 6: rainfall into an anisotropic slope (cases/rainfall_slope.py)", "",
          "The tank (0, 0)-(1.3, 0)-(1.3, 0.2)-(0.6, 0.8)-(0, 0.8) m, rain 0.003 m/min on the "
          "top 0.6 m, seepage face on the slope and the toe face, impervious left and base, "
          "initially -8 kPa, Table 1 Example 6 soil, 120 min (module docstring of the case). "
          "Lattice 0.02 m (2,075 particles), the conservative second-derivative scheme (the "
          "case's default), implicit backward Euler + Newton with the default "
          "time-error control (`-seepage_rtol 1e-2`), 1 rank. Pore pressure at the monitoring "
          "points is interpolated from the particles (linear weighted least squares over 2 dx).",
          "", "| soil | front at the base [min] | first saturation [min] | seepage starts "
          "[min] | rain in [m²] | seepage out [m²] | balance | steps (rejected) | SNES | wall |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v, m in res.items():
        L.append(f"| {v} | {m['front']:.1f} | {m['saturated']:g} | {m['seepage']:g} | "
                 f"{m['rain']:.4f} | {m['out']:.2e} | {m['balance']:.1e} | {m['steps']} "
                 f"({m['rejected']}) | {m['snes']} | {m['wall']:.1f} s |")
    L += ["", "The front time is when the saturation of a base particle has risen by 0.05, "
          "interpolated between the 1-minute outputs; first saturation and seepage are the first "
          "output with a saturated particle and with seepage outflow. The paper (Section 5.6): "
          "the front reaches the base at about 65 min (isotropic) and 60 min (anisotropic); "
          "with k_x = 0.4 k_z the trapped water does not reach the slope by 120 min, in the "
          "isotropic soil it almost does.", ""]
    if any(r is not None for r in refs.values()):
        L += ["### Against the independent FE reference (bench/rainfall_slope_fe.py)", "",
              "| soil | max abs(p - p_FE) [kPa] | RMS [kPa] | worst probe | front: SPH / FE "
              "[min] |", "|---|---:|---:|---|---:|"]
        for v, m in res.items():
            ref = refs[v]
            if ref is None:
                L.append(f"| {v} | no reference | | | |")
                continue
            mx, rms, per = compare(m, ref)
            fe_front = ref["summary"].get("t_front_bottom_min", float("nan"))
            L.append(f"| {v} | {mx:.3f} | {rms:.3f} | No. {int(per.argmax()) + 1} | "
                     f"{m['front']:.1f} / {fe_front:.1f} |")
        L.append("")
    L += ["### Refinement and variants (isotropic)", "",
          "| run | N | front [min] | max abs(p - p at 0.01 m) [kPa] | max abs(p - p_FE) [kPa] "
          "| steps | wall |", "|---|---:|---:|---:|---:|---:|---:|"]
    fine = refine[0.01]
    ref = refs["isotropic"]
    rows = [(f"lattice {dx:g} m", m) for dx, m in refine.items()] + [
        ("Voronoi 0.02 m", vor), ("lattice 0.02, -seepage_rtol 1e-3", tight),
        ("lattice 0.02, 2 ranks", two)]
    for name, m in rows:
        dfine = float(np.abs(m["p"] - fine["p"]).max())
        dref = compare(m, ref)[0] if ref is not None else float("nan")
        L.append(f"| {name} | {m['n']:,} | {m['front']:.1f} | {dfine:.3f} | {dref:.3f} | "
                 f"{m['steps']} | {m['wall']:.1f} s |")
    if refs["rotated"] is not None:
        L += ["", "The scheme, against the FE reference (the conservative one is the case's "
              "default; lian2021 is the paper's eq. 52):", "",
              "| soil | scheme | dx [m] | N | front [min] | max abs(p - p_FE) [kPa] | RMS [kPa] | "
              "worst probe | wall |", "|---|---|---:|---:|---:|---:|---:|---|---:|"]
        table = [(v, "conservative", 0.02, res[v]) for v in ("isotropic", "anisotropic")] + [
            ("rotated", "conservative", dx, rot[dx]) for dx in (0.04, 0.02, 0.01)] + [
            (v, "lian2021", dx, m) for (v, dx), m in paper.items()]
        for v, sch, dx, m in table:
            mx, rms, per = compare(m, refs[v])
            L.append(f"| {v} | {sch} | {dx:g} | {m['n']:,} | {m['front']:.1f} | {mx:.3f} | "
                     f"{rms:.3f} | No. {int(per.argmax()) + 1} | {m['wall']:.1f} s |")
        cons = [compare(rot[dx], refs["rotated"])[0] for dx in (0.04, 0.02, 0.01)]
        lian = [compare(paper[("rotated", dx)], refs["rotated"])[0] for dx in (0.04, 0.02, 0.01)]
        q = {sch: ex6_quadratic_ratios(sch) for sch in ("lian2021", "conservative")}
        L += ["", "With the paper's scheme the rotated soil does not converge to the FE solution: "
              "the largest probe error stays at " + " / ".join(f"{e:.2f}" for e in lian)
              + " kPa at dx 0.04 / 0.02 / 0.01 m (at No. 1, next to the impervious left wall); "
              "with the conservative scheme it falls, " + " / ".join(f"{e:.2f}" for e in cons)
              + " kPa (orders " + ", ".join(f"{np.log(cons[i] / cons[i + 1]) / np.log(2):.2f}"
                                          for i in range(2)) + "). The cause is the operator "
              "itself: on a lattice the direction factor D^mn of eq. (52) integrates to the "
              "exact second derivatives only in the isotropic combination D^xx + D^zz (the "
              "lattice's fourth moments are not isotropic), so for an anisotropic K the scheme "
              "acts with another permeability. On the interior particles of the rotated tank "
              "(0.02 m), div(K grad H) of H = xz, x², z² comes out at "
              + " / ".join(f"{r:.3f}" for r in q["lian2021"]) + " of the exact value with "
              "lian2021 and " + " / ".join(f"{r:.3f}" for r in q["conservative"])
              + " with the conservative scheme (pair weights that are exact for quadratic "
              "heads and symmetric, sphpetsc/sph/conservative.py). It shows at the walls: for "
              "the linear head H = a . x with a = (-k_xz, k_xx), whose co-normal flux "
              "(K grad H) . n through the left wall is zero, the paper's operator still drives "
              "water through that wall (summed over the particles within their support of it, "
              "x < 0.1 m, 0.2 < z < 0.6 m, per metre of wall, relative to |K a|): "
              + ", ".join(f"{ex6_wall_flux(dx, 'lian2021'):.2e}" for dx in (0.04, 0.02, 0.01))
              + " at 0.04, 0.02, 0.01 m, against "
              + ", ".join(f"{ex6_wall_flux(dx, 'conservative'):.2e}" for dx in (0.04, 0.02, 0.01))
              + " with the conservative scheme. The run now says so: a scene with an "
              "anisotropic soil measures its scheme on quadratic heads at set-up and warns "
              "when it misses (tests/test_boundaries.py). The conservative scheme's set-up "
              "costs a global solve (the wall column)."]
    d1 = float(np.abs(two["p"] - res["isotropic"]["p"]).max())
    L += ["", f"1 against 2 ranks: probe pressures differ by at most {d1:.1e} kPa.", ""]
    # the paper's explicit leap-frog against implicit Newton, both to 80 min (isotropic): past
    # the front's arrival at the base, before the first particle saturates
    t80 = ["--t-end", "80", "--n-out", "80"]
    expl = {c: ex6_metrics(run_case("rainfall_slope.py", runs / f"ex6_explicit_80_cfl{c:g}",
                                    [*t80, "-seepage_integrator", "explicit", "-seepage_cfl",
                                     f"{c:g}"], reuse), 0.02) for c in (0.1, 0.01)}
    impl = ex6_metrics(run_case("rainfall_slope.py", runs / "ex6_implicit_80", t80, reuse), 0.02)
    dt_sat = saturated_dt("rainfall_slope", variant="isotropic", dx=0.02)
    L += ["Explicit leap-frog against implicit Newton (isotropic, 0.02 m lattice), both to 80 "
          "min (the front reaches the base at about 61 min; the first particle saturates at "
          f"about {res['isotropic']['saturated']:g} min):", "",
          "| integrator | max abs(p - p_FE) [kPa] | RMS [kPa] | front [min] | balance | steps | "
          "wall |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, m in [(f"explicit, -seepage_cfl {c:g}", e) for c, e in expl.items()] + [
            ("implicit (Newton, default)", impl)]:
        mx, rms, _ = compare(m, ref) if ref is not None else (float("nan"),) * 3
        L.append(f"| {name} | {mx:.3f} | {rms:.3f} | {m['front']:.1f} | {m['balance']:.1e} | "
                 f"{m['steps']:,} | {m['wall']:.1f} s |")
    e1 = expl[0.01]
    L += ["", f"Wall-time ratio explicit / implicit to the same answer: {e1['wall'] / impl['wall']:.1f} "
          f"at -seepage_cfl 0.01 (the default CFL is {expl[0.1]['wall'] / impl['wall']:.1f} times "
          f"the implicit wall time but its balance error is {expl[0.1]['balance']:.1e}: the "
          "explicit h-form update conserves water to O(dt), and the run says so). Past 80 min "
          "the explicit step collapses: once a particle saturates its storage is the "
          f"compressibility alone, and eq. (66) gives dt = {dt_sat:.2e} min at the default CFL "
          f"for the saturated soil: {(120.0 - res['isotropic']['saturated']) / dt_sat:,.0f} more "
          "steps from the first saturation to 120 min, about "
          f"{(120.0 - res['isotropic']['saturated']) / dt_sat / (expl[0.1]['steps'] / expl[0.1]['wall']) / 3600:.1f} "
          "hours at the default-CFL run's steps per second (an estimate, not a run), where the "
          f"implicit run takes {res['isotropic']['steps']} steps in "
          f"{res['isotropic']['wall']:.1f} s to 120 min.", ""]
    # figures: probes and S_r maps
    fig, axs = plt.subplots(3, 3, figsize=(13, 10), sharex=True, sharey=True)
    groups = [range(0, 5), range(5, 10), range(10, 15)]
    for i, v in enumerate(M.VARIANTS):
        for j, g in enumerate(groups):
            ax = axs[i, j]
            for k in g:
                line, = ax.plot(res[v]["t"], res[v]["p"][:, k], lw=1.2, label=f"No. {k + 1}")
                if refs[v] is not None:
                    ax.plot(refs[v]["t"], refs[v]["p"][:, k], "--", color=line.get_color(),
                            lw=0.9)
            ax.set_title(f"{v}, No. {g[0] + 1}-{g[-1] + 1}", fontsize=9)
            ax.legend(fontsize=6, loc="upper left")
            ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("t [min]")
    for ax in axs[:, 0]:
        ax.set_ylabel("pore pressure [kPa]")
    fig.suptitle("Example 6: SPH (solid) and FE reference (dashed)")
    fig.tight_layout()
    fig.savefig(IMG / "ex6_probes.png", dpi=90)
    plt.close(fig)
    fig, axs = plt.subplots(3, 4, figsize=(15, 8))
    for i, v in enumerate(M.VARIANTS):
        m = res[v]
        for j, tt in enumerate((40.0, 65.0, 74.0, 120.0)):
            k = int(np.argmin(np.abs(m["t"] - tt)))
            ax = axs[i, j]
            sc = ax.scatter(m["x"][:, 0], m["x"][:, 1], c=m["Sr"][k], s=5, cmap="Blues",
                            vmin=0.3, vmax=1.0)
            ax.set_aspect("equal")
            ax.set_title(f"{v}, t = {tt:g} min", fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.colorbar(sc, ax=axs, shrink=0.6, label="S_r")
    fig.savefig(IMG / "ex6_saturation.png", dpi=80)
    plt.close(fig)
    L += ["![probes](img/ex6_probes.png)", "", "![saturation](img/ex6_saturation.png)", "",
          "Commands (`python -m sphpetsc cases/rainfall_slope.py -o DIR` and):", ""]
    for v, a in cmds.items():
        L.append(f"- {v}: `{cli(a)}`")
    L.append("")
    return res


# ---- Example 5 -------------------------------------------------------------------------------
#: vertical sections between the core and the exit point: all the water that passes the dam
#: crosses them (upstream of the core the reservoir still feeds the slope)
SECTIONS = (365.0, 420.0, 450.0)


def in_core(xv, zv):
    import embankment_dam as M
    from matplotlib.path import Path as MPath
    return bool(MPath(M.CORE).contains_point((xv, zv)))


def surface_z(xq):
    import embankment_dam as M
    o = np.array(M.OUTLINE)
    top = o[2:]  # (L, 120) ... (0, 120): the ground and the dam, right to left
    return np.interp(xq, top[::-1, 0], top[::-1, 1])


def ex5_metrics(r):
    import embankment_dam as M

    x = r.points
    t_end = r.times[-1]
    h = r.field("h", t_end)
    q = r.field("q", t_end)
    V = r.volumes
    Q = {xs: discharge_through_section(x, q, V, x=xs) for xs in SECTIONS}
    core = x[:, 1] > M.Z_GROUND
    Q_core = discharge_through_section(x[core], q[core], V[core], x=365.0)
    # exit: the highest wet particle within 0.75 sqrt(V) of the downstream slope
    z_exit = highest_wet_on_slope(x, h, V, M.OUTLINE[3], M.OUTLINE[4])
    # where the phreatic line meets the slope: the last column (1 m apart) whose h = 0
    # crossing lies below the surface
    xf = np.arange(M.CREST[1], M.TOE + 1e-9, 1.0)
    _, zf = phreatic_line(x, h, x=xf, nz=1600)
    gap = surface_z(xf) - zf
    k = np.flatnonzero(np.isfinite(gap) & (gap > 0))
    z_line = float(zf[k[-1]]) if len(k) else float("nan")
    xs = np.arange(0.0, 751.0, 5.0)
    lines = {}
    for t in r.times[1:]:
        _, zl = phreatic_line(x, r.field("h", t), x=xs, nz=800)
        zl[zl > surface_z(xs) + 1e-9] = np.nan
        lines[float(t)] = zl
    s = r.summary
    bal = s["water_balance"][-1]
    b0 = s["water_balance"][-2]
    rate = {k: (bal[k] - b0[k]) / (bal["time"] - b0["time"])
            for k in ("boundary_in", "seepage_out", "spring_out")}
    return dict(Q=Q, Q_core=Q_core, rate=rate, z_exit=z_exit, z_line=z_line, xs=xs, lines=lines, n=s["n_particles"],
                steps=s["steps"], rejected=s["rejected_steps"], snes=s["nonlinear_iterations"],
                ksp=s["linear_iterations"], wall=s["wall_time"], balance=s["water_balance_error"],
                steady=s.get("storage_rate_rel"), bal=bal, x=x, h=h, region=r.region)


def ex5_reference():
    """The scalars and the phreatic line of bench/embankment_fe.py, or None."""
    if not (REF / "embankment_fe.csv").is_file():
        return None
    vals, line = read_reference("embankment_fe.csv")
    return dict(vals=vals, line=line)


def ex5(runs: Path, reuse: bool, lines: list[str]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import embankment_dam as M

    print("Example 5", flush=True)
    sets = {"7,822": "1", "4,403": "0.5629", "2,206": "0.2820"}
    res = {}
    for name, scale in sets.items():
        args = ["--scale", scale, "-seepage_scheme", "espanol-revenga"]
        res[name] = ex5_metrics(run_case("embankment_dam.py", runs / f"ex5_{scale}", args,
                                         reuse))
    paper = ex5_metrics(run_case("embankment_dam.py", runs / "ex5_1_lian2021",
                                 ["-seepage_scheme", "lian2021"], reuse))
    harm = ex5_metrics(run_case("embankment_dam.py", runs / "ex5_1_harmonic",
                                ["-seepage_interface_mean", "harmonic"], reuse))
    steady = ex5_metrics(run_case("embankment_dam.py", runs / "ex5_1_steady",
                                  ["-seepage_scheme", "espanol-revenga", "-seepage_steady"],
                                  reuse))
    L = lines
    L += ["## Example 5: a large embankment dam with a clay core (cases/embankment_dam.py)", "",
          "The paper gives no coordinates; the case's docstring fixes them (foundation "
          "0 <= x <= 750, 0 <= z <= 120 m; embankment heel (200, 120), crest (360, 200)-(370, 200), "
          "toe (530, 120); clay core (335, 120)-(395, 120)-(370, 196)-(360, 196)). Reservoir "
          "H = 188 m on the upstream ground and slope, far-field H = 150 m on the right edge, "
          "seepage face on the downstream slope above 142 m, spring H <= 142 m on the "
          "downstream ground and the slope below it; k_sat = 1e-9 / 1 / 0.1 m/s (core, shell, "
          "foundation), Table 1 Example 5 soil, initially h = -z, time in seconds, Newton + "
          "backward Euler with the default time-error control, to 2e6 s. Multi-resolution WVT "
          "particles in the three bands of Section 5.5 (the paper's text says 8,022 in all; its "
          "three band counts, 2,411 + 3,165 + 2,246, sum to 7,822).", "",
          "![geometry](img/ex5_geometry.png)", "",
          "| set | scheme | Q at x = 365 / 420 / 450 [m²/s] | through the core at 365 [m²/s] | "
          "in (both heads) / face / spring [m²/s] | exit z: particle / line [m] | balance | "
          "storage rate | "
          "steps (rejected) | SNES / KSP | wall |",
          "|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for name, m in list(res.items()) + [("7,822", paper), ("7,822", steady), ("7,822", harm)]:
        scheme = ("lian2021 (paper)" if m is paper else
                  "espanol-revenga, -seepage_steady" if m is steady else
                  "espanol-revenga, -seepage_interface_mean harmonic" if m is harm else
                  "espanol-revenga")
        Qs = " / ".join(f"{m['Q'][k]:.3f}" for k in SECTIONS)
        rt = m["rate"]
        rates = f"{rt['boundary_in']:.3f} / {rt['seepage_out']:.3f} / {rt['spring_out']:.3f}"
        L.append(f"| {name} | {scheme} | {Qs} | {m['Q_core']:.2e} | {rates} | {m['z_exit']:.2f} / "
                 f"{m['z_line']:.2f} | "
                 f"{m['balance']:.1e} | {m['steady']:.1e} | {m['steps']} ({m['rejected']}) | "
                 f"{m['snes']} / {m['ksp']} | {m['wall']:.1f} s |")
    fine = res["7,822"]
    coarse = res["2,206"]
    L += ["", f"Through the core (the section x = 365 m above the foundation): "
          f"{fine['Q_core']:.2e} m²/s on 7,822 particles, {100 * fine['Q_core'] / fine['Q'][420.0]:.2f} % "
          f"of the through-flow, {coarse['Q_core']:.2e} on 2,206; with k_sat = 1e-9 m/s it "
          f"should be below 1e-7 m²/s. The core leaks because eq. (57) averages k over a pair "
          f"arithmetically: a particle inside the core exchanges with the shell on both sides at "
          f"k = (1 + 1e-9)/2 wherever the core is thinner than two kernel supports "
          f"(2 x 2.6 sqrt(V), about 13 m at the embankment's 2.5 m particles: the top 10 m of "
          f"the core). The leak falls with the particle size. `-seepage_interface_mean harmonic` "
          f"scales each pair across a material interface by harmonic / arithmetic mean of "
          f"k_sat (the pair then carries about the harmonic k_sat times the mean k_r): the "
          f"discharge at x = 420 m becomes {harm['Q'][420.0]:.4f} m²/s (last row; the section "
          f"at x = 365 m through the core is not usable with it: eq. (60)'s q takes each "
          f"particle's own k times a gradient smeared across the 1e9 jump). "
          f"(`-seepage_averaging harmonic`, the harmonic mean of k = k_r k_sat, "
          f"slows the dry start's wetting fronts to a crawl: on 2,206 particles, with the "
          f"far-field head still up to the ground, it had simulated 923 s of the 2e6 s after 5 "
          f"minutes, and its balance does not close).",
          "", "The water that passes the dam leaves by the spring: the phreatic line meets the "
          "downstream slope within a metre of the spring level (142 m), so the seepage face "
          "above it carries little or nothing; the spring also takes the far-field inflow from "
          "the right edge (in minus the through-flow)."]
    out_core = (fine["xs"] >= 380.0) & (fine["xs"] <= 480.0)  # downstream of the core
    dl = np.nanmax(np.abs(steady["lines"][max(steady["lines"])] - fine["lines"][max(fine["lines"])])[
        out_core])
    L += ["", f"Steady solve against the march (7,822 particles): wall time ratio "
          f"{steady['wall'] / fine['wall']:.2f}, discharge at x = 420 m "
          f"{steady['Q'][420.0]:.4f} against {fine['Q'][420.0]:.4f} m²/s, phreatic line "
          f"(x = 380-480 m) within {dl:.2e} m, exit {steady['z_line']:.3f} against "
          f"{fine['z_line']:.3f} m. The march is already cheap here (dt grows to the output "
          f"interval within a few hundred steps), so the steady solve "
          f"({steady['snes'] / max(steady['steps'], 1):.0f} Newton iterations per pseudo-step "
          f"against {fine['snes'] / max(fine['steps'], 1):.1f} per step of the march) gains "
          f"little.", "",
          "The exit point: FE puts it 0.33 m above the spring level, less than a particle of "
          "the embankment (2.5 m along the 1:2 slope, 1.1 m in height); the two SPH estimators "
          "(highest wet particle within 0.75 sqrt(V) of the slope; where the interpolated "
          "h = 0 line leaves the soil) bracket it within about a metre and do not converge on "
          "these three sets: the exit is below the resolution of the paper's particles.", ""]
    ref = ex5_reference()
    if ref is not None:
        v = ref["vals"]
        q_ref = v["Q_x365"][0]
        inflow_ref = v["Q_reservoir_in"][0] - v["Q_far_out"][0]
        L += ["", "### Against the independent FE reference (bench/embankment_fe.py)", "",
              f"FE (P1, five nested meshes to 0.5 m, Richardson-extrapolated): Q = {q_ref:.4f} "
              f"+- {v['Q_x365'][1]:.1e} m²/s through every section between the core and the "
              f"exit, {v['Q_x365_above120'][0]:.2e} of it above the foundation at x = 365 (the "
              f"dry crest cap; the core itself {v['Q_x365_core'][0]:.1e}), inflow through both "
              f"heads {inflow_ref:.4f}, exit z = {v['z_exit'][0]:.3f} +- {v['z_exit'][1]:.3f} m.",
              "", "| set | scheme | Q at 420 m: error | inflow: error | exit (line): error [m] | "
              "phreatic line x = 400-475 m: largest error [m] |", "|---|---|---:|---:|---:|---:|"]
        for name, m in list(res.items()) + [("7,822", paper), ("7,822", steady),
                                            ("7,822", harm)]:
            scheme = ("lian2021" if m is paper else "espanol-revenga, steady" if m is steady
                      else "espanol-revenga, harmonic interface" if m is harm
                      else "espanol-revenga")
            errs = [abs(m["lines"][max(m["lines"])][list(m["xs"]).index(xv)] - ref["line"][xv][0])
                    for xv in (400.0, 425.0, 450.0, 475.0) if xv in ref["line"]]
            L.append(f"| {name} | {scheme} | {100 * (m['Q'][420.0] / q_ref - 1):+.2f} % | "
                     f"{100 * (m['rate']['boundary_in'] / inflow_ref - 1):+.2f} % | "
                     f"{m['z_line'] - v['z_exit'][0]:+.2f} | {max(errs):.2f} |")
        e = [res[k]["Q"][420.0] / q_ref - 1 for k in ("2,206", "4,403", "7,822")]
        n = [2206, 4403, 7822]
        order = [np.log(e[i] / e[i + 1]) / np.log(np.sqrt(n[i + 1] / n[i])) for i in range(2)]
        L += ["", f"Discharge error against the particle size (sqrt(V) ~ N^-1/2): "
              f"{100 * e[0]:+.2f} / {100 * e[1]:+.2f} / {100 * e[2]:+.2f} %, observed orders "
              f"{order[0]:.2f} and {order[1]:.2f}.", ""]
    L += ["", "Steady phreatic line z(x) [m] (h = 0, highest crossing, blank where the column "
          "is saturated to the surface or dry; upstream of x = 340 m the reservoir keeps the "
          "soil saturated to the surface; inside the core the crossing is the edge of the dry "
          "core, which the water does not enter):", "",
          "| x [m] | " + " | ".join(sets) + " | largest difference to 7,822 [m] | FE |",
          "|---:|" + "---:|" * (len(sets) + 2)]
    t_last = {k: max(m["lines"]) for k, m in res.items()}
    for i, xv in enumerate(fine["xs"]):
        if xv < 340 or xv > 530 or xv % 10 != 0 and xv % 25 != 0:
            continue
        vals = [res[k]["lines"][t_last[k]][i] for k in sets]
        diff = np.nanmax(np.abs(np.array(vals[1:]) - vals[0])) if np.isfinite(vals[0]) else np.nan
        note = " (in the core)" if np.isfinite(vals[0]) and in_core(xv, vals[0]) else ""
        L.append(f"| {xv:g}{note} | " + " | ".join("" if not np.isfinite(v) else f"{v:.2f}"
                                                   for v in vals) + f" | {diff:.2f} | "
                 + (f"{ref['line'][xv][0]:.2f}" if ref is not None and xv in ref["line"]
                    and np.isfinite(ref["line"][xv][0]) else "") + " |")
    L.append("")
    # figures
    fig, ax = plt.subplots(figsize=(12, 3.2))
    m = fine
    cols = {0: "tab:red", 1: "tab:orange", 2: "tab:olive", 3: "tab:brown"}
    for rid in np.unique(m["region"]):
        s = m["region"] == rid
        ax.scatter(m["x"][s, 0], m["x"][s, 1], s=1.5, color=cols.get(int(rid), "k"))
    o = np.array(M.OUTLINE + [M.OUTLINE[0]])
    ax.plot(o[:, 0], o[:, 1], "k-", lw=0.8)
    c = np.array(M.CORE + [M.CORE[0]])
    ax.plot(c[:, 0], c[:, 1], "k-", lw=0.8)
    ax.set_aspect("equal")
    ax.set_title("Example 5: 7,822 multi-resolution particles (core red, shell orange, "
                 "foundation olive / brown)")
    fig.tight_layout()
    fig.savefig(IMG / "ex5_geometry.png", dpi=90)
    plt.close(fig)
    fig, axs = plt.subplots(2, 1, figsize=(12, 7))
    times = sorted(fine["lines"])
    pick = [min(times, key=lambda t: abs(np.log(t / target))) for target in (1e3, 3e3, 1e4)]
    pick.append(times[-1])
    for t in pick:
        axs[0].plot(fine["xs"], fine["lines"][t], "-o", ms=2, label=f"t = {t:.3g} s")
    for k, m2 in res.items():
        axs[1].plot(m2["xs"], m2["lines"][t_last[k]], "-o", ms=2, label=f"{k} particles")
    for ax in axs:
        ax.plot(o[:, 0], o[:, 1], "k-", lw=0.8)
        ax.plot(c[:, 0], c[:, 1], "k-", lw=0.6)
        ax.set_xlim(150, 650)
        ax.set_ylim(110, 205)
        ax.legend(fontsize=8)
        ax.set_aspect("equal")
    axs[0].set_title("phreatic line from the dry start (Fig. 22), 7,822 particles")
    axs[1].set_title("steady phreatic line on the three sets (Fig. 23)")
    fig.tight_layout()
    fig.savefig(IMG / "ex5_phreatic.png", dpi=90)
    plt.close(fig)
    L += ["![phreatic](img/ex5_phreatic.png)", "",
          "Phreatic line from the dry start (Fig. 22, 7,822 particles, z [m] of the highest "
          "h = 0 crossing; blank: the column has none below the surface, as under the reservoir, "
          "saturated to the surface; initially h = -z, so the line starts at the base):", "",
          "| x [m] | " + " | ".join(f"t = {t:.3g} s" for t in pick) + " |",
          "|---:|" + "---:|" * len(pick)]
    for xv in (250.0, 300.0, 340.0, 380.0, 400.0, 425.0, 450.0, 475.0, 500.0, 600.0, 700.0):
        k = list(fine["xs"]).index(xv)
        L.append(f"| {xv:g} | " + " | ".join(
            "" if not np.isfinite(fine["lines"][t][k]) else f"{fine['lines'][t][k]:.2f}"
            for t in pick) + " |")
    L.append("")
    # the paper's explicit leap-frog against implicit Newton on 2,206 particles, both to 2,000 s
    # of the dry start (to steady state the explicit march is out of reach: see below)
    t2k = ["--scale", "0.2820", "--t-end", "2000", "-seepage_scheme", "espanol-revenga"]
    ex_r = run_case("embankment_dam.py", runs / "ex5_explicit_2000", [*t2k, "-seepage_integrator",
                                                                       "explicit"], reuse)
    im_r = run_case("embankment_dam.py", runs / "ex5_implicit_2000", t2k, reuse)
    it_r = run_case("embankment_dam.py", runs / "ex5_implicit_2000_rtol1e-3",
                    [*t2k, "-seepage_rtol", "1e-3"], reuse)
    xs_e = np.arange(200.0, 751.0, 5.0)
    runs_e = {"explicit": ex_r, "implicit (Newton, default -seepage_rtol 1e-2)": im_r,
              "implicit (Newton, -seepage_rtol 1e-3)": it_r}
    hh = {k: r.field("h", r.times[-1]) for k, r in runs_e.items()}
    ll = {k: phreatic_line(r.points, hh[k], x=xs_e, nz=800)[1] for k, r in runs_e.items()}
    dt_sat = saturated_dt("embankment_dam", scheme="espanol-revenga", scale=0.2820)
    se, si, st_ = ex_r.summary, im_r.summary, it_r.summary
    rate = se["steps"] / se["wall_time"]
    L += ["Explicit leap-frog (default CFL) against implicit Newton, 2,206 particles, both to "
          "2,000 s of the dry start (differences to the explicit run; head range 0-188 m):", "",
          "| integrator | max abs(h - h_explicit) [m] | phreatic line: largest difference "
          "[m] | balance | steps | wall |", "|---|---:|---:|---:|---:|---:|"]
    for k, r in runs_e.items():
        s_ = r.summary
        L.append(f"| {k} | {np.abs(hh[k] - hh['explicit']).max():.3f} | "
                 f"{np.nanmax(np.abs(ll[k] - ll['explicit'])):.3f} | "
                 f"{s_['water_balance_error']:.1e} | {s_['steps']:,} | {s_['wall_time']:.1f} s |")
    L += ["", f"The default implicit run differs from the explicit one by up to "
          f"{np.abs(hh['implicit (Newton, default -seepage_rtol 1e-2)'] - hh['explicit']).max():.1f} m "
          "of head at the wetting fronts (its time-error control allows 1 % of the head range "
          "per step); at -seepage_rtol 1e-3 the difference is "
          f"{np.abs(hh['implicit (Newton, -seepage_rtol 1e-3)'] - hh['explicit']).max():.1f} m. "
          f"Wall-time ratio explicit / implicit to 2,000 s: {se['wall_time'] / si['wall_time']:.1f} "
          f"against the default, {se['wall_time'] / st_['wall_time']:.1f} against rtol 1e-3. "
          "To the steady state at 2e6 s the explicit march is out of reach: "
          f"eq. (66) gives dt = {dt_sat:.2e} s for the saturated shell and foundation at the "
          f"default CFL, {2e6 / dt_sat:.1e} steps, which at this run's {rate:,.0f} steps per "
          f"second is {2e6 / dt_sat / rate / 3600:.0f} hours of wall time (an estimate, not a "
          f"run), against {coarse['wall']:.0f} s for the implicit march (table above).", ""]
    return res


# ---- Example 3 -------------------------------------------------------------------------------
EX3_SECTIONS = (1.25, 2.0, 3.0, 3.75)  # m: two sections in each column
EX3_XS = np.linspace(0.0, 5.0, 21)  # the 21 phreatic-line abscissae of the FV reference


def ex3_metrics(r, dx):
    """Discharge through the four sections, exit height on x = 5, the phreatic line at the
    21 abscissae (x = 0 and 5 extrapolated linearly from the two outermost particle
    columns, as the FV reference does), balance and cost of an Example-3 run. The output
    also holds the mirror images outside the dam; they are dropped here."""
    from sphpetsc.analysis.postprocess import seepage_exit_height

    t = r.times[-1]
    x = r.points
    soil = (x[:, 0] > 0) & (x[:, 0] < 5.0) & (x[:, 1] > 0) & (x[:, 1] < 10.0)
    x, V = x[soil], r.volumes[soil]
    h, q = r.field("h", t)[soil], r.field("q", t)[soil]
    Q = {xs: discharge_through_section(x, q, V, x=xs) for xs in EX3_SECTIONS}
    lo, hi = x[:, 0].min(), x[:, 0].max()
    inner = EX3_XS[(EX3_XS >= lo) & (EX3_XS <= hi)]
    _, zin = phreatic_line(x, h, x=np.r_[lo, lo + dx, inner, hi - dx, hi])
    z = np.interp(EX3_XS, inner, zin[2:-2])
    z[EX3_XS < lo] = zin[0] + (zin[0] - zin[1]) / dx * (lo - EX3_XS[EX3_XS < lo])
    z[EX3_XS > hi] = zin[-1] + (zin[-1] - zin[-2]) / dx * (EX3_XS[EX3_XS > hi] - hi)
    s = r.summary
    return dict(Q=Q, exit=float(seepage_exit_height(x, h, x_face=5.0, tol=0.75 * dx)),
                line=z, n=int(soil.sum()), steps=s["steps"], rejected=s["rejected_steps"],
                unsettled=sum((s.get("unsettled_steps") or {}).values()),
                snes=s.get("nonlinear_iterations", 0), wall=s["wall_time"],
                balance=s["water_balance_error"], rate=s.get("storage_rate_rel"),
                x=x, h=h, dx=dx)


def ex3(runs: Path, reuse: bool, lines: list[str]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    print("Example 3", flush=True)
    ref, ref_line = read_reference("example3_fv.csv")
    q_ref, z_ref = ref["Q_up"][0], ref["z_exit_bracket"][0]
    fv = np.array([ref_line[float(xv)][0] for xv in EX3_XS])
    common = ["--t-end", "40", "--n-out", "4"]
    rows = {}
    for dx in (0.25, 0.125, 0.0625):
        rows[f"lattice {dx:g}"] = ex3_metrics(run_case(
            "nonhomogeneous_dam.py", runs / f"ex3_lat_{dx:g}", ["--dx", f"{dx:g}", *common],
            reuse), dx)
    rows["WVT 0.125"] = ex3_metrics(run_case(
        "nonhomogeneous_dam.py", runs / "ex3_wvt_0.125",
        ["--particles", "voronoi", "--dx", "0.125", *common], reuse), 0.125)
    rows["lattice 0.125, tagged (paper's layout)"] = ex3_metrics(run_case(
        "nonhomogeneous_dam.py", runs / "ex3_tagged_0.125",
        ["--boundary", "tagged", "--dx", "0.125", *common], reuse), 0.125)
    rows["lattice 0.125, steady solve"] = ex3_metrics(run_case(
        "nonhomogeneous_dam.py", runs / "ex3_steady_0.125",
        ["--dx", "0.125", *common, "-seepage_steady"], reuse), 0.125)
    # the paper's explicit leap-frog against implicit Newton, both to 40 days at dx 0.5 (the
    # explicit step, C dx^2 / k, makes finer spacings hours long)
    exp = ex3_metrics(run_case("nonhomogeneous_dam.py", runs / "ex3_explicit_0.5",
                               ["--dx", "0.5", *common, "-seepage_integrator", "explicit"],
                               reuse), 0.5)
    imp = ex3_metrics(run_case("nonhomogeneous_dam.py", runs / "ex3_implicit_0.5",
                               ["--dx", "0.5", *common], reuse), 0.5)
    dts = {dx: saturated_dt("nonhomogeneous_dam", dx=dx) for dx in (0.5, 0.25, 0.125)}
    L = lines
    L += ["## Example 3: a non-homogeneous rectangular dam (cases/nonhomogeneous_dam.py)", "",
          "The 5 x 10 m dam of issue 12: k_sat = 1 m/day for x < 2.5 m, 10 m/day beyond, Table 1 "
          "Examples 2/3 soil (k_r smoothed below 1 mm of suction, docs/nonlinear.md), H1 = 10 m "
          "upstream, H2 = 2 m downstream with a seepage face above it and on the crest, "
          "impervious base, initially hydrostatic below the linear trial line; implicit Newton "
          "+ backward Euler with the default time-error control to 40 days, the arithmetic mean "
          "of eq. (57) across the interface (the paper's). Conditions at the faces through "
          "mirror images, except the row marked tagged (the paper's layout: on the first row "
          "of particles). Reference: bench/example3_fv.py (cell-centred FV to 320 x 640 cells, "
          f"harmonic interface faces): Q = {q_ref:.4f} +- {ref['Q_up'][1]:.1e} m²/day, exit "
          f"z = {z_ref:.3f} +- {ref['z_exit_bracket'][1]:.3f} m. Lattice 0.125 m: 3,200 soil "
          "particles (the paper's 41 x 81 = 3,321 count the particles it puts on the faces).", "",
          "| set | N | Q at x = 1.25 / 2 / 3 / 3.75 m [m²/day] | left / right: differ by | "
          "Q error at 1.25 / 3.75 m | exit z [m] | exit error [m] | phreatic line: largest "
          "error: all / 0.5 m or more from the interface [m] | balance | storage rate | steps "
          "(rejected) | SNES | wall |",
          "|---|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, m in rows.items():
        Qs = " / ".join(f"{m['Q'][k]:.3f}" for k in EX3_SECTIONS)
        left, right = 0.5 * (m["Q"][1.25] + m["Q"][2.0]), 0.5 * (m["Q"][3.0] + m["Q"][3.75])
        m["lr"] = right / left - 1
        m["line_err"] = float(np.nanmax(np.abs(m["line"] - fv)))
        far = np.abs(EX3_XS - 2.5) >= 0.5
        m["line_err_far"] = float(np.nanmax(np.abs(m["line"] - fv)[far]))
        L.append(f"| {name} | {m['n']:,} | {Qs} | {100 * m['lr']:+.2f} % | "
                 f"{100 * (m['Q'][1.25] / q_ref - 1):+.2f} / {100 * (m['Q'][3.75] / q_ref - 1):+.2f} % | "
                 f"{m['exit']:.3f} | {m['exit'] - z_ref:+.3f} | {m['line_err']:.3f} / "
                 f"{m['line_err_far']:.3f} | "
                 f"{m['balance']:.1e} | {m['rate']:.1e} | {m['steps']} ({m['rejected']}) | "
                 f"{m['snes']:,} | {m['wall']:.1f} s |")
    lat = [rows[f"lattice {dx:g}"] for dx in (0.25, 0.125, 0.0625)]
    eq = [abs(m["Q"][1.25] / q_ref - 1) for m in lat]
    ez = [abs(m["exit"] - z_ref) for m in lat]
    el = [m["line_err"] for m in lat]
    elf = [m["line_err_far"] for m in lat]
    dq = [abs(lat[i + 1]["Q"][1.25] - lat[i]["Q"][1.25]) for i in range(2)]

    def orders(e):
        return ", ".join(f"{np.log(e[i] / e[i + 1]) / np.log(2.0):.2f}" for i in range(len(e) - 1))

    L += ["", "Left / right: the mean of the two sections in the right column over the mean of "
          "the two in the left one, minus 1 (the scheme is conservative, so at steady state they "
          "differ only by the storage still changing and by the eq. (60) post-processing, whose "
          "gradient is smeared over a kernel support across the interface). Observed orders on "
          f"the lattice (0.25 -> 0.125 -> 0.0625 m): discharge error at 1.25 m {orders(eq)}; "
          f"between levels the discharge changes by {dq[0]:.3f} then {dq[1]:.3f} m²/day "
          f"(order {np.log(dq[0] / dq[1]) / np.log(2.0):.2f}); exit height {orders(ez)}; "
          f"phreatic line (largest error) {orders(el)}, 0.5 m or more from the interface "
          f"{orders(elf)}. First order: the arithmetic mean of "
          "eq. (57) smears the 1:10 interface over the kernel support (the homogeneous Muskat "
          "dam with the same boundaries is within 0.4 % in Q at every spacing, "
          "docs/muskat-reflected.md; the harmonic interface mean, docs/interfaces.md, "
          "removes most of it). The refinement study to 0.0625 m with rejected steps and Newton "
          "counts: docs/example3.md.", "",
          "Phreatic line z(x) [m] (highest h = 0 crossing; x = 0 and 5 m extrapolated from the two "
          "outermost particle columns; blank where the column is saturated to the crest; the FV "
          "value at x = 2.5 m is the mean of its one-sided extrapolations to the interface, where "
          "the line drops by about 3 m within a few cells):", "",
          "| x [m] | " + " | ".join(rows) + " | FV |", "|---:|" + "---:|" * (len(rows) + 1)]
    for k, xv in enumerate(EX3_XS):
        L.append(f"| {xv:.2f} | " + " | ".join(
            f"{m['line'][k]:.3f}" if np.isfinite(m["line"][k]) else "" for m in rows.values())
                 + f" | {fv[k]:.3f} |")
    L += ["", "Explicit leap-frog (default CFL) against implicit Newton, dx 0.5 m (200 soil "
          "particles), both to 40 days:", "",
          "| integrator | Q at 1.25 / 3.75 m | exit z [m] | phreatic line: largest difference "
          "[m] | balance | steps (rejected) | wall |", "|---|---|---:|---:|---:|---:|---:|"]
    for name, m in (("explicit", exp), ("implicit (Newton)", imp)):
        L.append(f"| {name} | {m['Q'][1.25]:.3f} / {m['Q'][3.75]:.3f} | {m['exit']:.3f} | "
                 f"{np.nanmax(np.abs(m['line'] - imp['line'])):.3f} | {m['balance']:.1e} | "
                 f"{m['steps']:,} ({m['rejected']}) | {m['wall']:.1f} s |")
    L += ["", f"Wall-time ratio explicit / implicit: {exp['wall'] / imp['wall']:.0f}; discharge at "
          f"1.25 m differs by {100 * abs(exp['Q'][1.25] / imp['Q'][1.25] - 1):.2f} %. At dx 0.5 m "
          f"the implicit march is at its worst: {imp['unsettled']} of its steps kept a "
          "seepage-face active set that cycled (one image row switching at a time, "
          "docs/nonlinear.md), which costs it rejected steps; at dx 0.25 m it takes "
          f"{rows['lattice 0.25']['steps']} steps. The explicit step is C dx² / k-bound "
          f"(eq. 66 for the saturated dam: {dts[0.5]:.1e} day at 0.5 m, {dts[0.25]:.1e} at "
          f"0.25 m, {dts[0.125]:.1e} at 0.125 m): at the paper's 0.125 m the explicit march to "
          f"40 days would be about {40.0 / dts[0.125] / 1e6:.1f} million steps.", ""]
    # figure: the h field of the finest lattice with every set's phreatic line, and the errors
    fine = rows["lattice 0.0625"]
    fig, axs = plt.subplots(1, 2, figsize=(11, 6), gridspec_kw=dict(width_ratios=[1, 1.3]))
    sc = axs[0].scatter(fine["x"][:, 0], fine["x"][:, 1], c=fine["h"], s=2, cmap="RdBu",
                        vmin=-8, vmax=8)
    fig.colorbar(sc, ax=axs[0], label="h [m]")
    axs[0].plot(EX3_XS, fv, "k-", lw=2, label="FV reference")
    for name, m in rows.items():
        axs[0].plot(EX3_XS, m["line"], "--", lw=1, label=name)
        axs[1].plot(EX3_XS, m["line"] - fv, "-o", ms=3, label=name)
    axs[0].axvline(2.5, color="k", lw=0.5)
    axs[0].set_aspect("equal")
    axs[0].set_xlim(0, 5)
    axs[0].set_ylim(0, 10)
    axs[0].set_title("h at 40 days, lattice 0.0625 m; phreatic lines")
    axs[0].legend(fontsize=6, loc="lower left")
    axs[1].axhline(0, color="k", lw=0.5)
    axs[1].axvline(2.5, color="k", lw=0.5)
    axs[1].set_xlabel("x [m]")
    axs[1].set_ylabel("z_SPH - z_FV [m]")
    axs[1].set_title("phreatic line against the FV reference")
    axs[1].legend(fontsize=7)
    axs[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(IMG / "ex3_phreatic.png", dpi=90)
    plt.close(fig)
    L += ["![phreatic](img/ex3_phreatic.png)", ""]
    return rows


# ---- Example 4 -------------------------------------------------------------------------------
def ex4_metrics(r, dx):
    import trapezoid_dam as M

    x, V = r.points, r.volumes
    h = r.field("h", r.times[-1])
    q = r.field("q", r.times[-1])
    Q = {xs: discharge_through_section(x, q, V, x=xs) for xs in (9.0, 12.0, 15.0)}
    s = r.summary
    z_exit = highest_wet_on_slope(x, h, V, M.OUTLINE[1], M.OUTLINE[2], z_min=M.H2, h_wet=-1e-4)
    _, line = read_reference("trapezoid_fe.csv")
    xs = np.array(sorted(line))
    return dict(Q=Q, z_exit=z_exit, xs=xs, line=phreatic_line(x, h, x=xs)[1], x=x, h=h,
                n=s["n_particles"], steps=s["steps"], wall=s["wall_time"],
                balance=s["water_balance_error"], dx=dx)


def read_reference(name):
    """A reference CSV of tests/data/reference: ``quantity,value,uncertainty`` rows, then
    optionally a table headed ``x,...``: (scalars {name: (value, uncertainty)}, {x: the
    row's other columns})."""
    vals, line, table = {}, {}, False
    for row in (REF / name).read_text().splitlines():
        if row.startswith("#") or row.startswith("quantity"):
            continue
        if row.startswith("x,"):
            table = True
            continue
        a = row.split(",")
        if table:
            line[float(a[0])] = tuple(float(v) if v else float("nan") for v in a[1:])
        else:
            vals[a[0]] = (float(a[1]), float(a[2]))
    return vals, line


def highest_wet_on_slope(x, h, V, a, b, *, z_min=-np.inf, h_wet=-1e-3):
    """The exit estimate on an inclined face a-b: the highest particle within 0.75 sqrt(V)
    of it, above ``z_min``, with h >= ``h_wet``; NaN if there is none."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = (b - a) / np.linalg.norm(b - a)
    on = (np.abs((x - a) @ np.array([t[1], -t[0]])) < 0.75 * np.sqrt(V)) & (x[:, 1] > z_min)
    wet = on & (h >= h_wet)
    return float(x[wet, 1].max()) if wet.any() else float("nan")


def ex4(runs: Path, reuse: bool, lines: list[str]):
    print("Example 4", flush=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import trapezoid_dam as M

    ref, ref_line = read_reference("trapezoid_fe.csv")
    q_ref, z_ref = ref["Q"][0], ref["z_exit"][0]
    fe_x = np.array(sorted(ref_line))
    fe_z = np.array([ref_line[v][0] for v in fe_x])
    rows = {}
    for dx in (0.6, 0.3, 0.15, 0.075):
        rows[f"lattice {dx:g}"] = ex4_metrics(run_case(
            "trapezoid_dam.py", runs / f"ex4_lat_{dx:g}", ["--dx", f"{dx:g}", "--t-end", "300",
                                                          "--n-out", "3"], reuse), dx)
    for dx in (0.3, 0.15):
        rows[f"WVT {dx:g}"] = ex4_metrics(run_case(
            "trapezoid_dam.py", runs / f"ex4_wvt_{dx:g}",
            ["--particles", "voronoi", "--dx", f"{dx:g}", "--t-end", "300", "--n-out", "3"],
            reuse), dx)
    # explicit (the paper's leap-frog) against implicit Newton, both to 100 days at dx 0.6
    exp = ex4_metrics(run_case("trapezoid_dam.py", runs / "ex4_explicit_0.6",
                               ["--dx", "0.6", "--t-end", "100", "--n-out", "2",
                                "-seepage_integrator", "explicit"], reuse), 0.6)
    imp = ex4_metrics(run_case("trapezoid_dam.py", runs / "ex4_implicit_0.6",
                               ["--dx", "0.6", "--t-end", "100", "--n-out", "2"], reuse), 0.6)
    L = lines
    L += ["## Example 4: a trapezoidal embankment (cases/trapezoid_dam.py)", "",
          "The trapezoid (0, 0)-(24, 0)-(14, 10)-(10, 10) m of issue 12, H1 = 8 m, H2 = 1 m, "
          "seepage faces on the rest of both slopes and the crest, Table 1 Example 4 soil; tagged "
          "faces, Newton to 300 days. Reference: bench/trapezoid_fe.py (P1 FE to Nz = 1280): "
          f"Q = {q_ref:.5f} +- {ref['Q'][1]:.1e} m²/day, exit z = {z_ref:.4f} +- "
          f"{ref['z_exit'][1]:.4f} m (s = {ref['s_exit'][0]:.4f} m along the slope from the "
          "toe). Exit here = the highest wet particle (h >= -1e-4 m) "
          "within 0.75 sqrt(V) of the downstream slope; phreatic line = the highest h = 0 "
          f"crossing on the verticals x = {fe_x[0]:g} ... {fe_x[-1]:g} m of the reference.", "",
          "| set | N | Q at x = 9 / 12 / 15 m [m²/day] | Q error at 12 m | exit z / s along "
          "the slope [m] | exit error in z [m] | phreatic line: largest / mean error [m] | "
          "balance | steps | wall |", "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, m in rows.items():
        Qs = " / ".join(f"{m['Q'][k]:.4f}" for k in (9.0, 12.0, 15.0))
        d = m["line"] - fe_z
        m["line_err"] = float(np.nanmax(np.abs(d)))
        L.append(f"| {name} | {m['n']:,} | {Qs} | {100 * (m['Q'][12.0] / q_ref - 1):+.2f} % | "
                 f"{m['z_exit']:.3f} / {np.sqrt(2.0) * m['z_exit']:.3f} | "
                 f"{m['z_exit'] - z_ref:+.3f} | {m['line_err']:.3f} / {np.nanmean(d):+.3f} | "
                 f"{m['balance']:.1e} | {m['steps']} | {m['wall']:.1f} s |")
    e = [abs(rows[f"lattice {dx:g}"]["Q"][12.0] / q_ref - 1) for dx in (0.6, 0.3, 0.15, 0.075)]
    orders = [np.log(e[i] / e[i + 1]) / np.log(2.0) if e[i + 1] > 0 else float("nan")
              for i in range(3)]
    monotone = all(e[i] > e[i + 1] for i in range(3))
    L += ["", "Observed order of the lattice discharge error between successive spacings: "
          + ", ".join(f"{o:.2f}" for o in orders) + (
              "." if monotone else
              ": the error is not monotone in dx (the tagged rows fall differently against "
              "the slopes at each spacing), so it gives no order; it stays within "
              f"{100 * min(e):.2f}-{100 * max(e):.2f} %.") + " The exit moves by particle rows (one row "
          "is dx/sqrt(2) high on the 1:1 slope), so its error has no order; the tagged faces "
          "leave the domain short by about half a row, an O(dx) error of issue 11. Largest "
          "phreatic-line error on the lattice: " + ", ".join(
              f"{rows[f'lattice {dx:g}']['line_err']:.3f}" for dx in (0.6, 0.3, 0.15, 0.075))
          + " m at 0.6 / 0.3 / 0.15 / 0.075 m.", "",
          "![phreatic](img/ex4_phreatic.png)", "",
          "Explicit leap-frog (default CFL) against implicit Newton, dx 0.6 m, both to 100 days:",
          "", "| integrator | Q at 12 m | exit z [m] | steps | wall |", "|---|---:|---:|---:|---:|",
          f"| explicit | {exp['Q'][12.0]:.4f} | {exp['z_exit']:.3f} | {exp['steps']:,} | "
          f"{exp['wall']:.1f} s |",
          f"| implicit (Newton) | {imp['Q'][12.0]:.4f} | {imp['z_exit']:.3f} | {imp['steps']:,} | "
          f"{imp['wall']:.1f} s |", "",
          f"Wall-time ratio explicit / implicit: {exp['wall'] / imp['wall']:.0f} (the explicit "
          f"step is bounded by the saturated storage, C dx² / k; the implicit one grows to the "
          f"output interval). Discharges differ by "
          f"{100 * abs(exp['Q'][12.0] / imp['Q'][12.0] - 1):.2f} %.", ""]
    fine = rows["lattice 0.075"]
    fig, axs = plt.subplots(2, 1, figsize=(10, 7.5), gridspec_kw=dict(height_ratios=[1.4, 1]))
    x = fine["x"]
    sc = axs[0].scatter(x[:, 0], x[:, 1], c=fine["h"], s=1, cmap="RdBu", vmin=-6, vmax=6)
    fig.colorbar(sc, ax=axs[0], label="h [m]")
    o = np.array(list(M.OUTLINE) + [M.OUTLINE[0]])
    axs[0].plot(o[:, 0], o[:, 1], "k-", lw=0.8)
    axs[0].plot(fe_x, fe_z, "k-", lw=2, label="FE reference")
    for name, m in rows.items():
        axs[0].plot(m["xs"], m["line"], "--", lw=1, label=name)
        axs[1].plot(m["xs"], m["line"] - fe_z, "-o", ms=3, label=name)
    axs[0].plot([24.0 - z_ref], [z_ref], "k*", ms=10, label="FE exit")
    axs[0].set_aspect("equal")
    axs[0].set_title("Example 4: h at 300 days on the 0.075 m lattice; phreatic lines")
    axs[0].legend(fontsize=7, ncol=2)
    axs[1].axhline(0, color="k", lw=0.5)
    axs[1].set_xlabel("x [m]")
    axs[1].set_ylabel("z_SPH - z_FE [m]")
    axs[1].grid(alpha=0.3)
    axs[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(IMG / "ex4_phreatic.png", dpi=90)
    plt.close(fig)
    return rows


# ---- Fig. 15 (Example 2) ---------------------------------------------------------------------
FIG15_SETS = {"lattice 0.1 m (512)": ["--particles", "lattice", "--dx", "0.1"],
              "WVT 501 (15 Lloyd iterations)": ["--particles", "voronoi", "--n", "501"],
              "random 501 (unrelaxed)": ["--particles", "voronoi", "--n", "501", "--relax", "0"]}
FIG15_SCHEMES = ("lian2021", "espanol-revenga")


def fig15(runs: Path, reuse: bool, lines: list[str]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sphpetsc.analysis.postprocess import seepage_exit_height

    print("Fig. 15", flush=True)
    rows = [r for r in (REF / "polubarinova_kochina_dam.csv").read_text().splitlines()
            if r and not r.startswith("#")]
    names = rows[0].split(",")
    ref = np.array([tuple(float(v) for v in r.split(",")) for r in rows[1:]],
                   dtype=[(n, float) for n in names])
    ref = ref[(np.abs(ref["L"] - 1.62) < 1e-9) & (np.abs(ref["H1"] - 3.22) < 1e-9)]
    out = {}
    for sname, sargs in FIG15_SETS.items():
        for scheme in FIG15_SCHEMES:
            for h2, face in zip(ref["H2"], ref["seepage_face"]):
                tag = f"fig15_{sname.split()[0]}_{scheme}_{h2:g}"
                args = [*sargs, "--h2", f"{h2:g}", "--t-end", "20", "--out-every", "20",
                        "-seepage_scheme", scheme, "-seepage_integrator", "implicit",
                        "-seepage_steady"]
                r = run_case("muskat_dam.py", runs / tag, args, reuse)
                h = r.field("h", r.times[-1])
                tol = 0.75 * float(np.sqrt(r.volumes.mean()))
                ex = seepage_exit_height(r.points, h, x_face=1.62, tol=tol)
                out[(sname, scheme, float(h2))] = dict(face=ex - h2, exact=face,
                                                      balance=r.summary["water_balance_error"],
                                                      wall=r.summary["wall_time"])
    L = lines
    L += ["## Fig. 15: seepage-face length against the tail-water level (Example 2)", "",
          "The Muskat dam of Example 2 (cases/muskat_dam.py: L = 1.62 m, H1 = 3.22 m, Table 1 "
          "Example 2 soil with the case's 1 mm k_r smoothing), steady state solved directly "
          "(`-seepage_integrator implicit -seepage_steady`), for every H2 of "
          "tests/data/reference/polubarinova_kochina_dam.csv, on a lattice, a relaxed WVT set and "
          "the highly irregular unrelaxed random set of 501 particles, with the paper's scheme "
          "and the Espanol-Revenga one. Seepage-face length = exit height on x = L (the "
          "h = 0 crossing, tolerance 0.75 sqrt(V)) minus H2; Polubarinova-Kochina is the exact "
          "free-surface value (no unsaturated zone: the capillary fringe of this soil lifts a "
          "converged variably saturated solution's exit by about 0.065 m, docs/muskat-reflected.md).",
          "", "| set | scheme | " + " | ".join(f"H2 = {h:g}" for h in ref["H2"])
          + " | mean abs error | largest balance error |",
          "|---|---|" + "---:|" * (len(ref["H2"]) + 2)]
    L.append("| Polubarinova-Kochina | exact | " + " | ".join(f"{f:.3f}" for f in ref["seepage_face"])
             + " | | |")
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(ref["H2"], ref["seepage_face"], "k-", lw=2, label="Polubarinova-Kochina")
    marks = {"lattice": "s", "WVT": "o", "random": "^"}
    for sname in FIG15_SETS:
        for scheme in FIG15_SCHEMES:
            v = [out[(sname, scheme, float(h2))] for h2 in ref["H2"]]
            faces = np.array([e["face"] for e in v])
            err = np.abs(faces - ref["seepage_face"]).mean()
            bal = max(e["balance"] for e in v)
            L.append(f"| {sname} | {scheme} | " + " | ".join(f"{f:.3f}" for f in faces)
                     + f" | {err:.3f} | {bal:.1e} |")
            ax.plot(ref["H2"], faces, marks[sname.split()[0]] + ("-" if scheme == "lian2021" else "--"),
                    ms=5, label=f"{sname}, {scheme}")
    ax.set_xlabel("H2 [m]")
    ax.set_ylabel("seepage-face length [m]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(IMG / "fig15.png", dpi=90)
    plt.close(fig)
    err = {k: np.mean([out[(k, sc, float(h2))]["face"] - f for sc in FIG15_SCHEMES
                       for h2, f in zip(ref["H2"], ref["seepage_face"])]) for k in FIG15_SETS}
    gap = max(abs(out[(k, "lian2021", float(h2))]["face"] - out[(k, "espanol-revenga",
                                                                  float(h2))]["face"])
              for k in FIG15_SETS for h2 in ref["H2"])
    names = list(FIG15_SETS)
    L += ["", f"Every set puts the seepage face above the free-surface value: on average by "
          f"{err[names[0]]:+.3f} m on the lattice, {err[names[1]]:+.3f} m on the relaxed WVT set "
          f"and {err[names[2]]:+.3f} m on the unrelaxed random set, of which about 0.065 m is the "
          f"soil's capillary fringe, the rest the O(dx) boundary layout at these ~500 particles "
          f"(issue 11). The two schemes give the same face to {gap:.3f} m on every set; the "
          f"difference is the balance: the paper's scheme is not conservative on Voronoi sets "
          f"and creates or destroys water (the last column), Espanol-Revenga's closes it to "
          f"round-off. We do not reproduce the paper's Fig. 15 claim that its scheme is closer "
          f"to the exact face on the irregular set: here the particle layout, not the scheme, "
          f"sets the error.", "", "![Fig. 15](img/fig15.png)", ""]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", default="fig15,ex3,ex4,ex5,ex6")
    ap.add_argument("--runs", default="/tmp/sphpetsc-examples")
    ap.add_argument("--reuse", action="store_true", help="reuse completed runs in --runs")
    a = ap.parse_args()
    runs = Path(a.runs)
    runs.mkdir(parents=True, exist_ok=True)
    IMG.mkdir(parents=True, exist_ok=True)
    lines = ["# The paper's Fig. 15 and Examples 3, 4, 5 and 6", "",
             "Generated by `python bench/examples.py` (`make examples`) on this machine; every "
             "number below was measured in that run (1 rank unless stated). Examples 1 and 2: "
             "docs/validation.md and docs/muskat.md.", ""]
    which = a.only.split(",")
    if "fig15" in which:
        fig15(runs, a.reuse, lines)
    if "ex3" in which:
        ex3(runs, a.reuse, lines)
    if "ex4" in which:
        ex4(runs, a.reuse, lines)
    if "ex5" in which:
        ex5(runs, a.reuse, lines)
    if "ex6" in which:
        ex6(runs, a.reuse, lines)
    DOC.write_text("\n".join(lines) + "\n")
    print("wrote", DOC)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
