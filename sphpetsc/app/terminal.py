"""What a long run shows on the terminal: progress with ETA, warnings, the end-of-run summary.

Everything prints on rank 0 only; nothing here communicates, so callers pass values that are
already the same on every rank.
"""

from __future__ import annotations

import math
import sys
import time

__all__ = ["Progress", "format_duration", "print_summary", "EXPLICIT_STEPS_WARNING"]

#: projected explicit steps above which a run suggests the implicit integrator. Measured
#: (docs/muskat-steady.md): the Muskat dam took 392,700 explicit steps in 441 s against 338
#: Newton steps in 23 s; one implicit step costs a few hundred explicit ones there.
EXPLICIT_STEPS_WARNING = 50_000


def format_duration(seconds: float) -> str:
    """'42 s', '3 min 05 s', '2 h 07 min'."""
    if seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{seconds:.1f} s" if seconds < 10 else f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


class Progress:
    """Progress lines every ``every`` wall seconds: percent of simulated time and an ETA.

    The ETA extrapolates the simulated-time rate of the last interval (steps slow down as
    soils saturate, so the whole-run average would be optimistic), blended with the average.
    """

    def __init__(self, comm, *, t_start: float, t_end: float, time_unit: str, every: float):
        self.rank = comm.rank
        self.t_start, self.t_end, self.unit = t_start, t_end, time_unit
        self.every = every
        self.wall0 = time.perf_counter()
        self.last_wall, self.last_t = 0.0, t_start
        self.lines = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.wall0

    def eta(self, t: float, wall: float) -> float:
        done = t - self.t_start
        if done <= 0:
            return float("inf")
        avg = wall / done
        dt_wall, dt_sim = wall - self.last_wall, t - self.last_t
        recent = dt_wall / dt_sim if dt_sim > 0 else avg
        return max(avg, recent) * (self.t_end - t)

    def update(self, t: float, dt: float, steps: int, extra: str = "", *,
               force: bool = False) -> bool:
        """Print a line if ``every`` seconds passed (rank 0); True if it printed."""
        wall = self.elapsed()
        if not force and wall - self.last_wall < self.every:
            return False
        if self.rank == 0 and not math.isfinite(self.t_end):  # a march to steady state
            print(f"[sphpetsc] t = {t:.6g} {self.unit}  dt = {dt:.3g}  steps {steps:,}"
                  f"{('  ' + extra) if extra else ''}  wall {format_duration(wall)}", flush=True)
        elif self.rank == 0:
            pct = 100.0 * (t - 0.0) / self.t_end if self.t_end > 0 else 100.0
            eta = self.eta(t, wall)
            print(f"[sphpetsc] {pct:5.1f} %  t = {t:.6g} / {self.t_end:g} {self.unit}  "
                  f"dt = {dt:.3g}  steps {steps:,}{('  ' + extra) if extra else ''}  "
                  f"wall {format_duration(wall)}  ETA {format_duration(eta)}", flush=True)
        self.last_wall, self.last_t = wall, t
        self.lines += 1
        return True


def warn(comm, message: str) -> None:
    """A warning line on stderr (rank 0)."""
    if comm.rank == 0:
        print(f"WARNING sphpetsc: {message}", file=sys.stderr, flush=True)


def print_summary(comm, summary: dict) -> None:
    """The end-of-run summary (rank 0): status, steps, rejections, balance, time, output."""
    if comm.rank != 0:
        return
    s = summary
    unit = s.get("time_unit", "")
    lines = [f"sphpetsc: run {s.get('status', 'completed')}: {s.get('case', '')}, "
             f"{s.get('integrator', '')}"
             + (f" ({s['method']})" if "method" in s else "")
             + f", {s.get('partition', {}).get('particles', '?'):,} particles on "
             f"{s.get('partition', {}).get('ranks', '?')} rank(s)"]
    lines.append(f"  simulated    0 -> {s.get('t_final', float('nan')):.6g} {unit}, "
                 f"{s.get('steps', 0):,} steps, {s.get('rejected_steps', 0)} rejected"
                 + (f", {s['nonlinear_iterations']:,} SNES / {s['linear_iterations']:,} KSP "
                    f"iterations" if "nonlinear_iterations" in s else ""))
    uns = s.get("unsettled_steps") or {}
    if uns:
        lines.append(f"  active set   {sum(uns.values()):,} step(s) kept a set that had not "
                     f"settled (" + ", ".join(f"{k}: {v:,}" for k, v in sorted(uns.items()))
                     + "); the balance books what was solved")
    err = s.get("water_balance_error")
    if err is not None:
        ok = "ok" if s.get("water_balance_ok", True) else "ABOVE TOLERANCE"
        extra = ""
        if s.get("water_balance_error_discrete") is not None:
            extra = f" (discrete system: {s['water_balance_error_discrete']:.2e})"
        recs = s.get("water_balance") or []
        t_rec, t_fin = (recs[-1].get("time") if recs else None), s.get("t_final")
        upto = (f" (to the last output, t = {t_rec:.4g} {s.get('time_unit', '')})"
                if t_rec is not None and t_fin is not None and t_rec < t_fin else "")
        lines.append(f"  water balance {err:.2e} relative{extra}, tolerance "
                     f"{s.get('water_balance_tol', float('nan')):g}: {ok}{upto}")
    te = s.get("time_error")
    if te and te.get("steps_without_estimate") is not None:
        worst = te.get("largest_local_error_rel", 0.0)
        if te.get("controlled") and te.get("accuracy") is not None:
            lines.append(f"  time error   -seepage_accuracy {te['accuracy']:g}: local error per "
                         f"step <= {te['rtol']:.3g} of the head range (the integrator's measured "
                         f"law, docs/time-accuracy.md); largest {worst:.1e}")
        elif te.get("controlled"):
            lines.append(f"  time error   controlled: local error per step <= -seepage_rtol "
                         f"{te['rtol']:g} of the head range (+ -seepage_atol {te['atol']:g} m); "
                         f"largest {worst:.1e}")
        else:
            lines.append(f"  time error   not controlled: local error per step estimated up to "
                         f"{worst:.1e} of the head range"
                         + (" (LARGE: -seepage_rtol 1e-2 bounds it; docs/time-accuracy.md)"
                            if worst > 1e-2 else " (-seepage_rtol controls it)"))
    rate = s.get("storage_rate_rel")
    st = s.get("steady")
    if st:
        verdict = "reached" if st.get("reached") else "NOT REACHED"
        res = st.get("residual")
        lines.append(f"  steady state {verdict} at pseudo-time {st['pseudo_time']:.4g} {unit}: "
                     f"steady residual {float('nan') if res is None else res:.1e} of the "
                     f"through-flow (target {st['tol']:g}; -seepage_steady)")
    elif rate is not None:
        verdict = "steady" if rate < 1e-4 else "still changing"
        lines.append(f"  steady state storage change {rate:.1e} of the through-flow over the "
                     f"last output interval: {verdict}")
    for face, st in (s.get("surface") or {}).items():
        ev = [e for e in s.get("surface_events", []) if e[1] == face]
        since = f" since t = {ev[-1][0]:.4g} {s.get('time_unit', '')}" if ev else ""
        lines.append(f"  surface      {face}: {st['state']}{since} ({len(ev)} switch(es))")
    mem = s.get("peak_memory_mib")
    if mem:
        n = s.get("n_particles") or s.get("partition", {}).get("particles") or 0
        per = f", {mem['total'] * 2**20 / n:,.0f} B per particle" if n >= 100_000 else ""
        lines.append(f"  peak memory  {mem['max_rank']:,.0f} MiB on the largest rank, "
                     f"{mem['total']:,.0f} MiB in all{per}")
    lines.append(f"  wall time    {format_duration(s.get('wall_time', 0.0))}"
                 + (f" (of which output {format_duration(s['output_wall_time'])})"
                    if "output_wall_time" in s else ""))
    if s.get("output_directory"):
        lines.append(f"  output       {s['output_directory']}  (open run.xdmf in ParaView; "
                     f"summary.json, probes.csv)")
    else:
        lines.append("  output       none (give -o DIR to write the fields)")
    for w in s.get("warnings", []):
        lines.append(f"  warning      {w}")
    if s.get("unused_options"):
        lines.append(f"  unused PETSc options: {', '.join(s['unused_options'])}")
    if s.get("error"):
        lines.append(f"  error        {s['error']}")
    print("\n".join(lines), flush=True)
