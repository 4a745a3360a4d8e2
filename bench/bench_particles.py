"""Particle-generation benchmark and the generator of ``docs/particles.md``.

Times weighted-Voronoi/Lloyd generation (15 iterations, Table 2) for uniform and three-band
multi-resolution sets on a dam-like, non-convex domain (Example 5 of Lian et al. 2021), reports
the quality figures of :func:`sphpetsc.sph.generators.quality` for each set, and draws the Fig. 7-8
style pictures. Every number and picture in ``docs/particles.md`` comes from this script.

Run (one core; BLAS threads pinned to 1)::

    .venv/bin/python bench/bench_particles.py            # 1e4, 3e4, 1e5 -> docs/particles.md
    .venv/bin/python bench/bench_particles.py --quick    # 1e4 only (a check, ~1 min)
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from shapely.geometry import box  # noqa: E402

from sphpetsc.sph.generators import (  # noqa: E402
    add_boundary_layers,
    generate,
    quality,
    smoothing_lengths,
    voronoi_neighbours,
)
from sphpetsc.scene.geometry import Domain  # noqa: E402

logger = logging.getLogger("bench_particles")

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
DOC = ROOT / "docs" / "particles.md"

#: Example 5 start counts per elevation band (Section 5.5).
EXAMPLE5_COUNTS = {"low": 2411, "mid": 3165, "top": 2246}


def dam_domain() -> Domain:
    """Foundation 800 m x 80 m under a 3:1 dam 600 m wide at its base, crest at z = 160 m.

    Bands as in Example 5: 0 < z < 80, 80 <= z < 120, z >= 120. With the Example 5 counts the
    target spacings are 5.2 m, 2.5 m and 2.1 m ("2.5 m to 5.0 m" in the paper).
    """
    outline = [(0, 0), (800, 0), (800, 80), (700, 80), (460, 160), (340, 160), (100, 80),
               (0, 80)]
    return Domain(
        outline,
        regions={"low": box(0, 0, 800, 80), "mid": box(0, 80, 800, 120),
                 "top": box(0, 120, 800, 160)},
        boundaries={"bottom": [(0, 0), (800, 0)],
                    "upstream": [(0, 0), (0, 80), (100, 80), (340, 160)],
                    "downstream": [(460, 160), (700, 80), (800, 80), (800, 0)]},
    )


def scaled_counts(n_total: int) -> dict[str, int]:
    """Example 5 band counts scaled to ``n_total`` particles."""
    total = sum(EXAMPLE5_COUNTS.values())
    return {k: max(1, int(round(v * n_total / total))) for k, v in EXAMPLE5_COUNTS.items()}


def timed(func, *args, **kwargs):
    """(result, wall seconds, CPU seconds of this process)."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = func(*args, **kwargs)
    return out, time.perf_counter() - w0, time.process_time() - c0


def run_sizes(domain: Domain, sizes: list[int]) -> list[dict]:
    """Generate, time and assess uniform and three-band sets of each size."""
    rows = []
    for n in sizes:
        for kind in ("uniform", "three-band"):
            if kind == "uniform":
                pset, wall, cpu = timed(generate, "voronoi", domain, n=n, seed=1, max_iter=15,
                                        tol=0.0)
            else:
                pset, wall, cpu = timed(generate, "multires", domain, counts=scaled_counts(n),
                                        seed=1, max_iter=15, tol=0.0)
            q, q_wall, _ = timed(quality, pset, domain)
            area_err = abs(pset.volumes.sum() - domain.area) / domain.area
            row = {"kind": kind, "n": len(pset), "wall": wall, "cpu": cpu,
                   "per_iter": wall / (len(pset.convergence)), "e0": pset.convergence[0],
                   "e15": pset.convergence[-1], "area_err": area_err, "q": q, "q_wall": q_wall,
                   "final_counts": pset.params.get("final_counts")}
            logger.info("%s N=%d: %.1f s wall, %.1f s cpu, E_r %.3g -> %.3g, %s", kind, len(pset),
                        wall, cpu, row["e0"], row["e15"], q)
            rows.append(row)
    return rows


def fig7(path: Path) -> list[float]:
    """Fig. 7 style: random start, 1, 5 and 15 Lloyd iterations on an L-shaped domain."""
    domain = Domain([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.6))
    for ax, it in zip(axes[:4], (0, 1, 5, 15)):
        pset = generate("voronoi", domain, n=300, seed=4, max_iter=it, tol=0.0)
        pset.plot(ax, color_by="volume", domain=domain)
        ax.set_title(f"{'random start' if it == 0 else f'{it} iteration' + 's' * (it > 1)}")
        ax.set_xticks([])
        ax.set_yticks([])
    history = list(pset.convergence)
    axes[4].semilogy(history, "o-")
    axes[4].set_xlabel("Lloyd iteration k")
    axes[4].set_ylabel("$E_r$, eq. (61)")
    axes[4].grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return history


def fig8(domain: Domain, path: Path):
    """Fig. 8 style: Example 5 counts before and after 15 iterations (colour = volume)."""
    before = generate("multires", domain, counts=EXAMPLE5_COUNTS, seed=1, max_iter=0)
    after = generate("multires", domain, counts=EXAMPLE5_COUNTS, seed=1, max_iter=15, tol=0.0)
    paper = generate("multires", domain, counts=EXAMPLE5_COUNTS, seed=1, max_iter=15, tol=0.0,
                     transition=0.0)
    fig, axes = plt.subplots(3, 1, figsize=(13, 10))
    titles = ["(a) random start, 2411 + 3165 + 2246 points in three bands",
              "(b) after 15 iterations, smoothed density (default transition)",
              "(c) after 15 iterations, piecewise-constant density (transition = 0)"]
    vmax = np.percentile(after.volumes, 99.5)
    for ax, pset, title in zip(axes, (before, after, paper), titles):
        pset.plot(ax, color_by="volume", show_points=False, domain=domain)
        ax.collections[0].set_clim(0, vmax)
        ax.set_title(title)
        ax.set_xlim(-5, 805)
        ax.set_ylim(-5, 165)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return before, after, paper


def fig_layers(path: Path):
    """Boundary layers on a lattice and on a Voronoi set (L-shape, re-entrant corner)."""
    domain = Domain([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)],
                    boundaries={"notch": [(2, 1), (1, 1), (1, 2)], "bottom": [(0, 0), (2, 0)]})
    lat = add_boundary_layers(generate("lattice", domain, spacing=0.1), domain,
                              ["notch", "bottom"])
    vor = add_boundary_layers(generate("voronoi", domain, n=400, seed=2), domain,
                              ["notch", "bottom"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, pset, title in zip(axes, (lat, vor), ("square lattice dx = 0.1", "Voronoi, N = 400")):
        pset.plot(ax, show_cells=pset.cell_vertices is not None, domain=domain)
        ax.set_title(f"{title}: 3 layers outside 'notch' and 'bottom'")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return lat, vor


def with_h_rule(pset, rule: str):
    """``pset`` with its smoothing lengths recomputed by another rule."""
    pairs = voronoi_neighbours(pset.points, dam_domain())
    h = smoothing_lengths(pset.volumes, rule=rule, region_ids=pset.region_ids,
                          neighbour_pairs=pairs)
    return replace(pset, h=h)


def fmt_q(q) -> str:
    """Quality figures as table cells."""
    vr = "–" if q.volume_ratio_voronoi_max is None else f"{q.volume_ratio_voronoi_max:.2f}"
    return (f"{q.neighbours_min} / {q.neighbours_mean:.1f} / {q.neighbours_max} | "
            f"{q.volume_ratio_max:.2f} | {vr} | {q.nn_distance_min:.2f} | "
            f"{q.laplacian_error_interior:.2e} ({q.n_interior}) | {q.laplacian_error_all:.2e}")


QHEAD = ("| set | N | neighbours min / mean / max | V ratio (2h pairs) | V ratio (Voronoi) | "
         "min d_nn/√V | max abs(∇²f − 4), interior (n) | all particles |\n"
         "|---|---|---|---|---|---|---|---|\n")


def write_doc(rows, history7, sets8, layers) -> None:
    """Write docs/particles.md from the measured numbers."""
    domain = dam_domain()
    before, after, paper = sets8
    lat, vor = layers
    sizes = sorted({r["n"] for r in rows if r["kind"] == "uniform"})
    lines = []
    add = lines.append
    add("# Particle generation\n")
    add("<!-- generated by bench/bench_particles.py; do not edit by hand -->\n")
    add("`sphpetsc.sph.generators` fills a `sphpetsc.scene.geometry.Domain` (polygons, named regions, "
        "boundary segments, interfaces) with SPH particles. Generators are chosen by name "
        "(`generate(name, domain, **params)`): `lattice` (square or hex), `random`, `voronoi` "
        "(Lloyd relaxation, Table 2 of Lian et al. 2021) and `multires` (weighted Voronoi with "
        "points free to cross sub-region borders, Fig. 8 / Example 5). "
        "`add_boundary_layers` adds three layers of boundary particles outside chosen "
        "segments, each linked to its nearest real particle (eq. 74). Sets save to HDF5 "
        "(`save_hdf5`/`load_hdf5`), export to VTU/XDMF (`write`) and plot themselves.\n")
    add("## Lloyd relaxation (Fig. 7)\n")
    add("![Fig. 7 style](img/particles_fig7.png)\n")
    add("300 random points in an L-shaped domain, Voronoi cells clipped to the domain and "
        "coloured by area, after 0, 1, 5 and 15 iterations; right: the convergence error of "
        "eq. (61) per diagram: " + ", ".join(f"{e:.3g}" for e in history7) + ".\n")
    add("The centre of each cell is its area centroid, not Table 2's vertex average (see the "
        "`lloyd` docstring); the cell areas sum to the domain area to round-off.\n")
    add("## Multi-resolution (Fig. 8, Example 5)\n")
    add("![Fig. 8 style](img/particles_fig8.png)\n")
    add("The dam-like test domain (foundation 800 m × 80 m, 3:1 dam with crest at z = 160 m, "
        "two re-entrant corners) is split into Example 5's three elevation bands with "
        f"Example 5's start counts {EXAMPLE5_COUNTS} (the paper's total of 8022 is a slip: the "
        f"counts sum to {sum(EXAMPLE5_COUNTS.values())}). Target spacings √(A_r/n_r): "
        + ", ".join(f"{k} {np.sqrt(domain.region_area(k) / v):.2f} m"
                    for k, v in EXAMPLE5_COUNTS.items()) + ".\n")
    add("The relaxation is driven by one density ρ = a(x)⁻² over the whole domain (a = target "
        "cell area), so points move freely across band borders; the default smooths log a with "
        f"a Gaussian of width {after.params['transition']:.1f} m (4 × the coarsest spacing). "
        f"Final counts per band: smoothed {after.params['final_counts']}, piecewise-constant "
        f"{paper.params['final_counts']}. h = 1.3 √V_max per band as in the paper.\n")
    add(QHEAD + "\n".join(
        f"| {name} | {len(p)} | {fmt_q(quality(p, domain))} |"
        for name, p in (("(a) random start", before), ("(b) smoothed, 15 it.", after),
                        ("(c) piecewise constant, 15 it.", paper))) + "\n")
    add("Smoothing-length rules on set (b) (`h_rule`; same particles, only h changes): "
        "`region` is the paper's 1.3 √V_max per band, `neighbours` the per-particle "
        "1.3 √(max V over the particle and its Voronoi neighbours), `global` one h = 1.3 √V_max.\n")
    add(QHEAD.replace("| set |", "| h_rule |") + "\n".join(
        f"| {rule} | {len(after)} | {fmt_q(quality(with_h_rule(after, rule), domain))} |"
        for rule in ("region", "neighbours", "global")) + "\n")
    add("## Boundary layers\n")
    add("![boundary layers](img/particles_layers.png)\n")
    add("Layer k lies at distance (k − ½)·dx outside the segment (parallel offset with round "
        "joins), sampled every ≈ dx; on a square lattice it continues the lattice exactly. "
        f"Lattice: {len(lat.ghosts)} boundary particles, Voronoi: {len(vor.ghosts)}.\n")
    add("## Quality and timings (15 Lloyd iterations, dam domain)\n")
    add(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores shared "
        "with other jobs, one process, BLAS threads 1; numpy "
        f"{np.__version__}. Wall and CPU time of `generate` (16 Voronoi diagrams: start + 15 "
        "updates); `quality` (including the eq. (52) operator) is timed separately.\n")
    add("| set | N | wall [s] | CPU [s] | wall / diagram [s] | E_r start → 15 | area sum rel. "
        "error | quality() wall [s] |\n|---|---|---|---|---|---|---|---|")
    for r in rows:
        add(f"| {r['kind']} | {r['n']} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['per_iter']:.2f} | "
            f"{r['e0']:.3f} → {r['e15']:.4f} | {r['area_err']:.1e} | {r['q_wall']:.1f} |")
    add("")
    uni = [r for r in rows if r["kind"] == "uniform"]
    if len(uni) > 1:
        slope = np.polyfit(np.log([r["n"] for r in uni]), np.log([r["wall"] for r in uni]), 1)[0]
        add(f"Uniform sets: wall time grows as N^{slope:.2f} over N = {sizes[0]}…{sizes[-1]}.\n")
    add(QHEAD + "\n".join(f"| {r['kind']} | {r['n']} | {fmt_q(r['q'])} |" for r in rows) + "\n")
    add("Definitions (`quality`): neighbours are real particles within 2h_ij, "
        "h_ij = (h_i + h_j)/2; V ratio = max V_i/V_j over those pairs, and over Voronoi "
        "(Gabriel) neighbours; d_nn = distance to the nearest particle; the operator error is "
        "eq. (52) (`sphpetsc.sph.operators.second_derivatives`, cubic spline) on f = x² + y², "
        "over particles at least 2·max h (over their neighbours) from the boundary, and over all "
        "particles (no boundary layers: truncated support at the boundary).\n")
    DOC.write_text("\n".join(lines))
    logger.info("wrote %s", DOC)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only N = 1e4 (no doc rewrite)")
    parser.add_argument("--sizes", type=int, nargs="*", default=[10_000, 30_000, 100_000])
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    logging.getLogger("sphpetsc").setLevel(logging.WARNING)
    domain = dam_domain()
    rows = run_sizes(domain, [10_000] if args.quick else args.sizes)
    if args.quick:
        return
    IMG.mkdir(parents=True, exist_ok=True)
    history7 = fig7(IMG / "particles_fig7.png")
    sets8 = fig8(domain, IMG / "particles_fig8.png")
    layers = fig_layers(IMG / "particles_layers.png")
    write_doc(rows, history7, sets8, layers)


if __name__ == "__main__":
    main()
