"""Choose the time integrator at run time: explicit leap-frog or implicit backward Euler.

``-seepage_integrator explicit|implicit`` (or ``-ts_type beuler`` / ``cn`` for implicit backward Euler / Crank-Nicolson, ``-ts_type
euler|rk|ssp`` for PETSc's explicit integrators) picks the solver; the case file only says
which is its default. Options of each solver: :class:`sphpetsc.time.ExplicitSolver`,
:class:`sphpetsc.time.ImplicitSolver`.
"""

from __future__ import annotations

from petsc4py import PETSc

from ..errors import InputError
from ..scene.scene import Scene
from .explicit import ExplicitSolver
from .implicit import ImplicitSolver

__all__ = ["make_solver", "INTEGRATORS"]

INTEGRATORS = {"explicit": ExplicitSolver, "implicit": ImplicitSolver}
_IMPLICIT_TS = ("beuler", "cn", "theta")


def make_solver(scene: Scene, *, integrator: str = "explicit", **kw):
    """The solver for ``scene``; keyword options go to the solver (command line wins)."""
    opts = PETSc.Options()
    name = PETSc.Options("seepage_").getString("integrator", "")
    if not name:
        ts_type = opts.getString("ts_type", "")
        name = "implicit" if ts_type in _IMPLICIT_TS else (
            "explicit" if ts_type else integrator)
        if ts_type in _IMPLICIT_TS:
            del opts["ts_type"]  # the implicit solver steps itself (python TS not needed)
            if ts_type == "cn" and not opts.hasName("seepage_theta"):
                kw["theta"] = 0.5
    if name not in INTEGRATORS:
        raise InputError(f"unknown integrator {name!r}; valid: {', '.join(INTEGRATORS)}")
    cls = INTEGRATORS[name]
    if cls is ExplicitSolver:
        kw = {k: v for k, v in kw.items() if k not in ("method", "dt0", "dt_max")}
    else:
        kw = {k: v for k, v in kw.items() if k != "cfl"}
    return cls(scene, **kw)
