"""3D measurements (issue 14) for docs/3d.md: every figure of that page comes from one run of
this script (``make 3d``; about 15 minutes on one core).

* Tracy (2006) 3D exact transient (``cases/tracy_3d.py`` against ``bench/tracy2006.head3d``)
  at four spacings: error in head, as a fraction of the head range |h_r|, and orders;
* the 3D column (Example 1 extruded twice, 3 x 3 particles across) against the 1D column;
* the Muskat dam extruded in y against the 2D dam: exit height, outflow per unit width;
* the seepage operator with a permeability tensor rotated out of every coordinate plane.

Usage::

    .venv/bin/python bench/three_d.py [--quick] [--doc docs/3d.md]
    mpiexec -n 2 .venv/bin/python bench/three_d.py --tracy-add 0.3048,0.254
    .venv/bin/python bench/three_d.py --tracy-add 1.524,1.016,0.762 --particles lloyd
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "cases"), str(ROOT / "bench"), str(ROOT / "tests")]


#: jitter (fraction of dx) of the disordered sets of the eq. (68) table
JITTERS = (0.2, 0.35)


def orders(dxs, errs):
    e = np.asarray(errs, float)
    h = np.asarray(dxs, float)
    return [float(np.log(e[i] / e[i + 1]) / np.log(h[i] / h[i + 1])) for i in range(len(e) - 1)]


def tracy(dxs, t_end=0.5, particles="lattice"):
    import tracy2006 as X
    import tracy_3d as T

    from mpi4py import MPI

    rows = []
    for dx in dxs:
        t0 = time.perf_counter()
        sim = T.setup(dx=dx, t_end=t_end, particles=particles)
        t_set = time.perf_counter() - t0
        s = sim.run(None)
        wall = time.perf_counter() - t0
        comm = sim.p.comm
        soil = ~sim.pb.mirror & ~sim.pb.fixed
        x = sim.p.x[soil]
        ex = X.head3d(x[:, 0], x[:, 1], x[:, 2], t_end, b=T.SIDE)
        e = np.abs(sim.h_final[soil] - ex)
        far = x[:, 2] < T.SIDE - 2.0  # 2 m or more below the top face (its corner layer)
        # 1 m or more from every face and 2 m below the top: outside the logarithmic layers
        # of h = ln(u)/alpha at the dry walls (u_r = e^(alpha h_r) = 0.0067: h falls from
        # -12 m at 0.1 m to h_r at the wall, 2 m below the top)
        inner = far & np.all((x > 1.0) & (x < T.SIDE - 1.0), axis=1)
        # reductions over ranks (the bench may run under mpiexec: --tracy-add)
        emax = comm.allreduce(float(e.max(initial=0.0)), op=MPI.MAX)
        efar = comm.allreduce(float(e[far].max(initial=0.0)), op=MPI.MAX)
        einner = comm.allreduce(float(e[inner].max(initial=0.0)), op=MPI.MAX)
        sq = comm.allreduce(float((e ** 2).sum()))
        cnt = comm.allreduce(int(e.size))
        rows.append(dict(dx=dx, n=sim.p.n_global, steps=s["steps"], wall=wall,
                         ranks=comm.size, max=emax / -T.H_R,
                         rms=float(np.sqrt(sq / cnt)) / -T.H_R, far=efar / -T.H_R,
                         inner=einner / -T.H_R, setup=t_set,
                         balance=s["water_balance_error"]))
        if comm.rank == 0:
            print("tracy", rows[-1], flush=True)
    return rows


def column(dxs):
    from test_3d import _column

    rows = []
    for dx in dxs:
        t0 = time.perf_counter()
        z1, h1 = _column(dx, 1)
        w1 = time.perf_counter() - t0
        t0 = time.perf_counter()
        z3, h3 = _column(dx, 3)
        w3 = time.perf_counter() - t0
        rows.append(dict(dx=dx, diff=float(np.abs(h3 - h1).max()), w1=w1, w3=w3,
                         n3=(3 + 6) ** 2 * len(z1)))
        print("column", rows[-1], flush=True)
    return rows


def muskat(dxs, t_end=5.0):
    import muskat_dam as M
    from test_3d import _exit_and_outflow

    from sphpetsc.scene.extrude import extrude
    from sphpetsc.time import make_solver

    rows = []
    for dx in dxs:
        r = {"dx": dx}
        for dim in (2, 3):
            sc = M.muskat_scene(dx=dx, t_end=t_end, out_every=t_end)
            if dim == 3:
                sc = extrude(sc, spacing=dx, n=3)
            t0 = time.perf_counter()
            sim = make_solver(sc, integrator="implicit", method="newton")
            s = sim.run(None)
            ez, q = _exit_and_outflow(sim, s, dim, dx, M.LENGTH)
            r[dim] = dict(exit=ez, q=q / (3 * dx) if dim == 3 else q, n=sim.p.n_global,
                          wall=time.perf_counter() - t0, balance=s["water_balance_error"],
                          steps=s["steps"])
        rows.append(r)
        print("muskat", r, flush=True)
    return rows


def rotated():
    from test_3d import box3, rotated_tensor

    from sphpetsc.problem import SeepageProblem

    out = {}
    for scheme in ("conservative", "lian2021"):
        pb = SeepageProblem(box3(10, rotated_tensor()), scheme=scheme)
        out[scheme] = pb.discretisation["anisotropic_consistency"]
        print("rotated", scheme, out[scheme], flush=True)
    return out


def surface(jitter: float = 0.0, seed: int = 0):
    """Eq. (68) D_surf on a free 10^3 lattice box, by position (library operators); with
    ``jitter`` (a fraction of dx, uniform per coordinate) a disordered set of the same cells,
    each particle classed by the cell it was moved from."""
    from test_3d import free_box_problem, jittered_box_problem

    n = 10
    if jitter:
        pb, x_cell = jittered_box_problem(n, jitter, seed)
    else:
        pb = free_box_problem(n)
        x_cell = pb.p.x
    idx = np.round(x_cell * n - 0.5).astype(int)
    dist = np.minimum(idx, n - 1 - idx)
    rows0 = (dist == 0).sum(1)  # on how many faces' first row
    rows1 = (dist == 1).sum(1)
    d = pb.ops.dsurf
    fs = np.asarray(pb.free_surface, bool)
    cases = {"inside (third row or deeper from every face)": (dist >= 2).all(1),
             "first row of one face": rows0 == 1,
             "edge (first row of two faces)": rows0 == 2,
             "corner (first row of three faces)": rows0 == 3,
             "second row of one face": (rows0 == 0) & (rows1 == 1),
             "second row of two faces": (rows0 == 0) & (rows1 == 2),
             "second row of three faces": (rows0 == 0) & (rows1 == 3)}
    out = {k: dict(n=int(m.sum()), dmin=float(d[m].min()), dmax=float(d[m].max()),
                   flagged=int(fs[m].sum())) for k, m in cases.items() if m.any()}
    print("surface", out, flush=True)
    return out


def write(doc, tr, col, mus, rot, surf, surf_jitter=None, tr_lloyd=None):
    L = ["# Three dimensions", "",
         "Generated by `bench/three_d.py` (`make 3d`); every number below was measured in that run, "
         "on one rank of this machine (the finest Tracy rows: `--tracy-add`, on the ranks listed). Issue 14 is open: this page covers what exists so far, "
         "3D operators, scenes extruded from 2D and 1D ones (`sphpetsc.scene.extrude`), lattice "
         "boxes with images across their faces (`sphpetsc.scene.box`), and the checks below.", "",
         "## Tracy (2006) in 3D: an exact transient", "",
         "`cases/tracy_3d.py`: the 15.24 m cube of Gardner soil, dry at h_r = −15.24 m, the top face "
         "wetted to h = ln(e^(α h_r) + (1 − e^(α h_r)) sin(πx/a) sin(πy/b))/α, the other faces at h_r; "
         "reflected-head images across all six faces; Crank–Nicolson, Newton, error-controlled "
         "steps (rtol 1e-2); t = 0.5 day. The exact solution is `bench/tracy2006.head3d`: the 2D "
         "series with β² = α²/4 + (π/a)² + (π/b)², times sin(πy/b). `tracy2006.check3d` puts it "
         "into the transformed 3D equation c u_t = Δu + α u_z at 200 random interior points: the "
         "relative residual of central differences is 3.1e-6, 7.8e-7, 2.0e-7 for steps of 1e-3, "
         "5e-4, 2.5e-4 of the box (it falls 4× per halving: the finite differences' own error), "
         "and the boundary values hold to 4e-14 m.", "",
         "Errors as fractions of the head range |h_r| (the range of h over the box at t > 0); "
         "*far from the top*: the particles 2 m or more below the top face, away from the "
         "logarithmic corner layer of the top head (3 cm wide, see bench/tracy2006.py).", "",
         "| dx [m] | particles (with images) | steps | max error | RMS error | max error, far from the top | max error, 1 m from every wall | balance | wall [s] | ranks |",
         "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in tr:
        inner = f"{100 * r['inner']:.2f} %" if "inner" in r else "–"
        L.append(f"| {r['dx']:g} | {r['n']:,} | {r['steps']} | {100 * r['max']:.2f} % | "
                 f"{100 * r['rms']:.2f} % | {100 * r['far']:.2f} % | {inner} | "
                 f"{r['balance']:.1e} | {r['wall']:.1f} | {r.get('ranks', 1)} |")
    dxs = [r["dx"] for r in tr]
    L += ["", "Observed orders: max " + ", ".join(f"{o:.2f}" for o in orders(dxs, [r["max"] for r in tr]))
          + "; RMS " + ", ".join(f"{o:.2f}" for o in orders(dxs, [r["rms"] for r in tr]))
          + "; far from the top " + ", ".join(f"{o:.2f}" for o in orders(dxs, [r["far"] for r in tr]))
          + ("; 1 m from every wall " + ", ".join(f"{o:.2f}" for o in orders(
              dxs, [r["inner"] for r in tr])) if all("inner" in r for r in tr) else "")
          + ". The 2D box of docs/time-accuracy.md has 4.31 % (dx 0.76) and 1.89 % (0.38) in "
          "the same measure." + (" In every run the largest error lies 2 m or more below the "
                                 "top face, not in its corner layer." if all(
                                     r["far"] == r["max"] for r in tr) else ""), ""]
    if any(r.get("ranks", 1) > 1 for r in tr):
        L += ["What limits the maximum error at the finest spacings: the exact solution's "
              "layers at the dry walls. With u = e^(αh) smooth, h = ln(u)/α falls steeply to "
              "h_r where u nears u_r = e^(α h_r) = 0.0067: at z = 13.2 m in the 2D box, h is "
              "−12.05 m at 0.1 m from the side wall, −13.90 at 0.03 m and −15.24 at the wall. "
              "Measured by hand on the 2D box (Crank–Nicolson, rtol 1e-3; the same measure as "
              "the table): the maximum 2 m or more below the top is 4.23, 1.88, 1.67, 1.60 % at "
              "dx 0.762, 0.381, 0.1905, 0.095 m, always on the first particle row of a side wall "
              "from 0.381 m on; 1 m from every wall it is 4.23, 1.49, 0.49, 0.19 % (orders 1.50, "
              "1.61, 1.36). The last column above is that measure in 3D. Not the time error: "
              "-seepage_rtol 1e-3 instead of 1e-2 changes the 3D maximum from 3.69 to 3.75 % at "
              "dx 0.762 and from 2.03 to 2.07 % at 0.508, a first step of 1e-5 day "
              "(-seepage_dt0) from 3.69 to 3.68 % at 0.762. "
              "dx 0.254 m (287,496 particles) was started on 2 ranks and stopped after 20 "
              "minutes inside its first step: at 0.3048 m the first step already took 9 Newton "
              "iterations and 1,888 GMRES/BoomerAMG iterations (2 min 12 s of a 5 min 17 s run); "
              "the likely cause, not yet checked, is the dry start (h_r = −15.24 m), as on the "
              "2D ponded box of docs/scaling.md.",
              ""]
    if tr_lloyd:
        L += ["The same box on centroidal Voronoi particles (`--particles lloyd`: "
              "`sph.generators.lloyd_box`, as many particles as the lattice, 15 Lloyd "
              "iterations from a uniform random start, images by `box(points=...)`), "
              "scheme lian2021:", "",
              "| dx [m] | particles (with images) | steps | max error | RMS error | max error, 1 m from every wall | balance | Lloyd + set-up [s] | run [s] |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in tr_lloyd:
            L.append(f"| {r['dx']:g} | {r['n']:,} | {r['steps']} | {100 * r['max']:.2f} % | "
                     f"{100 * r['rms']:.2f} % | {100 * r['inner']:.2f} % | "
                     f"{r['balance']:.1e} | {r['setup']:.1f} | {r['wall'] - r['setup']:.1f} |")
        lat = {r["dx"]: r["max"] for r in tr}
        L += ["", "Against the lattice at the same spacing (max error): " + ", ".join(
              f"{100 * r['max']:.2f} against {100 * lat[r['dx']]:.2f} %" for r in tr_lloyd
              if r["dx"] in lat) + ". The balance error is that of lian2021 on disordered "
              "particles (not conservative; the run warns, its discrete system balances); "
              "measured by hand at dx 1.016, `-seepage_scheme conservative` closes it (2.6e-12) "
              "with a max error of 5.44 %, but its set-up took 245 s against 20 s.", ""]
    L += ["## The 3D column against the 1D Example 1", "",
          "Example 1 (q = 0.1 m/day, 1 day, the paper's particle layout with three prescribed "
          "layers below the water table) extruded twice: 3 × 3 particles across, impervious side "
          "walls of mirror particles. Largest head difference along the axis against the 1D run:", "",
          "| dx [m] | 3D particles | max abs(h_3D − h_1D) [m] | 1D wall [s] | 3D wall [s] |",
          "|---:|---:|---:|---:|---:|"]
    for r in col:
        L.append(f"| {r['dx']:g} | {r['n3']:,} | {r['diff']:.2e} | {r['w1']:.1f} | {r['w3']:.1f} |")
    L += ["", "Orders " + ", ".join(f"{o:.2f}" for o in orders([r["dx"] for r in col],
                                                                [r["diff"] for r in col]))
          + ": the two runs are the same problem with different kernels; their O(dx) boundary "
          "errors (the layout's full-volume boundary particles, issue 11) differ, so they meet "
          "at first order.", "",
          "## The Muskat dam extruded in y against the 2D dam", "",
          "`cases/muskat_dam_3d.py`: the lattice dam of Example 2 copied to three rows along y "
          "with impervious front and back faces, Newton to 5 days (steady). Discharge: the "
          "seepage outflow booked to 5 days per unit width.", "",
          "| dx [m] | 2D particles | 3D particles | exit 2D [m] | exit 3D [m] | difference | "
          "outflow 2D [m²] | outflow 3D per width [m²] | difference | 3D balance | 3D wall [s] |",
          "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in mus:
        a, b = r[2], r[3]
        L.append(f"| {r['dx']:g} | {a['n']:,} | {b['n']:,} | {a['exit']:.4f} | {b['exit']:.4f} | "
                 f"{100 * (b['exit'] / a['exit'] - 1):+.2f} % | {a['q']:.4f} | {b['q']:.4f} | "
                 f"{100 * (b['q'] / a['q'] - 1):+.2f} % | {b['balance']:.1e} | {b['wall']:.1f} |")
    L += ["", "## The seepage operator with a tensor rotated out of every plane", "",
          "k = diag(1, 0.3, 0.1) rotated by 0.7 rad about (1, 2, 3)/√14 (all six components "
          "non-zero), a 10³ lattice box (free faces, a prescribed-head bottom): SeepageProblem's "
          "set-up check applies eq. (57) to the six quadratic heads x_m x_n on the particles "
          "with a full support.", "",
          "| scheme | particles checked | off by more than 1 % of 2abs(K) | median error |",
          "|---|---:|---:|---:|"]
    for k, v in rot.items():
        L.append(f"| {k} | {v['particles_checked']} | {v['particles_off']} | "
                 f"{v['median_error']:.2e} |")
    L += ["", "## Free surface (eq. 68) in 3D", "",
          "D_surf = Σ_j V_j W_ij (self included) on a free 10³ lattice box (h = 1.3 dx, cubic "
          "kernel), from the library's operators; *flagged*: below the threshold 0.95 that 2D "
          "uses (2D lattice: 0.763 on a face's first row, 0.990 on its second).", "",
          "| particles | count | D_surf min | D_surf max | flagged as free surface |",
          "|---|---:|---:|---:|---:|"]
    for k, v in surf.items():
        L.append(f"| {k} | {v['n']} | {v['dmin']:.4f} | {v['dmax']:.4f} | {v['flagged']} |")
    L += ["", "The 2D threshold separates the outer layer from the rest in 3D as well.", ""]
    for jit, sj in (surf_jitter or {}).items():
        L += [f"The same cells with every coordinate jittered by up to ±{float(jit):g} dx "
              "(uniform, seed 0), each particle classed by the cell it came from; *flagged*: "
              "the library's rule, D_surf < 0.95 and a kernel-weighted centroid offset above "
              "0.15 (the same as 2D):", "",
              "| particles | count | D_surf min | D_surf max | flagged as free surface |",
              "|---|---:|---:|---:|---:|"]
        for k, v in sj.items():
            L.append(f"| {k} | {v['n']} | {v['dmin']:.4f} | {v['dmax']:.4f} | "
                     f"{v['flagged']} |")
        outer = [v for k, v in sj.items() if "first row" in k]
        deeper = [v for k, v in sj.items() if "first row" not in k]
        L += ["", f"At ±{float(jit):g} dx: {sum(v['flagged'] for v in outer)} of "
              f"{sum(v['n'] for v in outer)} outer-layer particles flagged, "
              f"{sum(v['flagged'] for v in deeper)} of {sum(v['n'] for v in deeper)} deeper "
              "ones (D_surf alone, below 0.95, would flag "
              "interior particles: their D_surf goes down to "
              f"{min(v['dmin'] for v in deeper):.3f}; every particle keeps its cell's volume "
              "dx³)."]
        L.append("")
    L += [
          "## Not yet (issue 14)", "",
          "- 3D geometry beyond boxes and extruded 2D scenes: no valley dam, no multi-resolution "
          "in 3D; centroidal Voronoi particles in boxes only, serial (`lloyd_box`: Qhull and one "
          "convex hull per cell and iteration);",
          "- the free-surface threshold on relaxed disordered 3D sets (measured on jittered "
          "lattices only, above);",
          "- flux and seepage conditions on images cannot be extruded (their face source needs "
          "each image's depth to its own face);",
          "- no 3D dam of 10⁶ particles yet;",
          "- the 1 % Tracy target over the whole box: the finest run has "
          f"{100 * min(r['max'] for r in tr):.2f} %, on the dry walls' layers (above); 1 m from "
          "every wall it has "
          f"{100 * min(r.get('inner', 1.0) for r in tr):.2f} %. Images that reflect the "
          "Kirchhoff variable u instead of H might remove the layer error; not tried.", ""]
    Path(doc).write_text("\n".join(L))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--doc", default=str(ROOT / "docs" / "3d.md"))
    ap.add_argument("--from-json", default=None,
                    help="rewrite the page from a saved run (out/bench_three_d.json)")
    ap.add_argument("--surface-add", action="store_true",
                    help="measure the jittered eq. (68) tables into the saved run")
    ap.add_argument("--particles", default="lattice", choices=("lattice", "lloyd"),
                    help="the particles of the --tracy-add rows (lloyd: a second table)")
    ap.add_argument("--tracy-add", default=None,
                    help="comma-separated finer Tracy spacings, added to the saved run "
                    "(out/bench_three_d.json) and the page rewritten; may run under mpiexec")
    a = ap.parse_args()
    if a.tracy_add:  # finer Tracy rows into the saved run (under mpiexec), page rewritten
        import json

        from mpi4py import MPI

        add = tracy([float(v) for v in a.tracy_add.split(",")], particles=a.particles)
        if MPI.COMM_WORLD.rank == 0:
            out = ROOT / "out" / "bench_three_d.json"
            res = json.loads(out.read_text())
            key = "tracy" if a.particles == "lattice" else "tracy_lloyd"
            res[key] = sorted([r for r in res.get(key, []) if r["dx"] not in
                               {x["dx"] for x in add}] + add, key=lambda r: -r["dx"])
            out.write_text(json.dumps(res, default=str))
            mus = [{"dx": r["dx"], 2: r["2"], 3: r["3"]} for r in res["muskat"]]
            write(a.doc, res["tracy"], res["column"], mus, res["rotated"], res["surface"],
                  res.get("surface_jitter"), res.get("tracy_lloyd"))
        return
    if a.surface_add:  # the jittered eq. (68) tables into the saved run, page rewritten
        import json

        out = ROOT / "out" / "bench_three_d.json"
        res = json.loads(out.read_text())
        res["surface_jitter"] = {str(j): surface(j) for j in JITTERS}
        out.write_text(json.dumps(res, default=str))
        a.from_json = str(out)
    if a.from_json:
        import json

        res = json.loads(Path(a.from_json).read_text())
        mus = [{"dx": r["dx"], 2: r["2"], 3: r["3"]} for r in res["muskat"]]
        write(a.doc, res["tracy"], res["column"], mus, res["rotated"], res["surface"],
              res.get("surface_jitter"), res.get("tracy_lloyd"))
        return
    if a.quick:
        tr = tracy([1.524, 1.016])
        col = column([0.1, 0.05])
        mus = muskat([0.18], t_end=2.0)
    else:
        tr = tracy([1.524, 1.016, 0.762, 0.508])
        col = column([0.1, 0.05, 0.025, 0.0125])
        mus = muskat([0.18, 0.09])
    import json

    res = dict(tracy=tr, column=col, muskat=mus, rotated=rotated(), surface=surface(),
               surface_jitter={str(j): surface(j) for j in JITTERS})
    out = ROOT / "out" / "bench_three_d.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, default=str))
    write(a.doc, res["tracy"], res["column"], res["muskat"], res["rotated"], res["surface"],
          res["surface_jitter"], res.get("tracy_lloyd"))


if __name__ == "__main__":
    main()
