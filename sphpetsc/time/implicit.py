"""Implicit (backward Euler) seepage solvers: Picard, modified Picard, Newton — by options.

One SNES solves each backward-Euler step of the discretised problem
(:class:`sphpetsc.problem.SeepageProblem`) for the new pressure head. Two residual forms and
two Jacobians give the classical schemes:

=================  =======================================================================
``-seepage_form``  residual at free particles
=================  =======================================================================
``h``              :math:`F_i = \\tilde C_i(h)\\,(h_i - h_i^n)/\\Delta t - [\\nabla\\cdot(k\\nabla H)]_i
                   - s_i` (the pressure-head form, eq. 29)
``mixed``          :math:`F_i = (\\theta_i(h) - \\theta_i(h^n))/\\Delta t - [\\nabla\\cdot(k\\nabla H)]_i
                   - s_i` with :math:`\\theta = nS_r + C_l h` (mass-conservative, Celia et al. 1990)
=================  =======================================================================

``-seepage_jacobian picard`` uses the lagged matrix :math:`P = \\operatorname{diag}(\\tilde C/\\Delta t)
- A(k)`, with :math:`A(k)` the Picard matrix of eq. (57) built from the constant operator
Mats by diagonal scalings (DESIGN.md); ``newton`` adds :math:`-\\partial(A(k)H)/\\partial k \\cdot
dk/dh`. A Newton-type SNES with the Picard matrix *is* the Picard iteration (h form) or the
modified Picard iteration of Celia, Bouloutas & Zarba (1990) (mixed form):
:math:`P\\,\\delta = -F(h^k)`. Names: ``-seepage_method picard|modified-picard|newton`` set the
pair (h, picard) | (mixed, picard) | (mixed, newton); SNES/KSP/PC options work as usual
(``-snes_type``, ``-snes_linesearch_type``, ``-ksp_type``, ``-pc_type gamg|hypre|lu``).

Switching boundaries (seepage face, ponding, spring) use an active set within the step: a
particle whose head exceeds its limit becomes a prescribed-head particle at the limit; an
active particle is released when water would flow *into* the domain through it (its
residual as a free particle is positive: it would rise above the limit). The step is
re-solved until the set no longer changes (at most ``-seepage_active_set_its``, 10). If the
set has not settled by then, if it returns to a set already solved in the step (a cycle: the
solved sweep with the most held points is kept), or if a re-solve after a change makes no
progress (SNES stops on the step norm after 0 iterations: a failed line search), a
solved sweep and its set are kept, so the water balance books exactly what was solved; such
steps are counted (``unsettled_steps`` in the summary; docs/nonlinear.md).

Time discretisation: backward Euler, or the theta method with ``-seepage_theta`` (0.5:
Crank-Nicolson, second order in time; 1: backward Euler, the default). The bookings of the water
balance mix the end- and start-of-step rates with the same weights, so the balance stays
exact.

Time step: adaptive — grows by ``-seepage_dt_grow`` (1.5) when no SNES solve of the step
(one per active-set sweep) took more than ``-seepage_easy_its`` (6) iterations, is cut by
``-seepage_dt_cut`` (0.5) and the step retried when SNES or KSP diverges (at most
``-seepage_max_retries`` times, then a SolverError), never steps past an output time, and is
bounded by ``-seepage_dt_max``. Every rejection is counted.
The time error of every step is estimated (:mod:`sphpetsc.time.timeerror`); with
``-seepage_rtol`` (default 1e-2 of the head range per step) or ``-seepage_atol`` it also
rejects and sizes steps, ``-seepage_rtol 0`` leaves them to the iteration count.
With ``-seepage_steady`` (or ``-ts_type pseudo``) the solver marches in pseudo-time to the
steady state instead (:mod:`sphpetsc.time.steady`): no output times, dt grown by the fall of
the steady residual, one output when that residual is below ``-seepage_steady_tol`` (1e-8 of
the through-flow).
With ``-seepage_dh_max D`` (m; default off) a converged step whose largest pressure-head change
over the moving particles exceeds D is rejected too and retried with dt scaled by
min(cut, 0.8 D / dh): the head-change acceptance test of HYDRUS/PFLOTRAN-style codes, which
also lets an oversized first dt fail and be cut where the Newton iteration count does not
depend on dt.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..app import options
from ..app.terminal import Progress
from ..errors import InputError, SolverError
from ..io.recorder import RunRecorder
from ..problem.problem import SeepageProblem
from ..scene.scene import Scene
from .control import Interrupts, announce, finish, open_run
from .implicit_options import METHODS
from .jacobian import isotropic_offdiagonal
from .steady import STEADY_EASY_ITS, STEADY_T_MAX, ser_factor, steady_residual
from .timeerror import TimeErrorControl, accuracy_tolerances

__all__ = ["ImplicitSolver", "METHODS"]

log = logging.getLogger(__name__)


_EV_RES = PETSc.Log.Event("implicit_residual")
_EV_JAC = PETSc.Log.Event("implicit_jacobian")
_EV_STEP = PETSc.Log.Event("implicit_step")

#: W, G and the Jacobian share one nonzero pattern (W stores a zero diagonal, see
#: sphpetsc.sph.assembly): MatAXPY adds value arrays. Measured, 22,500 particles, Newton: MatAXPY
#: 3.78 s of a 9.7 s run with SUBSET_NONZERO_PATTERN
_SAME = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
#: from this many particles the default preconditioner is algebraic multigrid instead of ILU /
#: block Jacobi: measured on the Muskat dam, dt = 0.05 day, ILU needs 122, 261, ~550 GMRES
#: iterations per Newton step at 1.3e4, 5.2e4, 2.1e5 particles, AMG 13-28 (docs/scaling.md);
#: at 1.3e4 both take the same wall time
AMG_FROM = 20_000
#: BoomerAMG when PETSc has hypre: on the zoned dam (cases/zoned_dam.py, 2 ranks, to steady
#: state) 7.3 / 7.7 GMRES iterations per Newton iteration at 2.3e4 / 9.2e4 particles against
#: 29.5 / 52.9 with GAMG + SOR, 8 s / 36 s against 14 s / 110 s, the same Newton iterations
AMG_PREFERRED = "hypre"
GAMG_DEFAULTS = {"mg_levels_ksp_type": "richardson", "mg_levels_pc_type": "sor"}
#: the first step, as a fraction of the first output time, when the time error is controlled
DT0_ERROR_CONTROLLED = 1e-3
#: a step-norm stop of SNES is a convergence only below these (ImplicitSolver._unless_stalled)
SNORM_RTOL, SNORM_ATOL = 1e-6, 1e-8




def reason_name(enum, value: int) -> str:
    """A PETSc converged/diverged reason by name (``DIVERGED_LINE_SEARCH (-6)``)."""
    for name, v in vars(enum).items():
        if not name.startswith("_") and isinstance(v, int) and v == value and name.upper() == name:
            return f"{name} ({value})"
    return str(value)


class ImplicitSolver:
    """Backward-Euler / theta time stepping with SNES (see the module docstring for options)."""

    kind = "implicit"

    def __init__(self, scene: Scene | SeepageProblem, *, comm=None, method: str = "newton",
                 dt0: float | None = None, dt_max: float | None = None, theta: float = 1.0,
                 steady: bool = False, rtol: float | None = None, atol: float | None = None,
                 **kw):
        self.pb = pb = scene if isinstance(scene, SeepageProblem) else SeepageProblem(
            scene, comm=comm, **kw)
        self.method = options.get("method", method)
        form, jac = METHODS[self.method]
        self.form = options.get("form", form)
        self.jacobian = options.get("jacobian", jac)
        times = np.asarray(pb.scene.output_times, float)
        first = times[times > 0][0] if np.any(times > 0) else 1.0
        self.theta = options.get("theta", theta)
        self.accuracy = options.get("accuracy")
        if self.accuracy is not None:  # a global accuracy: the tolerance that delivers it
            rtol, atol = accuracy_tolerances(self.accuracy, 2 if self.theta == 0.5 else 1,
                                             steady or options.given("steady"))
        # with the time-error control the first step (which has no estimate) is small and the
        # control grows it (x5 per step at most): on Tracy's box a first step of 1/10 of the
        # output interval made a time error of 2.6 % of the head range that no tolerance removed
        erring = not steady and not options.given("steady") and (
            options.get("rtol", rtol) > 0 or options.get("atol", atol) > 0)
        self.dt0 = options.get("dt0", dt0 if dt0 is not None else first * (
            DT0_ERROR_CONTROLLED if erring else 0.1))
        self.dt_max = options.get("dt_max", dt_max)
        self.grow = options.get("dt_grow")
        self.cut = options.get("dt_cut")
        self.max_retries = options.get("max_retries")
        self.dh_max = options.get("dh_max")
        self.active_its = options.get("active_set_its")
        self.dt_min = options.get("dt_min")
        self.progress_every = options.get("progress")
        self.steady = bool(options.get("steady", steady))
        self.steady_tol = options.get("steady_tol")
        self.easy = options.get("easy_its", STEADY_EASY_ITS if self.steady else None)
        self.terr = TimeErrorControl(self.pb.comm,
                                     0.0 if self.steady else options.get("rtol", rtol),
                                     0.0 if self.steady else options.get("atol", atol),
                                     2 if self.theta == 0.5 else 1, estimate=not self.steady,
                                     accuracy=self.accuracy)
        if self.steady and self.theta != 1.0 and not (
                options.given("theta") or PETSc.Options().hasName("ts_type")):
            self.theta = 1.0  # the case's theta: a steady solve marches with backward Euler
        if self.steady and self.theta != 1.0:
            raise InputError(f"-seepage_steady marches in pseudo-time with backward Euler: "
                             f"theta = {self.theta:g} is refused (drop -ts_type cn / "
                             f"-seepage_theta)")
        # run-level options, checked now rather than at the end of a long run
        self.balance_tol = options.get("balance_tol")
        options.get("overwrite")
        options.get("restart")
        self.scene, self.p, self.comm = pb.scene, pb.p, pb.comm
        self._setup_snes()

    def option_values(self) -> dict:
        """Current values of the options this solver reads (name without prefix -> value)."""
        return {"integrator": "implicit", "method": self.method, "form": self.form,
                "jacobian": self.jacobian, "dt0": self.dt0, "dt_max": self.dt_max,
                "dt_grow": self.grow, "dt_cut": self.cut, "easy_its": self.easy,
                "max_retries": self.max_retries, "dh_max": self.dh_max, "theta": self.theta,
                "active_set_its": self.active_its, "dt_min": self.dt_min,
                "progress": self.progress_every, "steady": self.steady,
                "steady_tol": self.steady_tol, "rtol": self.terr.rtol, "atol": self.terr.atol,
                "accuracy": self.accuracy,
                **self.pb.option_values()}

    def describe(self):
        """Print every option with its current value (``-help``) on rank 0."""
        if self.comm.rank == 0:
            print(options.describe(self.option_values()))

    def run_info(self, case: dict | None = None) -> dict:
        """What a restart must match (stored in run.h5)."""
        return {"scene": self.scene.name, "n_particles": self.p.n_global,
                "integrator": "implicit", "method": self.method, "form": self.form,
                "jacobian": self.jacobian, "theta": self.theta, "steady": self.steady,
                **self.pb.option_values(),
                **(case or {})}

    # ---- set-up ------------------------------------------------------------------------------
    def _clear_amg_defaults(self):
        """Remove the GAMG option defaults this solver put into the database (end of run)."""
        opts = PETSc.Options()
        for key in getattr(self, "_amg_defaults", []):
            if opts.hasName(key):
                del opts[key]
        self._amg_defaults = []

    def _setup_snes(self):
        pb, p = self.pb, self.p
        # the shared pattern (all pairs + diagonal): W stores its zero diagonal
        self.J = next(iter(pb.ops.W.values())).duplicate(copy=False)
        self.J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        self.J.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)  # zeroRows keeps it
        if pb.ops.laplacian_only:
            # the constant W_H of the residual, built now so that its transient work Mat is
            # freed before J exists (one Mat less at the peak)
            pb.ops.laplacian_head_operator(pb.correct.getArray(readonly=True))
        # J, W, W_H and the G share one pattern; an anisotropic (or non-Laplacian) Jacobian
        # needs one scratch Mat of it, made for the assembly and freed before PCSetUp
        # (_scratch_mat): the AMG hierarchy reuses its memory (measured at 2.5e5 particles,
        # ponded box: peak 3,847 -> see docs/scaling.md); the isotropic one needs none
        # (sphpetsc.time.jacobian)
        self._scratch = None
        snes = PETSc.SNES().create(comm=self.comm)
        snes.setFunction(self._residual, p.global_vector())
        snes.setJacobian(self._jacobian, self.J, self.J)
        snes.setTolerances(rtol=1e-10, atol=1e-10, max_it=50)
        snes.setConvergenceHistory(length=100, reset=True)  # |F| per iteration: _false_snorm
        # backtracking by default for every method: measured on the Muskat dam (dx 0.18 m,
        # 0.1 day) modified Picard needs 3154 rejected steps with 'basic', 62 with 'bt'
        ls_default = "bt"
        snes.setType("newtonls")
        opts = PETSc.Options()
        if not opts.hasName("snes_linesearch_type"):  # default in code, command line wins
            # (petsc4py 3.18 has no SNESLineSearch object: set the default as an option)
            opts["snes_linesearch_type"] = ls_default
            self._ls_default_set = True
        ksp = snes.getKSP()
        ksp.setType("gmres")
        large = p.n_global >= AMG_FROM
        amg = AMG_PREFERRED if PETSc.Sys.hasExternalPackage(AMG_PREFERRED) else "gamg"
        ksp.getPC().setType(amg if large else ("bjacobi" if self.comm.size > 1 else "ilu"))
        ksp.setTolerances(rtol=1e-10)
        snes.setFromOptions()
        if getattr(self, "_ls_default_set", False):
            del opts["snes_linesearch_type"]
        self._amg_defaults = []
        if ksp.getPC().getType() == "gamg":
            # GAMG's default Chebyshev smoother diverges on the non-symmetric Newton Jacobian
            # of dry soils (ponded box, 9e4 particles: 10,000 iterations); SOR does not. Set as
            # option defaults (read at PCSetUp); the command line wins
            pre = ksp.getOptionsPrefix() or ""
            for key, value in GAMG_DEFAULTS.items():
                if not opts.hasName(pre + key):
                    opts[pre + key] = value
                    self._amg_defaults.append(pre + key)
        self.pc_default = None
        if large:
            self.pc_default = (f"hypre (BoomerAMG), the default from {AMG_FROM:,} particles"
                               if amg == "hypre" else
                               f"gamg (SOR smoothing), the default from {AMG_FROM:,} particles "
                               "(this PETSc has no hypre)")
        self.snes = snes
        self._x = p.global_vector()
        self._work = [p.global_vector() for _ in range(4)]
        # per-step data
        self.h_old = None
        self.theta_old = None
        self.dt = None
        self.t_new = None
        self.active = np.zeros(p.n_local, bool)  # switching-boundary particles held at limit
        self._reset_active = True
        self.active_value = np.zeros(p.n_local)
        self.linear_its = 0
        self.resolve_retries = 0  # re-solves retried from the step's initial guess
        self.stalled_solves = 0  # step-norm stops refused by _unless_stalled

    # ---- residual ----------------------------------------------------------------------------
    def _free_residual(self, h: np.ndarray) -> np.ndarray:
        """Residual of every owned particle as a free particle (before BC rows).

        The theta method divided by theta: (storage change)/(theta dt) - (div + src)(t_new)
        - (1 - theta)/theta (div + src)(t_old); theta = 1 is backward Euler.
        """
        pb = self.pb
        # Newton: dk_r/dh in the same pass over the soil (two exponentials more), so that the
        # Jacobian at this iterate evaluates no soil curve
        newton = self.jacobian == "newton"
        st = pb.state(h.copy(), derivatives=newton, second=newton and self.form == "h")
        before = pb.ops.div_calls
        div = pb.divergence(st, self._work[0]).getArray(readonly=True).copy()
        # the W_H H, W k of this iterate (Jacobian), if this residual made them (one call)
        self._res_div_calls = pb.ops.div_calls if pb.ops.div_calls == before + 1 else -2
        src = pb.sources(self.t_new)
        dte = self.theta * self.dt
        if self.form == "mixed":
            acc = (st.water - self.theta_old) / dte
        else:
            acc = st.C * (h - self.h_old) / dte
        self._last_div = div
        self._last_src = src
        self._last_state = st
        r = acc - div - src
        if self.theta < 1.0:
            r -= (1.0 - self.theta) / self.theta * self._old_rate
        return r

    def _residual(self, snes, x: PETSc.Vec, f: PETSc.Vec):
        with _EV_RES:
            pb = self.pb
            h = x.getArray(readonly=True)
            r = self._free_residual(h)
            # prescribed heads, active switching boundaries, mirrors: algebraic rows
            hb = h.copy()
            pb.fixed_values(self.t_new, hb)  # reflected heads: 2 H_b - H_k of this iterate
            fixed = (pb.fixed & ~pb.mirror) | pb.odd  # reflected heads, held flux faces
            r[fixed] = h[fixed] - hb[fixed]
            a = self.active
            r[a] = h[a] - self.active_value[a]
            if pb.mirror_copy.any():
                st = self._last_state  # mirror H already copied by divergence()
                m = pb.mirror_copy
                r[m] = (h[m] + pb.gravity_z[m]) - st.H[m]
            f.getArray()[:] = r

    # ---- Jacobian ----------------------------------------------------------------------------
    def _jacobian(self, snes, x: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat):
        pb = self.pb
        if pb.retention is None:
            # k and C~ do not depend on h: the matrix changes only with dt and the active set
            key = (self.dt * self.theta, self.comm.allreduce(int(np.flatnonzero(self.active).sum())),
                   self.comm.allreduce(int(self.active.sum())),
                   self.comm.allreduce(int(np.flatnonzero(pb.face_held).sum())))
            if key == getattr(self, "_jac_key", None):
                return True
            self._jac_key = key
        with _EV_JAC:
            pb, p = self.pb, self.p
            h = x.getArray(readonly=True)
            newton = self.jacobian == "newton"
            second = newton and self.form == "h"
            last = getattr(self, "_last_state", None)
            same = last is not None and np.array_equal(last.h, h)
            if same:
                # SNES evaluates J where it last evaluated F: keep that state's S_r, k_r, C~
                # and its dk_r/dh (the residual's, with Newton); add only what is missing (a
                # local choice: no collective depends on it)
                st = pb.add_derivatives(last, second=second) if newton and last.dkr is None \
                    else last
            else:
                st = pb.state(h.copy(), derivatives=newton, second=second)
            pb._mirror(st, pb._H)
            kvec, diag, tmp = self._work[1], self._work[2], self._work[3]
            if pb.ops.laplacian_only:
                # the residual's W_H H and W k at this iterate, if nothing has overwritten them;
                # it skips two MatMults, so every rank must agree (collective decision)
                mine = same and pb.ops.div_calls == getattr(self, "_res_div_calls", -1)
                reuse = self.comm.allreduce(bool(mine), op=MPI.LAND)
                self._jacobian_isotropic(st, h, P, newton, reuse)
                return self._finish_jacobian(J, P)
            P.zeroEntries()
            diag.set(0.0)
            Hv = pb._H
            Hv.getArray()[:] = st.H
            corr_mask = pb.correct.getArray(readonly=True)
            b = [np.zeros(p.n_local) for _ in range(p.dim)]
            for c in pb.ops.components:
                fac = 1.0 if c[0] == c[1] else 2.0
                ksat_c = pb.ksat[:, c[0], c[1]]
                kc = st.kr * ksat_c
                kvec.getArray()[:] = kc
                W = pb.ops.W[c]
                Wt = self._scratch_mat()
                # -0.5 [diag(k) W + W diag(k)] ; diagonal +0.5 (k W1 + W k)
                W.copy(Wt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                Wt.diagonalScale(kvec, None)
                P.axpy(-0.5 * fac, Wt, structure=_SAME)
                W.copy(Wt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                Wt.diagonalScale(None, kvec)
                P.axpy(-0.5 * fac, Wt, structure=_SAME)
                W.mult(kvec, tmp)
                d = 0.5 * fac * (kc * pb.ops.rowsum[c].getArray(readonly=True)
                                 + tmp.getArray(readonly=True))
                diag.getArray()[:] += d
                if pb.ops.corr[c] is not None:
                    for m in range(p.dim):
                        b[m] += fac * kc * pb.ops.corr[c][m].getArray(readonly=True) * corr_mask
                if self.jacobian == "newton":
                    self._newton_k_terms(c, fac, st, ksat_c, Hv, P, diag, corr_mask)
            if pb.ops.corr[pb.ops.components[0]] is not None:
                Gt = self._scratch_mat()
                for m in range(p.dim):
                    pb.ops.G[m].copy(Gt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                    tmp.getArray()[:] = b[m]
                    Gt.diagonalScale(tmp, None)
                    P.axpy(1.0, Gt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            dte = self.theta * self.dt
            acc = st.C / dte
            if self.form == "h" and self.jacobian == "newton":
                acc = acc + (st.dC if st.dC is not None else 0.0) * (h - self.h_old) / dte
            diag.getArray()[:] += acc
            P.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)
            return self._finish_jacobian(J, P)

    def _scratch_mat(self) -> PETSc.Mat:
        """The work Mat of a Jacobian assembly (pattern of J; made on first use, collective)."""
        if self._scratch is None:
            self._scratch = next(iter(self.pb.ops.W.values())).duplicate(copy=False)
        return self._scratch

    def _finish_jacobian(self, J, P) -> bool:
        """Assemble P and turn the prescribed, active and mirror rows algebraic (collective)."""
        pb, p = self.pb, self.p
        if self._scratch is not None:  # every rank made it: the same branch on every rank
            self._scratch.destroy()
            self._scratch = None
        P.assemble()
        rows = np.flatnonzero((pb.fixed & ~pb.mirror) | self.active | pb.mirror)
        P.zeroRows((p.rows[rows]).astype(PETSc.IntType), diag=1.0)
        if pb.has_mirror:  # global: P.assemble() is collective, even with no local mirror
            # d(H_v - H_k)/dh_k = -1 (H_k = h_k + z_k); a reflected head's row
            # h_v - (2 H_b - H_k - z_v) has +1; the link is in the pattern
            sign = np.where(pb.odd[pb.mirror], 1.0, -1.0)
            for v, k, sg in zip(p.rows[pb.mirror], pb.mirror_link_rows, sign):
                P.setValue(int(v), int(k), float(sg), addv=PETSc.InsertMode.INSERT_VALUES)
            P.assemble()
        if J != P:
            J.assemble()
        return True

    def _jacobian_isotropic(self, st, h, P, newton: bool, reuse: bool = False):
        r"""The Jacobian of an isotropic scene from the constant W_H, in P alone
        (:func:`sphpetsc.time.jacobian.isotropic_offdiagonal`) plus its diagonal
        :math:`\tfrac12 Wk - (W_H H) k' + \tilde C/(\theta\,dt)`. With ``reuse`` the
        residual's :math:`W_H H` and :math:`Wk` at this iterate are taken as they are."""
        pb = self.pb
        ops_ = pb.ops
        W = ops_.W[ops_.components[0]]
        WH = ops_.laplacian_head_operator(pb.correct.getArray(readonly=True))
        kvec, diag, tmp = self._work[1], self._work[2], self._work[3]
        ksat = pb.ksat[:, 0, 0]
        k = st.kr * ksat
        dk = st.dkr * ksat if newton else None
        if reuse:
            whh, wk = ops_.last_products
        else:
            kvec.getArray()[:] = k
            W.mult(kvec, tmp)
            wk = tmp.getArray(readonly=True).copy()
            if newton:
                pb._H.getArray()[:] = st.H
                WH.mult(pb._H, tmp)
                whh = tmp.getArray(readonly=True)  # used below before tmp is overwritten
        d = np.multiply(wk, 0.5, out=diag.getArray())  # the diagonal, built in diag
        if newton:
            d -= whh * dk
        dte = self.theta * self.dt
        d += st.C / dte
        if self.form == "h" and newton and st.dC is not None:
            d += st.dC * (h - self.h_old) / dte
        isotropic_offdiagonal(P, W, WH, k, dk, st.H, kvec, tmp, self.comm)
        P.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)

    def _newton_k_terms(self, c, fac, st, ksat_c, Hv, P, diag, corr_mask):
        """-d(div)/dk · dk/dh for component c (see DESIGN.md's operator algebra).

        d div_i / d k_j = 0.5 [delta_ij ((WH)_i - H_i (W1)_i) + W_ij H_j - H_i W_ij]
                          - delta_ij c_i . (G H)_i ;   times dk_j/dh_j = k_sat dk_r/dh.
        """
        pb, p = self.pb, self.p
        dk = st.dkr * ksat_c
        W = pb.ops.W[c]
        Wt = self._scratch_mat()
        tmp, kvec = self._work[3], self._work[1]
        W.mult(Hv, tmp)
        H = st.H
        dd = 0.5 * (tmp.getArray(readonly=True) - H * pb.ops.rowsum[c].getArray(readonly=True))
        if pb.ops.corr[c] is not None:
            for m in range(p.dim):
                g = pb.gradient(Hv, m)
                dd = dd - pb.ops.corr[c][m].getArray(readonly=True) * g * corr_mask
        diag.getArray()[:] += -fac * dd * dk
        # off-diagonal: -0.5 fac (W diag(H dk) - diag(H) W diag(dk))
        kvec.getArray()[:] = H * dk
        W.copy(Wt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        Wt.diagonalScale(None, kvec)
        P.axpy(-0.5 * fac, Wt, structure=_SAME)
        kvec.getArray()[:] = dk
        tmp.getArray()[:] = H
        W.copy(Wt, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        Wt.diagonalScale(tmp, kvec)
        P.axpy(0.5 * fac, Wt, structure=_SAME)

    def _false_snorm(self, reason, sweep: int) -> bool:
        """SNES reports CONVERGED_SNORM_RELATIVE when a failed line search leaves a tiny step.

        Measured on hard_seepage_switch: after an active-set release the re-solve's line
        search found no decrease (|F| 8.6e-2 before and after) and SNES returned "converged"
        after 0 iterations; accepting that step leaked 3.4e-5 m3 (balance error 6.8e-4).
        So a re-solve after an active-set change (sweep > 0) that stops on snorm after 0
        iterations with |F| more than 1e3 times the previous sweep's final |F| made no
        progress; :meth:`_solve_step` then keeps the previous sweep. (Rejecting the step
        instead cascaded: the Muskat dam went from 32 to 796 rejections and stalled near
        t = 4.2 day; requiring |F| to fall 1e-3 below the solve's first |F| stalled the
        random-particle case at dt = 1e-6.)
        """
        hist = self.snes.getConvergenceHistory()[0]
        f_final = float(hist[-1]) if len(hist) else np.inf
        prev, self._f_prev_sweep = self._f_prev_sweep, f_final
        if reason != PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE or sweep == 0:
            return False
        return self.snes.getIterationNumber() == 0 and f_final > 1e3 * prev

    def _rates_now(self, h) -> dict:
        """Booked rates at the state of the last residual evaluation (collective)."""
        pb, comm = self.pb, self.comm
        V = self.p.volume
        # water entering through prescribed-head particles = what their free residual says
        # they would have to lose: -sum V (div)  (their storage is not counted)
        exchange = pb.fixed_exchange_rate(self._last_state)
        through = pb.last_exchange_gross
        rejected, seeping, surface_in = pb.surface_rates(self._last_state, self.t_new)
        moving = ~pb.fixed
        scheme = (comm.allreduce(float((V[moving] * self._last_div[moving]).sum())) - exchange
                  - surface_in)
        return {"exchange": exchange, "flux": pb.boundary_inflow_rate(self.t_new),
                "scheme": scheme, "through": through, "rejected": rejected,
                "seeping": seeping}

    # ---- one step with the active set ---------------------------------------------------------
    def _solve_step(self, h0: np.ndarray) -> tuple[bool, int, int, str]:
        """Solve the step from h0 (initial guess); returns (ok, snes its, ksp its, reason).

        The active-set loop (module docstring) also ends at **a cycle**: the set after a
        change equals one already solved in this step (measured on Example 3 at dx 0.125:
        three seepage-face images near the exit flipped held -> free -> held within a step,
        and the re-solve from the other variant's heads could fail). The solved sweep of the
        cycle with the most held points is kept: its heads satisfy every limit, and the
        points that wanted release book a small inflow through the face, which the balance
        shows. It is a solution of the equations that were solved, so the water balance stays
        exact; the next step starts from the kept set. Such steps are counted
        (``unsettled_steps`` in the run summary). A failed SNES solve, first sweep or
        re-solve, rejects the step.
        """
        pb = self.pb
        x = self._x
        x.getArray()[:] = h0
        total_its = total_lin = 0
        limits = pb.limits()
        # warm start: the active set of the last accepted step (reset after a failure)
        if self._reset_active:
            self.active[:] = False
            pb.surface_restore(self._surface_accepted)  # the last accepted step's faces
        self._f_prev_sweep = np.inf
        saved = None  # (x, active, active_value, faces) of the last solved sweep
        solved = []  # every solved sweep of this step: (saved, global held count)
        #: the most SNES iterations of one sweep: the step-size control's measure of how
        #: hard the nonlinear solve was (the sweeps' sum also counts active-set changes)
        self.sweep_its_max = 0
        self.step_unsettled = None
        for sweep in range(self.active_its):
            reason, its, lin = self._solve_once(x)
            total_its, total_lin = total_its + its, total_lin + lin
            no_progress = self._false_snorm(reason, sweep)
            if saved is not None and no_progress:
                # the re-solve after a set change made no progress (a failed line search at
                # the retention curve's kink, h = 0): keep the previous sweep, whose solution
                # belongs to its set, so the balance books what was solved
                self._restore(saved)
                self.step_unsettled = "re-solve made no progress"
                return True, total_its, total_lin, "active-set-reverted"
            reason = self._unless_stalled(reason)
            if reason <= 0 and sweep > 0:
                # a re-solve from the previous sweep's heads failed: once more, with the same
                # set, from the step's initial guess
                x.getArray()[:] = h0
                reason, its, lin = self._solve_once(x)
                total_its, total_lin = total_its + its, total_lin + lin
                self._false_snorm(reason, 0)  # (keeps its |F| for the next sweep's test)
                reason = self._unless_stalled(reason)
                self.resolve_retries += 1
            if reason <= 0:
                # (keeping the previous sweep here instead, measured on the Muskat dam with
                # Newton to 20 day: the first set change of every step failed, so the seepage
                # face never formed and the dam filled up with no flow: a wrong steady state)
                return False, total_its, total_lin, "SNES " + reason_name(
                    PETSc.SNES.ConvergedReason, reason)
            h = x.getArray(readonly=True)
            if self.comm.allreduce(int(not np.isfinite(h).all())):  # collective decision
                return False, total_its, total_lin, "non-finite"
            changed = 0
            r_free = self._free_residual(h)
            saved = (h.copy(), self.active.copy(), self.active_value.copy(),
                     pb.surface_snapshot())
            solved.append((saved, self._held_count()))
            for idx, upper, _key in limits:
                lim = upper(self.t_new)
                over = (~self.active[idx]) & (h[idx] > lim + 1e-12)
                # release: as a free particle the head would drop (residual > 0 means the
                # free equation wants less water: it accepts outflow only) — keep while r < 0
                # hysteresis against cycling: releases only in the first half of the loop
                release = self.active[idx] & (r_free[idx] > 0) & (sweep < self.active_its // 2)
                self.active[idx[over]] = True
                self.active_value[idx[over]] = lim[over]
                self.active[idx[release]] = False
                changed += int(over.sum() + release.sum())
            # flux faces on reflected copies: flux <-> limit (global count; collective)
            changed_faces = pb.update_surface(self.t_new, h,
                                              release=sweep < self.active_its // 2)
            if not self.comm.allreduce(changed) and not changed_faces:
                return True, total_its, total_lin, reason_name(
                    PETSc.SNES.ConvergedReason, reason)
            first = self._seen_set(solved)
            if first is not None:
                # the new set was solved before in this step: a cycle. Keep the sweep of
                # the cycle with the most held points
                best = max(solved[first:], key=lambda s: s[1])[0]
                self._restore(best)
                self.step_unsettled = "cycle"
                return True, total_its, total_lin, "active-set-cycle"
        # the last sweep changed the set after its solve: that solution belongs to the set
        # before the change; keep that set, so the balance books what was solved
        self._restore(saved)
        self.step_unsettled = "not settled"
        return True, total_its, total_lin, "active-set-not-settled"

    def _solve_once(self, x) -> tuple[int, int, int]:
        """One SNES solve from x: (reason, SNES iterations, KSP iterations)."""
        self.snes.solve(None, x)
        its = self.snes.getIterationNumber()
        self.sweep_its_max = max(self.sweep_its_max, its)
        return self.snes.getConvergedReason(), its, self.snes.getLinearSolveIterations()

    def _unless_stalled(self, reason: int) -> int:
        r"""``reason``, or DIVERGED_LINE_SEARCH for a stalled solve reported as converged.

        PETSc's ``newtonls`` reports a failed line search whose last step is tiny as
        CONVERGED_SNORM_RELATIVE. Measured on the Muskat dam with modified Picard (h_smooth
        1e-3, -seepage_easy_its 30): such solves were accepted with \|F\| far above its
        tolerance, and the run ended with a water balance error of 0.32; on Example 3 at dx
        0.125 Newton "converged" so with \|F\| at 0.11 of its start. A step-norm stop counts
        as converged only if \|F\| fell below ``SNORM_RTOL`` of its start (or below
        ``SNORM_ATOL``); otherwise the solve failed (same decision on every rank: the norms
        are global).
        """
        if reason != PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE:
            return reason
        hist = self.snes.getConvergenceHistory()[0]
        if len(hist) == 0:
            return reason
        f0, f = float(hist[0]), float(hist[-1])
        if f <= SNORM_RTOL * f0 or f <= SNORM_ATOL:
            return reason
        self.stalled_solves += 1
        return PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH

    def _held_count(self) -> int:
        """Points held at their limit, over all ranks (collective)."""
        held = int(self.active.sum()) + (int(self.pb.face_held.sum())
                                         if self.pb.has_surface else 0)
        return self.comm.allreduce(held)

    def _seen_set(self, solved: list) -> int | None:
        """Index of the first solved sweep whose set equals the current one (collective: the
        comparisons are local, their logical AND over ranks one reduction), or None."""
        if not solved:
            return None
        differs = np.array([int(not (np.array_equal(s[1], self.active) and (
            not self.pb.has_surface or np.array_equal(s[3][0], self.pb.face_held))))
            for s, _n in solved])
        differs = self.comm.allreduce(differs)  # (SUM of int arrays: 0 where every rank agrees)
        same = np.flatnonzero(differs == 0)
        return int(same[0]) if len(same) else None

    def _restore(self, saved):
        x_prev, active, value, faces = saved
        self._x.getArray()[:] = x_prev
        self.active[:] = active
        self.active_value[:] = value
        self.pb.surface_restore(faces)
        self._free_residual(x_prev)  # _last_state/_last_div of the kept solution

    # ---- run ----------------------------------------------------------------------------------
    def run(self, outdir=None, *, t_end: float | None = None, overwrite: bool | None = None,
            restart=None, case: dict | None = None) -> dict:
        """Integrate to ``t_end`` (the last output time), writing to ``outdir`` (collective).

        Same parameters and return value as :meth:`sphpetsc.time.ExplicitSolver.run`
        (``overwrite``, ``restart``, ``case``; SIGINT/SIGTERM stop after the current step
        with a checkpoint). A step that fails ``-seepage_max_retries`` times ends the run
        with ``status = "failed"`` in ``summary.json`` and a :class:`SolverError`.
        """
        pb, sc, comm = self.pb, self.scene, self.comm
        times = np.asarray(sc.output_times, float)
        self._t_scale = float(times[-1])  # the scene's time scale (dt_min, steady bound)
        if self.steady:
            # pseudo-transient continuation: one output, at the steady state
            if t_end is not None:
                raise InputError("-seepage_steady runs until the flow is steady: no t_end")
            times, t_end = np.array([math.inf]), math.inf
        t_end = times[-1] if t_end is None else float(t_end)
        info = self.run_info(case)
        outdir, overwrite, point = open_run(pb, outdir, overwrite=overwrite, restart=restart,
                                            run_info=info)
        n = self.p.n_local
        self._old_rate = np.zeros(n)
        old = {"exchange": 0.0, "flux": 0.0, "scheme": 0.0, "through": 0.0, "rejected": 0.0,
               "seeping": 0.0}
        self._surface_accepted = pb.surface_snapshot()
        if point is None:
            h = pb.initial_head()
            h[pb.mirror] = 0.0
            pb.fixed_values(0.0, h)
            pb.sync_mirrors(h)
            pb.apply_limits(0.0, h, {k: 0.0 for k in RunRecorder.KEYS})  # the initial state
            if self.theta < 1.0:
                # rates at the start of the first step (theta method): div + src per
                # particle, and the booked exchange / flux / scheme-source rates
                self.h_old, self.dt, self.t_new = h.copy(), 1.0, 0.0
                th, self.theta = self.theta, 1.0
                self.theta_old = pb.state(h.copy()).water
                self._free_residual(h)  # at t = 0: fills _last_div/_last_src/_last_state
                self.theta = th
                self._old_rate = self._last_div + self._last_src
                old = self._rates_now(h)
            c = {"t": 0.0, "dt": self.dt0, "steps": 0, "rejected": 0, "nonlinear": 0,
                 "linear": 0, "wall_time": 0.0, "next_out": int(np.searchsorted(
                     times, 0.0, side="right")), "reset_active": True}
        else:
            h = np.array(point.arrays["h"], dtype=float)
            c = dict(point.state["solver"])
            old = {"through": 0.0, "rejected": 0.0, "seeping": 0.0, **dict(c["old"])}
            self.active[:] = point.arrays["active"].astype(bool)
            self.active_value[:] = point.arrays["active_value"]
            if "face_held" in point.arrays:
                pb.surface_restore((point.arrays["face_held"].astype(bool),
                                    np.array(point.arrays["face_value"], dtype=float)))
            self._surface_accepted = pb.surface_snapshot()
            if "old_rate" in point.arrays:
                self._old_rate = np.array(point.arrays["old_rate"], dtype=float)
        self._reset_active = bool(c["reset_active"])
        #: accepted steps whose active set did not settle, by cause (_solve_step)
        self.unsettled = dict(c.get("unsettled", {}))
        self.stalled_solves = int(c.get("stalled_solves", 0))
        self.resolve_retries = int(c.get("resolve_retries", 0))
        rec = RunRecorder(pb, outdir, h, overwrite=overwrite, resume=point, run_info=info)
        announce(comm, pb, rec, point)
        if point is None:
            rec.scheme_source = 0.0
        t, dt = float(c["t"]), float(c["dt"])
        steps, rejected = int(c["steps"]), int(c["rejected"])
        nonlinear, linear = int(c["nonlinear"]), int(c["linear"])
        next_out, wall_before = int(c["next_out"]), float(c["wall_time"])

        def checkpoint(next_dt: float, wall: float, n_out: int) -> tuple[dict, dict]:
            arrays = {"active": self.active.astype(np.int8), "active_value": self.active_value,
                      "face_held": pb.face_held.astype(np.int8), "face_value": pb.face_value}
            if self.theta < 1.0:
                arrays["old_rate"] = self._old_rate
            terr_state, terr_arrays = self.terr.checkpoint()
            return ({"kind": "implicit", "t": t, "dt": next_dt, "steps": steps,
                     "rejected": rejected, "nonlinear": nonlinear, "linear": linear,
                     "wall_time": wall, "next_out": n_out, "old": dict(old),
                     "reset_active": bool(self._reset_active),
                     "unsettled": dict(self.unsettled),
                     "stalled_solves": self.stalled_solves,
                     "resolve_retries": self.resolve_retries,
                     "terr": terr_state}, {**arrays, **terr_arrays})

        if point is None:
            rec.output(0.0, h, checkpoint(dt, 0.0, next_out))
        if point is not None and c.get("terr", {}).get("t"):  # the predictor's states
            self.terr.restore(c["terr"], point.arrays)
        else:
            self.terr.start(t, h)
        progress = Progress(comm, t_start=t, t_end=t_end, time_unit=sc.time_unit,
                            every=self.progress_every)
        interrupts = Interrupts(comm)
        wall0 = time.perf_counter()
        status, error, last_reason = "completed", None, None
        dt_largest = 0.0
        steady_r, steady_prev = None, None
        try:
            with interrupts:
                while t < t_end * (1 - 1e-12):
                    h, t, dt, stats = self._advance(h, t, dt, times, next_out, rec, old)
                    dt_largest = max(dt_largest, self.dt)  # the accepted step's size
                    if self.steady:
                        steady_r = stats["steady"]
                        if stats["grew"]:  # SER: grow with the fall of the residual
                            dt *= ser_factor(steady_prev, steady_r, self.grow)
                        steady_prev = steady_r
                    steps += 1
                    rejected += stats["rejected"]
                    nonlinear += stats["its"]
                    linear += stats["lin"]
                    last_reason = stats["reason"]
                    pb.check_finite(h, steps, t)
                    # petsc4py frees a dropped Vec/Mat only here (collective, every step)
                    PETSc.garbage_cleanup(comm)
                    wall = wall_before + time.perf_counter() - wall0
                    if self.steady and steady_r < self.steady_tol and not self.step_unsettled:
                        rec.output(t, h, checkpoint(dt, wall, next_out + 1))
                        break
                    if self.steady and t > STEADY_T_MAX * self._t_scale:
                        raise SolverError(
                            f"-seepage_steady: no steady state by pseudo-time t = {t:.3g} "
                            f"{sc.time_unit} (steady residual {steady_r:.2e}, target "
                            f"{self.steady_tol:g}): does the scene have one (inflow that "
                            f"can leave)?")
                    while next_out < len(times) and t >= times[next_out] * (1 - 1e-12):
                        next_out += 1
                        rec.output(float(times[next_out - 1]), h, checkpoint(dt, wall, next_out))
                    if t < t_end * (1 - 1e-12) and interrupts.requested():
                        rec.interrupt(t, h, checkpoint(dt, wall, next_out))
                        status = "interrupted"
                        break
                    progress.update(t, min(dt, self.dt_max), steps,
                                    f"rejected {rejected}  SNES {nonlinear:,}  "
                                    f"KSP {linear:,}" + (
                                        f"  steady residual {steady_r:.2e} (target "
                                        f"{self.steady_tol:g})" if self.steady else ""))
        except SolverError as exc:
            status, error = "failed", str(exc)
        except BaseException:
            rec.abandon()
            raise
        wall = wall_before + time.perf_counter() - wall0
        summary = {
            "case": sc.name, "time_unit": sc.time_unit,
            "integrator": "beuler" if self.theta == 1.0 else f"theta({self.theta:g})",
            "method": self.method, "form": self.form, "jacobian": self.jacobian,
            "snes_type": self.snes.getType(), "ksp_type": self.snes.getKSP().getType(),
            "pc_type": self.snes.getKSP().getPC().getType(),
            **({"pc_default": self.pc_default} if self.pc_default else {}),
            "scheme": pb.scheme, "kernel": pb.kernel, "averaging": pb.averaging,
            "interface_mean": pb.interface_mean,
            "wall_time": wall, "steps": steps, "rejected_steps": rejected, "t_final": t,
            "nonlinear_iterations": nonlinear, "linear_iterations": linear,
            "last_snes_reason": last_reason,
            "unsettled_steps": dict(self.unsettled),
            "stalled_solves": self.stalled_solves, "resolve_retries": self.resolve_retries,
            "dt_largest": dt_largest, "dt_last": self.dt,
            **({"time_error": self.terr.summary()} if self.terr.enabled else {}),
            **({"steady": {"residual": steady_r, "tol": self.steady_tol, "pseudo_time": t,
                           "reached": bool(steady_r is not None
                                           and steady_r < self.steady_tol)}}
               if self.steady else {}),
            "active_effects": pb.effects, "partition": self.p.summary(),
            **({"surface": pb.surface_state(), "surface_events": pb.surface_events}
               if pb.has_surface else {}),
        }
        self.h_final = h
        self.summary = summary
        try:
            return finish(comm, rec, summary, point=point, status=status, error=error,
                          internal_options=self._amg_defaults)
        finally:
            self._clear_amg_defaults()

    def _advance(self, h, t, dt, times, next_out, rec, old):
        """One accepted step from t (retrying with smaller dt); books the balance.

        Returns (h_new, t_new, next dt, stats).
        """
        pb, comm, sc = self.pb, self.comm, self.scene
        dt_min = self.dt_min if self.dt_min is not None else 1e-12 * self._t_scale
        if dt < dt_min:
            raise SolverError(
                f"the implicit step fell to dt = {dt:.3g} {sc.time_unit} at t = {t:g} (below "
                f"-seepage_dt_min {dt_min:.3g}): the run has stalled; see the rejected-step "
                f"reasons above (-seepage_dh_max, -snes_max_it, another -seepage_method)")
        dt_wanted = dt = min(dt, self.dt_max)
        if next_out < len(times):
            dt = min(dt, times[next_out] - t)  # this step only: dt_wanted is kept
        retries = rejected = its_total = lin_total = 0
        while True:
            self.h_old = h.copy()
            self.theta_old = pb.state(h.copy()).water
            self.dt, self.t_new = dt, t + dt
            with _EV_STEP:
                ok, its, lin, reason = self._solve_step(h)
            its_total += its
            lin_total += lin
            scale = self.cut
            if ok and np.isfinite(self.dh_max):
                moving = ~pb.fixed
                x = self._x.getArray(readonly=True)
                dh = comm.allreduce(float(np.abs(x[moving] - self.h_old[moving]).max(
                    initial=0.0)), op=MPI.MAX)
                if dh > self.dh_max:
                    ok, reason = False, f"dh {dh:.3g} m > -seepage_dh_max {self.dh_max:g}"
                    scale = min(self.cut, 0.8 * self.dh_max / dh)
            est = None
            if ok and self.terr.enabled:
                est = self.terr.estimate(self.t_new, self._x.getArray(readonly=True),
                                         ~pb.fixed & ~pb.mirror & ~self.active, ~pb.mirror)
                if est is not None and self.terr.control and est[0] > 1.0:
                    ok, reason = False, (f"time error {est[1]:.3g} m = {est[0]:.3g} x the "
                                         f"tolerance (-seepage_rtol/-seepage_atol)")
                    scale = self.terr.factor(est[0], est[2], rejected=True)
            if ok:
                if self.step_unsettled:
                    self.unsettled[self.step_unsettled] = self.unsettled.get(
                        self.step_unsettled, 0) + 1
                self._reset_active = False
                self._surface_accepted = pb.surface_snapshot()
                pb.record_surface(self.t_new)
                break
            self._reset_active = True
            rejected += 1
            retries += 1
            if retries > self.max_retries:
                raise SolverError(
                    f"implicit step at t = {t:g} {sc.time_unit} failed {retries} times "
                    f"(last dt = {dt:.3g}, {reason}); more retries: -seepage_max_retries, a "
                    f"smaller first step: -seepage_dt0, other solvers: -snes_type/-ksp_type/"
                    f"-pc_type")
            log.info("step rejected at t = %g (dt = %.3g, %s): cutting dt", t, dt, reason)
            dt *= scale
        h_new = self._x.getArray(readonly=True).copy()
        # book the boundary exchange of the step: end-of-step rates (backward Euler), or
        # theta end + (1 - theta) start (theta method)
        r = self._free_residual(h_new)
        V = self.p.volume
        new = self._rates_now(h_new)
        th = self.theta
        for key, name in (("boundary_in", "exchange"), ("flux_in", "flux")):
            rec.balance[key] += (th * new[name] + (1 - th) * old[name]) * dt
        rec.scheme_source += (th * new["scheme"] + (1 - th) * old["scheme"]) * dt
        rec.boundary_through += (th * new["through"] + (1 - th) * old["through"]) * dt
        rec.balance["runoff"] += (th * new["rejected"] + (1 - th) * old["rejected"]) * dt
        rec.balance["seepage_out"] += (th * new["seeping"] + (1 - th) * old["seeping"]) * dt
        for idx, _upper, key in pb.limits():
            act = idx[self.active[idx]]
            # a held particle stores what its free equation allows; the rest leaves
            # (r is the theta-scaled residual: times theta dt it is water)
            rec.balance[key] += comm.allreduce(float((-V[act] * r[act]).sum())) * th * dt
        old.update(new)
        if th < 1.0:
            self._old_rate = self._last_div + self._last_src
        # iteration-count control: grow when SNES converged easily, shrink when it
        # struggled (the hardest sweep of the step: a re-solve after the seepage face grew
        # is a new, easy, solve, not a harder one); an output-time clip does not carry over
        its_step = max(self.sweep_its_max, 1)
        clipped = not retries and dt < dt_wanted * (1 - 1e-12)
        if not clipped or its_step > self.easy:
            dt_wanted = dt
        factor = self.grow if its_step <= self.easy else max(self.cut, self.easy / its_step)
        steady = None
        if self.steady:
            # (_last_state: the state at h_new of the booking residual above)
            steady = steady_residual(comm, V, pb.counted, self._last_state.water,
                                     self.theta_old, dt, new, self._t_scale)
        nxt = dt_wanted * factor
        if self.terr.enabled:
            self.terr.accept(self.t_new, h_new)
            if est is not None and self.terr.control:  # (it may also grow a clipped step)
                nxt = min(nxt, self.terr.next_step(dt, est[0], est[2], clipped=clipped))
        # (clipped steps keep dt_wanted; no step is longer than the whole run)
        return h_new, self.t_new, min(nxt, float(times[-1])), {
            "rejected": rejected, "its": its_total, "lin": lin_total, "reason": reason,
            "grew": its_step <= self.easy, "steady": steady}
