"""A cost model for a large 2D dam on many ranks, built from the per-rank figures measured by
``bench/large_scale.py`` (imported by it; ``model_section(results)`` returns markdown lines).

What is measured on this machine (2 cores, shared memory) and what is assumed for a cluster is
kept apart: every assumption is a named constant below and is printed in the document.

Model of one Newton iteration on P ranks with n = N / P particles each::

    t_newton = f_bw * t_row * n * (m_nk + k(N) * m_k)                    compute
             + (k(N) * e_k + e_nk) * (8 alpha + 8 B * g(n) / beta)       halo exchanges
             + (k(N) * r_k + r_nk) * alpha_red * log2 P                  reductions

* t_row   : one MatMult of W per particle per core, measured (2 ranks, largest N);
* m_nk    : residual + Jacobian + PC set-up per Newton iteration, in MatMults (measured);
* m_k     : one KSP iteration (SpMV + AMG V-cycle + Gram-Schmidt) in MatMults (measured);
* k(N)    : KSP iterations per Newton iteration, a power law fitted to the weak-scaling rows;
* e_k, r_k: halo exchanges and MPI reductions per KSP iteration, counted by PETSc's log at 2
            ranks (one neighbour, so messages per rank = exchanges);
* e_nk, r_nk: the same per Newton iteration outside KSP (PETSc's count; the solver's own
            mpi4py reductions, about ten per time step, are added as R_STEP);
* g(n)    : ghost particles of a square RCB sub-domain, 4 * depth * sqrt(n), with the ghost
            depth measured from the 2-rank halo (one straight cut through a square box);
* f_bw    : memory bandwidth per core here / per core on the assumed cluster node.
"""

from __future__ import annotations

import math

# --- assumptions for the cluster (not measured here) -----------------------------------------
N_DAM = 1e8  # particles of the 2D dam
RANKS = (64, 128, 256, 512, 1024)
ALPHA_NET = 2.0e-6  # s, inter-node MPI latency (InfiniBand HDR class: 1-2 us)
BETA_NET = 10e9  # B/s, inter-node bandwidth per rank pair under load (HDR: 25 GB/s per link)
ALPHA_RED = 3.0e-6  # s per log2(P) stage of an allreduce of a few doubles
NODE_BW = 300e9  # B/s, STREAM bandwidth of a 2-socket 128-core node (EPYC class)
NODE_CORES = 128
R_STEP = 10  # the implicit solver's own allreduces per time step (active set, checks, balance)
OUTPUTS = 50  # output times of the run
FS_BW = 5e9  # B/s, aggregate parallel file-system bandwidth for the HDF5 writes
BYTES_OUT = 48  # per particle per output (h, H, S_r, k, q)


def _fit_power(xs, ys):
    """Least-squares fit of log y = log a + b log x; returns (a, b)."""
    lx = [math.log(x) for x in xs]
    ly = [math.log(max(y, 1e-30)) for y in ys]
    m = len(lx)
    mx, my = sum(lx) / m, sum(ly) / m
    sxx = sum((x - mx) ** 2 for x in lx)
    b = sum((x - mx) * (y - my) for x, y in zip(lx, ly)) / sxx if sxx > 0 else 0.0
    return math.exp(my - b * mx), b


def _fmt_t(s: float) -> str:
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    if s < 3 * 365 * 86400:
        return f"{s / 86400:.1f} days"
    return f"{s / (365 * 86400):.0f} years"


def model_section(res: dict, default_pc: str | None = None) -> list[str]:
    L = ["## Cost model: a 10⁸-particle 2D dam on 64–1024 ranks", ""]
    mem = [r for r in res.get("memory", []) if "error" not in r]
    two = [r for r in mem if r["ranks"] == 2]
    comm = res.get("comm") or {}
    sol = [r for r in res.get("solver", []) if "error" not in r and r.get("events")]
    missing = [name for name, ok in (("explicit 2-rank memory/rate rows", two),
                                     ("MPI latency/bandwidth (comm)", comm),
                                     ("Newton solver rows", sol)) if not ok]
    if missing:
        return L + [f"Not computed: missing measurements ({', '.join(missing)}).", ""]
    ref = max(two, key=lambda r: r["particles"])
    N0 = ref["particles"]
    t_mv = ref["matmult_wall"]
    t_row = t_mv / (N0 / 2)
    nnz_row = ref["bytes"]["mat_nonzeros"] / ref["bytes"]["rows"]
    n_w = nnz_row / 3.0  # G_x, G_y, W have the same pattern
    bw_here = (n_w * 12 + 3 * 8) / t_row  # bytes a MatMult of W streams per row / time
    bw_node = NODE_BW / NODE_CORES
    f_bw = max(bw_here / bw_node, 1.0)
    ghosts = ref["bytes"]["halo"] / (8 * 2 + 8 * 5)
    depth = ghosts / math.sqrt(N0)
    alpha = max(ALPHA_NET, comm["latency"])
    beta = min(BETA_NET, comm["bandwidth"])

    # the model checked against a measurement it was not built from: 2 ranks from 1 rank
    check = []
    one = {r["particles"]: r for r in mem if r["ranks"] == 1}
    for r in two:
        a = one.get(r["particles"])
        if not a:
            continue
        n = r["particles"]
        g = r["bytes"]["halo"] / 56
        x_ex = math.ceil(a["rate_in_matmults"])
        pred = a["rate_wall"] / 2 + x_ex * (comm["latency"] + 8 * g / comm["bandwidth"])
        check.append((n, a["rate_wall"], pred, r["rate_wall"]))

    # Newton: per preconditioner, fit k(N) and take the per-iteration figures at the largest N
    by_pc: dict[str, list] = {}
    for r in sol:
        by_pc.setdefault(r["pc_name"], []).append(r)
    models = {}
    for name, rows in by_pc.items():
        rows = sorted(rows, key=lambda r: r["particles"])
        if len(rows) < 2:
            continue
        big = rows[-1]
        ev = big["events"]
        nn = max(big["nonlinear_iterations"], 1)
        its = max(big["linear_iterations"], 1)
        mm = big["matmult_wall"]

        def t(e):
            return ev.get(e, {}).get("time", 0.0)

        def red(e):
            return ev.get(e, {}).get("reductions", 0.0)

        def msg(e):
            return ev.get(e, {}).get("messages", 0.0) / big["ranks"]
        m_nk = (t("implicit_residual") + t("implicit_jacobian") + t("PCSetUp")) / nn / mm
        m_k = (t("KSPSolve") - t("PCSetUp")) / its / mm
        r_k = red("KSPSolve") / its
        e_k = msg("KSPSolve") / its
        r_nk = max(red("SNESSolve") - red("KSPSolve"), 0.0) / nn + R_STEP * big["steps"] / nn
        e_nk = max(msg("SNESSolve") - msg("KSPSolve"), 0.0) / nn
        a, b = _fit_power([r["particles"] for r in rows], [r["ksp_per_newton"] for r in rows])
        mem_pp = big["rss_mib"]["steps"] * 2**20 * big["ranks"] / big["particles"]
        # out-of-sample check: the largest row predicted from the smaller ones (MatMult counts
        # of the next smaller row, k from the power law without the largest row, the per-row
        # MatMult time of the largest explicit run)
        pred = None
        if len(rows) >= 3:
            sm = rows[-2]
            ev2, nn2, mm2 = sm["events"], max(sm["nonlinear_iterations"], 1), sm["matmult_wall"]
            t2 = {e: ev2.get(e, {}).get("time", 0.0) for e in (
                "implicit_residual", "implicit_jacobian", "PCSetUp", "KSPSolve")}
            m_nk2 = (t2["implicit_residual"] + t2["implicit_jacobian"] + t2["PCSetUp"]) / nn2 / mm2
            m_k2 = (t2["KSPSolve"] - t2["PCSetUp"]) / max(sm["linear_iterations"], 1) / mm2
            a2, b2 = _fit_power([r["particles"] for r in rows[:-1]],
                                [r["ksp_per_newton"] for r in rows[:-1]])
            k2 = a2 * big["particles"] ** b2
            t_pred = t_row * big["particles"] / big["ranks"] * (m_nk2 + k2 * m_k2)
            t_meas = (t("implicit_residual") + t("implicit_jacobian") + t("KSPSolve")) / nn
            pred = (big["particles"], sm["particles"], k2, big["ksp_per_newton"], t_pred,
                    t_meas)
        models[name] = dict(m_nk=m_nk, m_k=m_k, r_k=r_k, e_k=e_k, r_nk=r_nk, e_nk=e_nk, a=a,
                            b=b, k=a * N_DAM ** b, n_big=big["particles"], mem_pp=mem_pp,
                            k_meas=[(r["particles"], r["ksp_per_newton"]) for r in rows],
                            pred=pred)
    if not models:
        return L + ["Not computed: no preconditioner has Newton rows at two sizes.", ""]
    name = default_pc if default_pc in models else min(models, key=lambda k: models[k]["k"])
    M = models[name]

    def newton_time(P):
        n = N_DAM / P
        g = 4 * depth * math.sqrt(n)
        compute = f_bw * t_row * n * (M["m_nk"] + M["k"] * M["m_k"])
        halo = (M["k"] * M["e_k"] + M["e_nk"]) * (8 * alpha + 8 * g / beta)
        reds = (M["k"] * M["r_k"] + M["r_nk"]) * ALPHA_RED * math.log2(P)
        return compute, halo, reds

    dam = [r for r in res.get("dam", []) + res.get("big_dam", [])
           if "error" not in r and r.get("nonlinear_iterations")
           and r.get("status", "completed") == "completed"]  # runs that reached steady state
    L += ["Built by `bench/cost_model.py` from the measurements above; the cluster figures "
          "it needs and cannot measure here are assumptions, listed first. It is a model, not a "
          "measurement: it has been checked only where this machine can check it (1 → 2 "
          "ranks, and the largest solver size predicted from the smaller ones, below).", "", "**Assumptions** (cluster, not measured):", "",
          f"- inter-node latency α = {ALPHA_NET * 1e6:.1f} µs, bandwidth β = "
          f"{BETA_NET / 1e9:.0f} GB/s per rank pair; allreduce = {ALPHA_RED * 1e6:.1f} µs × "
          "log₂ P (recursive doubling, no OS noise);",
          f"- a node streams {NODE_BW / 1e9:.0f} GB/s over {NODE_CORES} cores "
          f"({bw_node / 1e9:.2f} GB/s per core); SpMV is bandwidth-bound, so a row costs "
          f"f_bw = (bandwidth per core here / there) = {f_bw:.2f} × the time measured here;",
          "- RCB gives square sub-domains with 8 neighbours; the ghost depth is the measured one;",
          "- KSP iterations per Newton iteration follow the power law fitted to the measured "
          "weak-scaling rows, with the number of ranks not changing the AMG hierarchy's "
          "quality (true for hypre and GAMG only approximately: coarse levels are re-"
          "partitioned);",
          f"- the solver's own reductions: {R_STEP} per time step; {OUTPUTS} outputs of "
          f"{BYTES_OUT} B per particle at {FS_BW / 1e9:.0f} GB/s aggregate;",
          "- the Newton iterations to steady state follow the power law fitted to the zoned "
          "dam runs below (cases/zoned_dam.py at three or more resolutions), extrapolated to "
          "10⁸ particles.", "",
          "**Measured inputs** (this machine):", "",
          f"- one MatMult of W: {t_mv * 1e3:.2f} ms on {N0:,} particles over 2 ranks = "
          f"{t_row * 1e9:.1f} ns per particle per core, {n_w:.1f} nonzeros per row → "
          f"{bw_here / 1e9:.2f} GB/s per core streamed;",
          f"- ghost depth {depth:.2f} particles ({ghosts:,.0f} ghosts across one cut of "
          f"{math.sqrt(N0):,.0f} particles);",
          f"- MPI (shared memory, 2 ranks): latency {comm['latency'] * 1e6:.2f} µs, bandwidth "
          f"{comm['bandwidth'] / 1e9:.2f} GB/s, allreduce of one double "
          f"{comm['allreduce'] * 1e6:.2f} µs;"]
    for nm, m in models.items():
        ks = ", ".join(f"{k:.1f} at {n:,.0f}" for n, k in m["k_meas"])
        L.append(f"- {nm}: KSP/Newton {ks} → k(N) = {m['a']:.2f} N^{m['b']:.3f}, "
                 f"{m['k']:.1f} at 10⁸; per Newton iteration outside KSP {m['m_nk']:.1f} "
                 f"MatMults, per KSP iteration {m['m_k']:.1f} MatMults, {m['e_k']:.1f} halo "
                 f"exchanges and {m['r_k']:.1f} reductions (at {m['n_big']:,} particles); peak "
                 f"memory {m['mem_pp']:,.0f} B per particle.")
    if dam:
        for r in dam:
            L.append(f"- zoned dam (cases/zoned_dam.py, Newton, to {r['t_end']:g} days), dx "
                     f"{r['dx']:g} m, {r['n_particles']:,} particles: {r['steps']} steps, "
                     f"{r['nonlinear_iterations']} Newton iterations, "
                     f"{r['linear_iterations']} KSP iterations.")
    L.append("")
    if check:
        L += ["**Check, 1 → 2 ranks** (explicit rate; prediction = 1-rank time / 2 + halo "
              "exchanges at the measured shared-memory latency and bandwidth):", "",
              "| N | 1 rank [ms] | predicted 2 ranks [ms] | measured 2 ranks [ms] | "
              "measured / predicted |", "|---:|---:|---:|---:|---:|"]
        for n, t1, p, t2 in check:
            L.append(f"| {n:,} | {t1 * 1e3:.1f} | {p * 1e3:.1f} | {t2 * 1e3:.1f} | "
                     f"{t2 / p:.2f} |")
        L.append("")
    preds = [(nm, m["pred"]) for nm, m in models.items() if m["pred"]]
    if preds:
        L += ["**Check, weak scaling on 2 ranks** (one Newton iteration of the ponded box at "
              "the largest size, predicted from the smaller sizes only: their MatMult counts "
              "and KSP-iteration law, and the explicit runs' MatMult time per row):", "",
              "| preconditioner | N | from N | KSP/Newton predicted | measured | Newton "
              "iteration predicted [s] | measured [s] | measured / predicted |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for nm, (n, n2, k2, k, tp, tm) in preds:
            L.append(f"| {nm} | {n:,} | {n2:,} | {k2:.1f} | {k:.1f} | {tp:.2f} | {tm:.2f} | "
                     f"{tm / tp:.2f} |")
        L.append("")
    # steady-state run: steps and Newton iterations from the finest dam run
    if len(dam) >= 2:
        na, nb = _fit_power([r["n_particles"] for r in dam],
                            [r["nonlinear_iterations"] for r in dam])
        newton_its = na * N_DAM ** nb
        src = (f"the zoned dam, fitted as {na:.1f} N^{nb:.3f} on {len(dam)} resolutions "
               f"({min(r['n_particles'] for r in dam):,}–{max(r['n_particles'] for r in dam):,}"
               " particles)")
    else:
        newton_its = None
        src = None
    L += [f"**Prediction** ({name}, N = 10⁸, 2D):", "",
          "| ranks | particles/rank | memory/rank | one Newton iteration: compute | halo | "
          "reductions | total | set-up | run to steady state |",
          "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    setup_pp = ref["setup_wall"] * 2 / N0  # s per particle per core (lattice, operators)
    for P in RANKS:
        n = N_DAM / P
        c, h, rr = newton_time(P)
        tot = c + h + rr
        setup = f_bw * setup_pp * n
        out = OUTPUTS * N_DAM * BYTES_OUT / FS_BW
        run = (f"{_fmt_t(newton_its * tot + setup + out)}" if newton_its else "–")
        L.append(f"| {P} | {n:,.0f} | {M['mem_pp'] * n / 2**30:.2f} GiB | {c * 1e3:.0f} ms | "
                 f"{h * 1e3:.1f} ms | {rr * 1e3:.1f} ms | {tot:.2f} s | {_fmt_t(setup)} | "
                 f"{run} |")
    L.append("")
    c64 = sum(newton_time(64))
    c1024 = sum(newton_time(1024))
    L += [f"Parallel efficiency 64 → 1024 ranks for a Newton iteration: "
          f"{c64 / c1024 / 16:.2f} (communication is {100 * sum(newton_time(1024)[1:]) / c1024:.1f}"
          " % of the iteration at 1024 ranks). "
          + (f"The run to steady state assumes {newton_its:,.0f} Newton iterations ({src}); "
             "" if newton_its else "")
          + f"the set-up is a lattice scene (a Lloyd-relaxed set adds its generation time, "
          "measured above in particles per second per core). What limits the model: the "
          "KSP-iteration power law is fitted on ≤ 4·10⁶ particles and extrapolated 25×; the "
          "AMG coarse levels (a few thousand unknowns on few ranks) are latency-bound and are "
          "counted only through the messages PETSc logged at 2 ranks."
          + (f" The KSP law is the ponded box's; on the zoned dam the same preconditioner "
             f"needed up to {max(r['linear_iterations'] / r['nonlinear_iterations'] for r in dam):.0f}"
             " GMRES iterations per Newton iteration (table above), so the KSP part of a dam's "
             "Newton iteration can be several times the one modelled here." if dam else ""),
          ""]
    ex = res.get("muskat_explicit_steps")
    if ex:
        steps = ex["steps"] * N_DAM / ex["n_particles"]
        L += [f"Explicit leap-frog for comparison: its step of eq. (66) scales with dx², so the "
              f"{ex['steps']:,} steps the Muskat dam needed at {ex['n_particles']:,} particles "
              f"(docs/muskat-steady.md) become {steps:.2g} steps at 10⁸ — out of reach at any "
              "rank count; the implicit solver is the only route for dams at this size.", ""]
    return L
