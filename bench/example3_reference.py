"""Converged FV reference for Example 3 (two-material rectangular dam).

Independent of the ``sphpetsc`` package: uses ``bench/example3_fv.py``
(which extends ``bench/richards2d_fv.py`` to Ks = 1 | 10 m/day columns split
at x = 2.5, harmonic two-point mean on the interface faces).

Grids Nx x Nz = 20x40, 40x80, 80x160, 160x320 (and 320x640 unless
--no640), square cells; the coarsest from the hydrostatic guess with
pseudo-transient continuation + Newton, the others from the interpolated
previous grid (grid sequencing) with Newton.  Arithmetic-at-interface is
solved on every grid as a sensitivity check (warm start from the harmonic
solution).  Observed orders from the three finest grids, Richardson
extrapolation ext = f3 + (f3 - f2)/(2^p - 1), uncertainty |ext - f3|.

Writes tests/data/reference/example3_fv.csv and bench/example3_reference.md.
Run single-threaded:  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python
bench/example3_reference.py
"""
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import example3_fv as e3  # noqa: E402
import richards2d_fv as rf  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CSV = os.path.join(ROOT, "tests", "data", "reference", "example3_fv.csv")
MD = os.path.join(ROOT, "bench", "example3_reference.md")
XPH = np.linspace(0.0, 5.0, 21)
SECT = (1.25, 2.0, 3.0, 3.75)


def robust_solve(nx, nz, h0=None, **kw):
    """Newton from h0 (if given); fall back to the hybrid Newton, then to
    PTC (400 steps or |R| < 1e-7) + Newton from h0, then from the
    hydrostatic guess.  Only converged solutions are accepted."""
    t0 = time.perf_counter()
    tries = []
    if h0 is not None:
        tries += [dict(h0=h0, hybrid=False), dict(h0=h0)]
        tries += [dict(h0=h0, globalize="ptc")]
    tries += [dict(h0=None, globalize="ptc")]
    for t in tries:
        r = e3.solve2(nx, nz, sections=SECT, x_phreatic=XPH, **t, **kw)
        if r["converged"]:
            break
        print("    (%dx%d %s: not converged, |R|=%.1e; next strategy)"
              % (nx, nz, {k: v for k, v in t.items() if k != "h0"},
                 r["resid_inf"]), flush=True)
    r["wall_total"] = time.perf_counter() - t0
    if not r["converged"]:
        raise RuntimeError("%dx%d did not converge" % (nx, nz))
    return r


def order_ext(v):
    a, b, c = v[-3:]
    p = rf._order(a, b, c)
    if not np.isfinite(p) or p <= 0:
        return p, float("nan"), abs(c - b)
    ext = c + (c - b) / (2 ** p - 1)
    return p, float(ext), abs(ext - c)


def main():
    t_all = time.perf_counter()
    grids = [(20, 40), (40, 80), (80, 160), (160, 320)]
    if "--no640" not in sys.argv:
        grids.append((320, 640))
    res, resA = {}, {}
    prev = None
    for (nx, nz) in grids:
        r = robust_solve(nx, nz, h0=prev)
        res[nx] = r
        prev = r["h"]
        ra = robust_solve(nx, nz, h0=r["h"], kmean_interface="arithmetic")
        resA[nx] = ra
        s = r["Q_sections"]
        print("%3dx%3d Q_up=%.8f Q_down=%.8f (dir %.6f seep %.6f) "
              "Q_top=%.1e sec=%s mism=%.1e | z_int=%.5f z_con=%.5f "
              "z_top=%.4f | |R|=%.0e its=%s ptc=%d conv=%s %.1fs | "
              "arith-iface Q=%.8f z_int=%.5f (%.1fs)"
              % (nx, nz, r["Q_up"], r["Q_down"], r["Q_down_dir"],
                 r["Q_seep"], r["Q_top"],
                 "/".join("%.8f" % q for q in s.values()),
                 r["Q_mismatch"], r["z_exit_interp"], r["z_exit_contour"],
                 r["z_exit_top"], r["resid_inf"], r["newton_per_outer"],
                 r["ptc_its"], r["converged"], r["wall_total"],
                 ra["Q_up"], ra["z_exit_interp"], ra["wall_total"]),
              flush=True)

    keys = ["Q_up", "Q_down", "Q_down_dir", "Q_seep", "Q_down_dir_lin",
            "Q_seep_lin", "z_exit_interp", "z_exit_contour", "z_exit_top"]
    nxs = [g[0] for g in grids]
    conv = {}
    print("\nconvergence (harmonic interface mean), three finest grids:")
    for key in keys:
        v = [res[n][key] for n in nxs]
        p, ext, unc = order_ext(v)
        conv[key] = (v, p, ext, unc)
        print("  %-15s %s | p=%.2f ext=%.6f unc=%.1e"
              % (key, " ".join("%.6f" % x for x in v), p, ext, unc))
    convA = {}
    print("arithmetic interface mean:")
    for key in ("Q_up", "z_exit_interp", "z_exit_contour"):
        v = [resA[n][key] for n in nxs]
        p, ext, unc = order_ext(v)
        convA[key] = (v, p, ext, unc)
        print("  %-15s %s | p=%.2f ext=%.6f unc=%.1e"
              % (key, " ".join("%.6f" % x for x in v), p, ext, unc))

    # phreatic line
    Zp = np.array([res[n]["z_phreatic"] for n in nxs])       # (ngrid, 21)
    Zl = np.array([res[n]["z_phreatic_interp_iface"] for n in nxs])
    meth = res[nxs[-1]]["phreatic_method"]
    ph = []
    for k, x in enumerate(XPH):
        p, ext, unc = order_ext(Zp[:, k])
        if not (np.isfinite(p) and 0.5 <= p <= 3.0):
            ext, unc = float("nan"), abs(Zp[-1, k] - Zp[-2, k])
        ph.append((x, Zp[-1, k], ext, unc, p, meth[k], Zl[-1, k]))
    for n in nxs:
        print("  %dx%d interface x=2.5 one-sided phreatic: left %.5f "
              "right %.5f" % (n, res[n]["Nz"], res[n]["z_phreatic_iface_left"],
                              res[n]["z_phreatic_iface_right"]))
    print("\nphreatic line (finest grid %dx%d):" % grids[-1])
    for x, z, ext, unc, p, m, zl in ph:
        print("  x=%.2f z=%.5f ext=%s unc=%.1e p=%.2f %s%s"
              % (x, z, "%.5f" % ext if np.isfinite(ext) else "   -   ", unc,
                 p, m, " (plain interp across iface: %.5f)" % zl
                 if m == "extrap_interface" else ""))

    wall = time.perf_counter() - t_all
    write_csv(grids, res, conv, ph)
    write_md(grids, res, resA, conv, convA, ph, wall)
    print("\nwrote %s and %s; total wall %.1f s" % (CSV, MD, wall))


def _fmt(x, f="%.6f"):
    return f % x if np.isfinite(x) else ""


def write_csv(grids, res, conv, ph):
    nf = grids[-1][0]
    lines = [
        "# Example 3 reference: steady seepage through a two-material "
        "rectangular earth dam (m, day; discharges per unit width m^2/day)",
        "# dam 0<=x<=5, 0<=z<=10; Ks = 1 m/day (x<2.5), 10 m/day (x>2.5); "
        "van Genuchten-Mualem alpha=3.383 1/m n=1.3774 l=1.25",
        "# BC: x=0 H=10 (whole face); x=5 H=2 for z<=2, seepage face above;"
        " crest z=10 seepage face; base no flux",
        "# solver: bench/example3_fv.py (cell-centred FV, two-point flux, "
        "arithmetic face mean, HARMONIC mean K_L(h_P),K_R(h_E) on the x=2.5 "
        "interface faces; seepage active set; Newton+SuperLU; independent "
        "of sphpetsc)",
        "# grids Nx x Nz = " + ", ".join("%dx%d" % g for g in grids)
        + " (square cells); Newton |R|inf < 1e-11",
        "# extrapolation: observed order p from the three finest grids, "
        "Richardson ext = f3 + (f3-f2)/(2^p-1); uncertainty = |ext - f3| "
        "(|f3-f2| where p is not meaningful: value then = finest grid)",
        "# Q_up = Q_down (+ Q_top = 0) to the solver tolerance; "
        "Q_sections equal Q_up (discrete conservation)",
        "# z_exit_interp: zero crossing (linear in z) of h in the last cell "
        "column; z_exit_contour: h=0 contour of the last two columns "
        "linearly extrapolated to x=5; z_exit_top: top of topmost seeping "
        "face (grid quantised, not extrapolated)",
        "# Q_down_dir/Q_seep: split of the x=5 outflow at z=2 (sub-face "
        "split); *_lin: cumulative face flux linearly interpolated at z=2",
        "# z_exit_bracket (recommended exit height): midpoint of "
        "[z_exit_contour, z_exit_interp] on the finest grid; uncertainty = "
        "max(half width, |change of z_exit_interp over the last "
        "refinement|); Q and the exit height converge non-monotonically "
        "(seepage set quantised), so their Richardson value is not used",
        "# phreatic rows: highest h=0 crossing per column (linear in z), "
        "linear in x between columns; x=0 and x=5 extrapolated linearly "
        "from the two nearest columns; x=2.5 (interface) = mean of the "
        "one-sided extrapolations from the two columns on each side",
        "# block 1 header 'quantity,value,uncertainty'; block 2 header "
        "'x,z_phreatic_finest,z_phreatic_extrapolated,uncertainty' "
        "(extrapolated empty where the observed order is not in [0.5,3]); "
        "see example3_fv.load_reference_csv",
        "quantity,value,uncertainty",
    ]
    for key in ("Q_up", "Q_down_dir", "Q_seep", "Q_down_dir_lin",
                "Q_seep_lin", "z_exit_interp", "z_exit_contour"):
        v, p, ext, unc = conv[key]
        val = ext if np.isfinite(ext) else v[-1]
        lines.append("%s,%.6f,%.2e" % (key, val, unc))
    zi, zc = res[nf]["z_exit_interp"], res[nf]["z_exit_contour"]
    ui = abs(conv["z_exit_interp"][0][-1] - conv["z_exit_interp"][0][-2])
    lines.append("z_exit_bracket,%.6f,%.2e"
                 % (0.5 * (zi + zc), max(0.5 * abs(zi - zc), ui)))
    lines.append("Q_top,%.1e,0" % res[nf]["Q_top"])
    lines.append("z_exit_top_finest,%.6f,%.2e"
                 % (res[nf]["z_exit_top"], 10.0 / grids[-1][1]))
    lines.append("x,z_phreatic_finest,z_phreatic_extrapolated,uncertainty")
    for x, z, ext, unc, p, m, zl in ph:
        lines.append("%.2f,%.6f,%s,%.2e" % (x, z, _fmt(ext), unc))
    with open(CSV, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def write_md(grids, res, resA, conv, convA, ph, wall):
    nxs = [g[0] for g in grids]
    L = ["# Example 3 FV reference (two-material dam, steady)", "",
         "Generated by `bench/example3_reference.py` (solver "
         "`bench/example3_fv.py`, independent of sphpetsc). "
         "Ks = 1 | 10 m/day split at x = 2.5; harmonic two-point mean "
         "K_f = 2 K_L(h_P) K_R(h_E)/(K_L+K_R) on interface faces, "
         "arithmetic elsewhere. Units m, day; Q in m^2/day.", "",
         "| grid | Q_up | Q_down | Q_dir | Q_seep | Q(1.25) | Q(2.0) | "
         "Q(3.0) | Q(3.75) | Q_top | mismatch | z_exit_interp | "
         "z_exit_contour | z_exit_top | Newton its | wall s |",
         "|" + "---|" * 16]
    for n in nxs:
        r = res[n]
        s = list(r["Q_sections"].values())
        L.append("| %dx%d | %.6f | %.6f | %.6f | %.6f | %.6f | %.6f | "
                 "%.6f | %.6f | %.0e | %.0e | %.5f | %.5f | %.4f | %s | "
                 "%.1f |"
                 % (n, r["Nz"], r["Q_up"], r["Q_down"], r["Q_down_dir"],
                    r["Q_seep"], *s, r["Q_top"], r["Q_mismatch"],
                    r["z_exit_interp"], r["z_exit_contour"],
                    r["z_exit_top"], sum(r["newton_per_outer"])
                    + r["ptc_its"], r["wall_total"]))
    L += ["", "Convergence (three finest grids):", "",
          "| quantity | values | order p | extrapolated | uncertainty |",
          "|---|---|---|---|---|"]
    for key, (v, p, ext, unc) in conv.items():
        L.append("| %s | %s | %.2f | %s | %.1e |"
                 % (key, ", ".join("%.6f" % x for x in v), p,
                    _fmt(ext), unc))
    L += ["", "Sensitivity: arithmetic mean on the interface faces:", "",
          "| grid | Q_up arith | Q_up harm | diff | z_exit_interp arith | "
          "diff |", "|---|---|---|---|---|---|"]
    for n in nxs:
        a, h = resA[n], res[n]
        L.append("| %dx%d | %.6f | %.6f | %+.2e | %.5f | %+.2e |"
                 % (n, a["Nz"], a["Q_up"], h["Q_up"],
                    a["Q_up"] - h["Q_up"], a["z_exit_interp"],
                    a["z_exit_interp"] - h["z_exit_interp"]))
    for key, (v, p, ext, unc) in convA.items():
        L.append("")
        L.append("arithmetic %s: p = %.2f, extrapolated %s +- %.1e"
                 % (key, p, _fmt(ext), unc))
    L += ["", "Phreatic line (finest grid %dx%d):" % grids[-1], "",
          "| x | z finest | z extrapolated | uncertainty | order | "
          "method |", "|---|---|---|---|---|---|"]
    for x, z, ext, unc, p, m, zl in ph:
        L.append("| %.2f | %.5f | %s | %.1e | %.2f | %s%s |"
                 % (x, z, _fmt(ext, "%.5f"), unc, p, m,
                    " (plain interp: %.5f)" % zl
                    if m == "extrap_interface" else ""))
    L += ["", "One-sided phreatic heights at the interface x = 2.5 "
          "(linear extrapolation from the two columns on each side):", "",
          "| grid | left | right |", "|---|---|---|"]
    for n in nxs:
        L.append("| %dx%d | %.5f | %.5f |" % (n, res[n]["Nz"],
                 res[n]["z_phreatic_iface_left"],
                 res[n]["z_phreatic_iface_right"]))
    L += ["", "Total wall time %.0f s (single thread)." % wall, ""]
    with open(MD, "w") as fh:
        fh.write("\n".join(L))


if __name__ == "__main__":
    main()
