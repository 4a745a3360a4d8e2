"""Transient seepage: the Scene (what exists) and the explicit solver (how it advances).

The pressure-head equation (29)/(53) of Lian et al. (2021),

.. math::
    \\frac{dh}{dt} = \\frac{1}{\\tilde C(h)} \\nabla\\cdot[\\mathbf{k}(h)\\nabla(h + z)],
    \\qquad \\tilde C = C_l + n \\frac{dS_r}{dh},

is discretised on one particle set with eq. (57) (eq. 72 on free-surface particles, eq. 68)
through the constant operator Mats of :mod:`sphpetsc.assembly`, and advanced by the explicit
step of eqs. (62)-(65) with the CFL-adaptive dt of eq. (66) as a PETSc TS.

Effects are small objects; the solver builds only those a scene calls for and records them in
the summary: ``storage`` (C_l), ``retention`` (unsaturated soil curves; absent for a fully
saturated scene), ``gravity``, ``isotropic_flux`` or ``anisotropic_flux`` (off-diagonal
operators only where some k_xy ≠ 0), ``free_surface`` (eq. 72 on D_surf < 0.95 particles) and
one entry per boundary condition.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from . import operators as ops
from .assembly import SPHOperators
from .errors import InputError, SolverError
from .materials import Material
from .particles import DistributedParticles

__all__ = [
    "Scene", "PrescribedHead", "Flux", "SeepageFace", "Spring", "ExplicitSolver",
    "BOUNDARY_CONDITIONS",
]

log = logging.getLogger(__name__)

_EV_RATE = PETSc.Log.Event("seepage_rate")
_EV_OUTPUT = PETSc.Log.Event("seepage_output")

BOUNDARY_CONDITIONS: dict[str, type] = {}


def _register(cls):
    BOUNDARY_CONDITIONS[cls.kind] = cls
    return cls


def _as_function(value) -> Callable[[float], float]:
    return value if callable(value) else (lambda t, v=float(value): v)


# ----------------------------------------------------------------------------------------------
# boundary conditions (Section 4)
# ----------------------------------------------------------------------------------------------
@_register
@dataclass
class PrescribedHead:
    """(a) Prescribed head on the selected real particles (eq. 67).

    Give either the total head ``H`` (a number or a function of time) or the pressure head
    ``pressure_head``. The particles keep that value; their rate is zero. The water that flows
    in or out through them is booked in the water balance.
    """

    H: float | Callable | None = None
    pressure_head: float | Callable | None = None
    kind = "prescribed_head"

    def __post_init__(self):
        if (self.H is None) == (self.pressure_head is None):
            raise InputError("PrescribedHead needs exactly one of H= or pressure_head=")

    def value(self, t: float, z: np.ndarray) -> np.ndarray:
        if self.H is not None:
            return _as_function(self.H)(t) - z
        return np.full(len(z), _as_function(self.pressure_head)(t))


@_register
@dataclass
class Flux:
    """(b) Prescribed normal flux q(t) into the soil (eq. 69): rainfall > 0, evaporation < 0.

    Applied to the selected surface particles as a source q A_i / (V_i C̃_i) with A_i the
    boundary measure of particle i (1 in 1D, V_i^{(d-1)/d} otherwise). With ``ponding=True``
    (default) a particle whose pressure head would exceed ``h_max`` (0) is held at h_max — the
    switch to a prescribed head when the infiltration capacity is exceeded — and released as
    soon as the soil takes the water again; the excess is booked as runoff. For evaporation
    the same switch holds h ≥ ``h_min`` when given.
    """

    q: float | Callable
    ponding: bool = True
    h_max: float = 0.0
    h_min: float | None = None
    kind = "flux"


@_register
@dataclass
class SeepageFace:
    """(c) Seepage face / open boundary: h ≤ 0 after every step (the "ponding" limit, eq. 71).

    Water removed by the limit leaves the domain and is booked as seepage outflow.
    """

    h_max: float = 0.0
    kind = "seepage_face"


@_register
@dataclass
class Spring:
    """(e) Spring boundary: total head H ≤ ``H_max`` on the selected particles."""

    H_max: float
    kind = "spring"


# ----------------------------------------------------------------------------------------------
# the scene
# ----------------------------------------------------------------------------------------------
@dataclass
class Scene:
    """What exists: particles, materials, initial state, boundary conditions, probes, outputs.

    Parameters
    ----------
    points, volumes, h : the particle set (N, d), (N,), scalar or (N,).
    region : (N,) int region id per particle (default 0).
    region_names : mapping id -> name.
    boundaries : mapping boundary name -> (N,) bool mask of the particles on it.
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray | float
    region: np.ndarray | None = None
    region_names: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)
    materials: dict = field(default_factory=dict)
    conditions: list = field(default_factory=list)
    initial: Callable | None = None
    output_times: np.ndarray | None = None
    probes: dict = field(default_factory=dict)
    gravity: bool = True
    name: str = "scene"

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float)
        if self.points.ndim == 1:
            self.points = self.points[:, None]
        n = len(self.points)
        self.volumes = np.broadcast_to(np.asarray(self.volumes, float), (n,)).copy()
        self.h = np.broadcast_to(np.asarray(self.h, float), (n,)).copy()
        self.region = np.zeros(n, np.int32) if self.region is None else np.asarray(
            self.region, np.int32)
        ops.validate_particles(self.points, self.volumes, self.h)

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    @property
    def z(self) -> np.ndarray:
        """Elevation: the last coordinate."""
        return self.points[:, -1]

    def set_material(self, region: int, material: Material):
        self.materials[int(region)] = material

    def add_condition(self, boundary: str, condition):
        self.conditions.append((boundary, condition))

    def validate(self):
        """Check everything before any stepping starts; raise :class:`InputError`."""
        n = len(self.points)
        for rid in np.unique(self.region):
            if int(rid) not in self.materials:
                raise InputError(f"region {int(rid)} "
                                 f"({self.region_names.get(int(rid), 'unnamed')}) has no material")
        units = {m.time_unit for m in self.materials.values()}
        if len(units) != 1:
            raise InputError(f"materials use different permeability units: {sorted(units)}")
        for m in self.materials.values():
            if m.dim != self.dim:
                raise InputError(f"material {m.name!r} is {m.dim}D but the scene is {self.dim}D")
        for name, mask in self.boundaries.items():
            mask = np.asarray(mask, bool)
            if mask.shape != (n,):
                raise InputError(f"boundary {name!r}: mask must have shape ({n},)")
            if not mask.any():
                raise InputError(f"boundary {name!r} selects no particles")
        for bname, cond in self.conditions:
            if bname not in self.boundaries:
                raise InputError(f"condition {cond.kind!r} on unknown boundary {bname!r}; "
                                 f"boundaries: {', '.join(sorted(self.boundaries)) or 'none'}")
            if type(cond).kind not in BOUNDARY_CONDITIONS:
                raise InputError(f"unknown boundary condition {cond!r}; valid: "
                                 f"{', '.join(BOUNDARY_CONDITIONS)}")
        if self.initial is None:
            raise InputError("the scene has no initial condition (initial=...)")
        if self.output_times is None or len(self.output_times) == 0:
            raise InputError("the scene has no output times")
        t = np.asarray(self.output_times, float)
        if np.any(np.diff(t) <= 0) or t[0] < 0:
            raise InputError(f"output times must be non-negative and increasing, got {t}")
        for pname, pt in self.probes.items():
            pt = np.asarray(pt, float)
            if pt.shape != (self.dim,):
                raise InputError(f"probe {pname!r} must be a point of dimension {self.dim}")
            d = np.linalg.norm(self.points - pt, axis=1).min()
            if d > 2 * self.h.max():
                raise InputError(f"probe {pname!r} at {pt.tolist()} selects no particle "
                                 f"(nearest is {d:.3g} away)")

    @property
    def time_unit(self) -> str:
        return next(iter(self.materials.values())).time_unit


# ----------------------------------------------------------------------------------------------
# the explicit solver
# ----------------------------------------------------------------------------------------------
class ExplicitSolver:
    """Explicit time stepping of eq. (57) (eq. 72 on free-surface particles).

    The default TS type ``leapfrog`` is the paper's eqs. (62)-(65): for this first-order system
    the staggered update :math:`h_{n+1/2} = h_{n-1/2} + \\Delta t\\,(dh/dt)_n` with the rate
    evaluated from the latest state is a forward step whose stability limit is eq. (66),

    .. math:: \\Delta t \\le C_{CFL} \\min_i \\tilde C_i \\hbar_i^2 / k_i ,

    recomputed every step as C̃ and k change (k_i the largest eigenvalue of the current
    permeability; the paper writes k_sat, which is the bound for the saturated state).
    ``-ts_type euler|rk|ssp`` select PETSc's own explicit integrators with the same RHS; dt is
    then capped by eq. (66) after each step.

    Options (prefix ``seepage_``): ``-seepage_cfl`` (0.1), ``-seepage_scheme``
    (lian2021|consistent|espanol-revenga), ``-seepage_kernel``, ``-seepage_progress`` (seconds
    between progress lines), ``-seepage_k_average`` (arithmetic only here).
    """

    def __init__(self, scene: Scene, *, comm=None, scheme: str = "lian2021",
                 kernel: str = "cubic", cfl: float = 0.1, surface_weights: str = "plain"):
        scene.validate()
        self.scene = scene
        self.comm = (comm or PETSc.COMM_WORLD).tompi4py() if not isinstance(
            comm, MPI.Comm) else comm
        opts = PETSc.Options("seepage_")
        self.cfl = opts.getReal("cfl", cfl)
        self.scheme = opts.getString("scheme", scheme)
        self.kernel = opts.getString("kernel", kernel)
        self.progress_every = opts.getReal("progress", 5.0)
        self.surface_weights = opts.getString("surface_weights", surface_weights)
        self.surface_threshold = opts.getReal("surface_threshold", 0.95)
        self._build()

    # ---- set-up -----------------------------------------------------------------------------
    def _build(self):
        sc, comm = self.scene, self.comm
        n = len(sc.points)
        a, b = comm.rank * n // comm.size, (comm.rank + 1) * n // comm.size
        names = list(sc.boundaries)
        tag = np.zeros(n, np.int32)
        for bit, name in enumerate(names):
            tag |= np.asarray(sc.boundaries[name], bool).astype(np.int32) << bit
        self.p = DistributedParticles(
            comm, sc.points[a:b], sc.volumes[a:b], sc.h[a:b], region=sc.region[a:b],
            tag=tag[a:b], gid=np.arange(a, b))
        p = self.p
        mats = sc.materials
        self.needs_off = any(m.needs_off_diagonal for m in mats.values())
        self.aniso = any(m.is_anisotropic for m in mats.values())
        self.ops = SPHOperators(p, scheme=self.scheme, kernel=self.kernel,
                                anisotropic=self.needs_off,
                                surface_weights=self.surface_weights,
                                surface_threshold=self.surface_threshold)
        self.z = p.x[:, -1].copy() if sc.gravity else np.zeros(p.n_local)
        # per-particle material data
        self.mat_of = {rid: np.flatnonzero(p.region == rid) for rid in mats}
        d = p.dim
        self.ksat = np.zeros((p.n_local, d, d))
        self.porosity = np.zeros(p.n_local)
        self.Cl = np.zeros(p.n_local)
        for rid, idx in self.mat_of.items():
            m = mats[rid]
            self.ksat[idx] = m.k_sat
            self.porosity[idx] = m.porosity
            self.Cl[idx] = m.storage
        self.kmax_sat = np.linalg.eigvalsh(self.ksat)[:, -1] if p.n_local else np.zeros(0)
        # free surface, eq. (68): particles with D_surf < 0.95 get eq. (72)
        self.free_surface = self.ops.free_surface
        self.correct = p.global_vector(np.where(self.free_surface, 0.0, 1.0))
        # boundary conditions
        self.bc = []
        for bname, cond in sc.conditions:
            bit = names.index(bname)
            idx = np.flatnonzero((p.tag >> bit) & 1)
            self.bc.append((bname, cond, idx))
        self.fixed = np.zeros(p.n_local, bool)
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                self.fixed[idx] = True
        area = np.ones(p.n_local) if d == 1 else p.volume ** ((d - 1) / d)
        self.flux_area = area
        self.effects = self._effects()
        self.work = {name: p.global_vector() for name in ("H", "div", "rate")}
        self.kvec = {c: p.global_vector() for c in self.ops.components}
        self.balance = {"boundary_in": 0.0, "flux_in": 0.0, "runoff": 0.0, "seepage_out": 0.0,
                        "spring_out": 0.0}

    def _effects(self) -> list[str]:
        sc = self.scene
        eff = []
        if any(m.storage > 0 for m in sc.materials.values()):
            eff.append("storage")
        if self.has_retention:
            eff.append("retention")
        if sc.gravity:
            eff.append("gravity")
        eff.append("anisotropic_flux" if self.aniso else "isotropic_flux")
        if self.needs_off:
            eff.append("off_diagonal_flux")
        if self.comm.allreduce(int(self.free_surface.sum())):
            eff.append("free_surface")
        eff += [f"{c.kind}:{b}" for b, c in sc.conditions]
        return eff

    @property
    def has_retention(self) -> bool:
        """False for a fully saturated scene: no retention curve is ever evaluated."""
        return any(m.soil is not None for m in self.scene.materials.values())

    # ---- constitutive state -----------------------------------------------------------------
    def constitutive(self, h: np.ndarray):
        """(k_r, C̃, water per volume s(h) = n S_r + C_l h) for owned particles."""
        kr = np.ones_like(h)
        C = self.Cl.copy()
        s = self.Cl * h
        for rid, idx in self.mat_of.items():
            m = self.scene.materials[rid]
            if m.soil is None:
                continue
            st = m.soil.state(h[idx])
            kr[idx] = st.relative_permeability
            C[idx] += m.porosity * st.dsaturation_dh
            s[idx] += m.porosity * st.saturation
        return kr, C, s

    def rate(self, t: float, hvec: PETSc.Vec, out: PETSc.Vec):
        """dh/dt of eq. (57)/(72) with the flux boundary sources; zero on fixed particles."""
        with _EV_RATE:
            h = hvec.getArray(readonly=True)
            kr, C, _ = self.constitutive(h)
            for c, kv in self.kvec.items():
                kv.getArray()[:] = kr * self.ksat[:, c[0], c[1]]
            H = self.work["H"]
            H.getArray()[:] = h + self.z
            div = self.work["div"]
            self.ops.div_k_grad(self.kvec, H, div, correct=self.correct)
            src = div.getArray(readonly=True).copy()
            for _, cond, idx in self.bc:
                if isinstance(cond, Flux):
                    src[idx] += _as_function(cond.q)(t) * self.flux_area[idx] / \
                        self.p.volume[idx]
            r = out.getArray()
            r[:] = src / C
            r[self.fixed] = 0.0
            self._last_div = div.getArray(readonly=True).copy()
            self._last_C = C
        return out

    def stable_dt(self, h: np.ndarray) -> float:
        """Eq. (66) with the current C̃ and permeability (global minimum)."""
        kr, C, _ = self.constitutive(h)
        kk = kr * self.kmax_sat
        with np.errstate(divide="ignore"):
            dt = np.where(kk > 0, self.cfl * C * self.p.h**2 / np.where(kk > 0, kk, 1), np.inf)
        free = ~self.fixed
        local = float(dt[free].min()) if free.any() else np.inf
        return self.comm.allreduce(local, op=MPI.MIN)

    def apply_limits(self, t: float, h: np.ndarray, dt: float):
        """Seepage face, ponding and spring limits after a step; book the removed water."""
        z = self.p.x[:, -1]
        V = self.p.volume
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                h[idx] = cond.value(t, z[idx])
                continue
            if isinstance(cond, SeepageFace):
                lim, key, hi = np.full(len(idx), cond.h_max), "seepage_out", True
            elif isinstance(cond, Spring):
                lim, key, hi = cond.H_max - z[idx], "spring_out", True
            elif isinstance(cond, Flux) and cond.ponding:
                lim, key, hi = np.full(len(idx), cond.h_max), "runoff", True
            else:
                continue
            over = h[idx] > lim if hi else np.zeros(len(idx), bool)
            if over.any():
                j = idx[over]
                _, _, s_before = self.constitutive(h)
                removed = V[j] * s_before[j]
                h[j] = lim[over]
                _, _, s_after = self.constitutive(h)
                self.balance[key] += float((removed - V[j] * s_after[j]).sum())
            if isinstance(cond, Flux) and cond.h_min is not None:
                h[idx] = np.maximum(h[idx], cond.h_min)

    # ---- run --------------------------------------------------------------------------------
    def run(self, outdir=None, *, t_end: float | None = None) -> dict:
        from .io import ProbeWriter, RunWriter

        sc, p, comm = self.scene, self.p, self.comm
        times = np.asarray(sc.output_times, float)
        t_end = times[-1] if t_end is None else t_end
        hvec = p.global_vector(sc.initial(p.x))
        h = hvec.getArray()
        self.apply_limits(0.0, h, 0.0)
        _, _, s = self.constitutive(h)
        free = ~self.fixed
        storage0 = comm.allreduce(float((p.volume * s)[free].sum()))
        writer = probes = None
        if outdir is not None:
            writer = RunWriter(comm, outdir, gid=p.gid, points=p.x, volumes=p.volume,
                               region=p.region, time_unit=sc.time_unit,
                               region_names={int(k): v for k, v in sc.region_names.items()})
            if sc.probes:
                probes = ProbeWriter(comm, Path(outdir) / "probes.csv", list(sc.probes),
                                     np.array(list(sc.probes.values())), points=p.x, gid=p.gid)
        ts = PETSc.TS().create(comm=comm)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        rhs = p.global_vector()
        ts.setRHSFunction(lambda ts_, t, u, f: self.rate(t, u, f), rhs)
        ts.setType("python")
        ts.setPythonContext(_LeapFrog(self))
        ts.setTime(0.0)
        ts.setMaxTime(t_end)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(self.stable_dt(h))
        ts.setSolution(hvec)
        ts.setFromOptions()
        self.ts = ts
        ts_type = ts.getType()
        state = {"steps": 0, "next_out": 0, "t_wall0": time.perf_counter(), "last_print": 0.0}
        balances = []

        def output(t):
            hh = hvec.getArray(readonly=True)
            kr, C, s_now = self.constitutive(hh)
            storage = comm.allreduce(float((p.volume * s_now)[free].sum()))
            b = {k: comm.allreduce(v) for k, v in self.balance.items()}
            inflow = b["boundary_in"] + b["flux_in"] - b["runoff"] - b["seepage_out"] - \
                b["spring_out"]
            dS = storage - storage0
            scale = max(abs(dS), abs(b["flux_in"]), abs(b["boundary_in"]), 1e-300)
            rec = {"time": t, "storage_change": dS, **b, "net_inflow": inflow,
                   "balance_error_rel": abs(dS - inflow) / scale}
            balances.append(rec)
            if writer is not None:
                with _EV_OUTPUT:
                    H = hh + self.z
                    q = self._discharge(kr, H)
                    writer.write(t, {"h": hh.copy(), "H": H,
                                     "Sr": self._saturation(hh), "k": kr * self.kmax_sat,
                                     "q": q, "free_surface": self.free_surface.astype(np.int8)})
                    if probes is not None:
                        probes.write(t, hh.copy())

        def monitor(ts_, step, t, u):
            hh = u.getArray()
            if step > 0:
                self.apply_limits(t, hh, 0.0)
                dt_prev = ts_.getTimeStep()
                # boundary exchange of the step just taken (rate evaluated at its start)
                self.balance["flux_in"] += self._step_flux_in * self._step_dt
                self.balance["boundary_in"] += self._step_boundary_in * self._step_dt
            bad = ~np.isfinite(hh)
            nbad = comm.allreduce(int(bad.sum()))
            if nbad:
                i = int(p.gid[np.argmax(bad)]) if bad.any() else -1
                i = comm.allreduce(i, op=MPI.MAX)
                raise SolverError(f"non-finite pressure head at step {step}, t = {t:g} "
                                  f"{sc.time_unit}, particle {i}; last good output kept")
            state["steps"] = step
            while state["next_out"] < len(times) and t >= times[state["next_out"]] * (1 - 1e-12):
                output(float(times[state["next_out"]]))
                state["next_out"] += 1
            # next dt: eq. (66), never past an output time
            dt = self.stable_dt(hh)
            if state["next_out"] < len(times):
                dt = min(dt, times[state["next_out"]] - t)
            ts_.setTimeStep(max(dt, 1e-300))
            wall = time.perf_counter() - state["t_wall0"]
            if comm.rank == 0 and wall - state["last_print"] >= self.progress_every:
                state["last_print"] = wall
                print(f"[sphpetsc] t = {t:.6g} {sc.time_unit}  dt = {dt:.3g}  steps = {step}  "
                      f"wall = {wall:.1f} s", flush=True)

        ts.setMonitor(monitor)
        self._step_flux_in = self._step_boundary_in = self._step_dt = 0.0
        t0 = time.perf_counter()
        ts.solve(hvec)
        wall = time.perf_counter() - t0
        summary = {
            "case": sc.name, "time_unit": sc.time_unit, "integrator": ts_type,
            "scheme": self.scheme, "kernel": self.kernel, "cfl": self.cfl,
            "wall_time": wall, "steps": state["steps"], "rejected_steps": 0,
            "active_effects": self.effects, "water_balance": balances,
            "water_balance_error": balances[-1]["balance_error_rel"] if balances else None,
            "partition": p.summary(),
        }
        if writer is not None:
            writer.close(summary)
        self.h_final = hvec.getArray(readonly=True).copy()
        self.summary = summary
        return summary

    def book_step(self, t: float, dt: float):
        """Record the boundary exchange rates of the step starting at t (from the last rate)."""
        V = self.p.volume
        fin = 0.0
        for _, cond, idx in self.bc:
            if isinstance(cond, Flux):
                fin += float((_as_function(cond.q)(t) * self.flux_area[idx]).sum())
        # water that reaches fixed-head particles leaves the domain (and vice versa)
        bin_ = -float((V * self._last_div)[self.fixed].sum())
        self._step_flux_in, self._step_boundary_in, self._step_dt = fin, bin_, dt

    def _saturation(self, h):
        Sr = np.ones_like(h)
        for rid, idx in self.mat_of.items():
            m = self.scene.materials[rid]
            if m.soil is not None:
                Sr[idx] = m.soil.saturation(h[idx])
        return Sr

    def _discharge(self, kr, H):
        """Specific discharge, eq. (60) for isotropic k; q = -k_i grad~ H otherwise."""
        Hv = self.p.global_vector(H)
        g = self.p.global_vector()
        grad = []
        for m in range(self.p.dim):
            self.ops.gradient(Hv, m, g)
            grad.append(g.getArray(readonly=True).copy())
        grad = np.stack(grad, axis=1)
        k = kr[:, None, None] * self.ksat
        return -np.einsum("pab,pb->pa", k, grad)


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
        self.solver.book_step(t, dt)
        u.axpy(dt, self.f)
        ts.setTime(t + dt)
