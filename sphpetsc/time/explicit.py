"""Explicit time stepping: the paper's leap-frog (eqs. 62-66) as a PETSc TS."""

from __future__ import annotations

import logging
import time

import numpy as np
from petsc4py import PETSc

from ..io.recorder import RunRecorder
from ..problem.problem import SeepageProblem, _describe
from ..scene.scene import Scene

__all__ = ["ExplicitSolver"]

log = logging.getLogger(__name__)

_EV_RATE = PETSc.Log.Event("seepage_rate")


class ExplicitSolver:
    """Explicit time stepping of eq. (57) (eq. 72 on free-surface particles) as a PETSc TS.

    The default TS type is the paper's eqs. (62)-(65), a python TS: for this first-order
    system the staggered update :math:`h_{n+1/2} = h_{n-1/2} + \\Delta t\\,(dh/dt)_n` with the
    rate from the latest state is a forward step whose stability limit is eq. (66),

    .. math:: \\Delta t \\le C_{CFL} \\min_i \\tilde C_i \\hbar_i^2 / k_i ,

    recomputed every step as C̃ and k change (k_i the largest eigenvalue of the current
    permeability; the paper writes k_sat, the bound for the saturated state). ``-ts_type
    euler|rk|ssp`` select PETSc's own explicit integrators with the same right-hand side; dt is
    still capped by eq. (66) and the switching boundaries are applied after each step (the
    balance books boundary exchange at the step's start rate, exact for the leap-frog only).

    Options: ``-seepage_cfl`` (0.1), ``-seepage_progress`` (seconds between progress lines),
    plus those of :class:`SeepageProblem`.
    """

    def __init__(self, scene: Scene | SeepageProblem, *, comm=None, cfl: float = 0.1, **kw):
        self.pb = scene if isinstance(scene, SeepageProblem) else SeepageProblem(
            scene, comm=comm, **kw)
        opts = PETSc.Options("seepage_")
        self.cfl = opts.getReal("cfl", cfl)
        self.progress_every = opts.getReal("progress", 5.0)
        self.scene, self.p, self.comm = self.pb.scene, self.pb.p, self.pb.comm
        self.effects = self.pb.effects
        self.ops = self.pb.ops
        self.scheme = self.pb.scheme

    def describe(self):
        """Print the solver's own options (``-help``) on rank 0."""
        _describe(self.comm, "explicit solver", {
            "-seepage_integrator": "explicit", "-seepage_cfl": self.cfl,
            "-seepage_progress": self.progress_every, **self.pb.option_values()})

    def rate(self, t: float, hvec: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """dh/dt = (∇·(k∇H) + sources) / C̃; zero on fixed and mirror particles."""
        with _EV_RATE:
            pb = self.pb
            h = hvec.getArray(readonly=True)
            st = pb.state(h)
            div = pb.divergence(st, out)
            d = div.getArray()
            self._last_div = d.copy()
            self._last_state = st
            r = (d + pb.sources(t)) / st.C
            r[pb.fixed] = 0.0
            d[:] = r
        return out

    def run(self, outdir=None, *, t_end: float | None = None) -> dict:
        pb, sc, comm = self.pb, self.scene, self.comm
        times = np.asarray(sc.output_times, float)
        t_end = times[-1] if t_end is None else t_end
        hvec = self.p.global_vector(sc.initial(self.p.x))
        h = hvec.getArray()
        h[pb.mirror] = 0.0
        pb.fixed_values(0.0, h)
        rec = RunRecorder(pb, outdir, h)
        pb.apply_limits(0.0, h, rec.balance)
        rec.storage0 = pb.storage(h)
        ts = PETSc.TS().create(comm=comm)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setRHSFunction(lambda ts_, t, u, f: self.rate(t, u, f), self.p.global_vector())
        ts.setType("python")
        ts.setPythonContext(_LeapFrog(self))
        ts.setTime(0.0)
        ts.setMaxTime(t_end)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(pb.stable_dt(h, self.cfl))
        ts.setSolution(hvec)
        ts.setFromOptions()
        self.ts = ts
        state = {"steps": 0, "next_out": 0, "t_wall0": time.perf_counter(), "last": 0.0,
                 "t_prev": 0.0}
        self._step_exchange = None

        def monitor(ts_, step, t, u):
            hh = u.getArray()
            if step > 0:
                dt = t - state["t_prev"]
                if self._step_exchange is None:  # a PETSc TS type: book at the end rate
                    self.rate(t, u, self._tmp)
                    self._step_exchange = (pb.boundary_inflow_rate(t),
                                           pb.fixed_exchange_rate(self._last_state))
                fin, bin_ = self._step_exchange
                rec.balance["flux_in"] += fin * dt
                rec.balance["boundary_in"] += bin_ * dt
                self._step_exchange = None
                pb.fixed_values(t, hh)
                pb.apply_limits(t, hh, rec.balance)
            state["t_prev"] = t
            pb.check_finite(hh, step, t)
            state["steps"] = step
            while state["next_out"] < len(times) and t >= times[state["next_out"]] * (1 - 1e-12):
                rec.output(float(times[state["next_out"]]), hh)
                state["next_out"] += 1
            dt = pb.stable_dt(hh, self.cfl)
            if state["next_out"] < len(times):
                dt = min(dt, times[state["next_out"]] - t)
            ts_.setTimeStep(max(dt, 1e-300))
            wall = time.perf_counter() - state["t_wall0"]
            if comm.rank == 0 and wall - state["last"] >= self.progress_every:
                state["last"] = wall
                print(f"[sphpetsc] t = {t:.6g} {sc.time_unit}  dt = {dt:.3g}  steps = {step}  "
                      f"wall = {wall:.1f} s", flush=True)

        self._tmp = self.p.global_vector()
        ts.setMonitor(monitor)
        t0 = time.perf_counter()
        ts.solve(hvec)
        wall = time.perf_counter() - t0
        summary = {
            "case": sc.name, "time_unit": sc.time_unit, "integrator": ts.getType(),
            "scheme": pb.scheme, "kernel": pb.kernel, "averaging": pb.averaging,
            "surface_weights": pb.surface_weights, "cfl": self.cfl, "wall_time": wall,
            "steps": state["steps"], "rejected_steps": 0, "active_effects": pb.effects,
            "retention_evaluations": pb.retention.evaluations if pb.retention else 0,
            "partition": self.p.summary(),
        }
        rec.close(summary)
        self.h_final = hvec.getArray(readonly=True).copy()
        self.summary = summary
        return summary

    def book_step(self, t: float):
        """Boundary exchange rates of the step starting at t (leap-frog: from its rate)."""
        self._step_exchange = (self.pb.boundary_inflow_rate(t),
                               self.pb.fixed_exchange_rate(self._last_state))


class _LeapFrog:
    """The paper's explicit update, eq. (62), as a python TS: h += dt * dh/dt."""

    def __init__(self, solver: ExplicitSolver):
        self.solver = solver
        self.f = None

    def step(self, ts):
        t, dt = ts.getTime(), ts.getTimeStep()
        u = ts.getSolution()
        if self.f is None:
            self.f = u.duplicate()
        self.solver.rate(t, u, self.f)
        self.solver.book_step(t)
        u.axpy(dt, self.f)
        ts.setTime(t + dt)
