"""Shared pieces of the hard cases (``cases/hard_*.py``): not a case itself.

Project issue 5, deliverable 3 — hard cases stay numerically stable. Each hard case module
defines

* ``scene(**params) -> Scene`` and ``setup(integrator=..., method=..., **params)`` returning a
  solver through :func:`sphpetsc.time.make_solver`;
* ``TEST`` / ``FULL``: the parameters of the CI (short) and the bench (full) versions;
* ``INTEGRATORS``: the (integrator, method) pairs that make sense for the case;
* ``bounds(solver, params)``: the (lo, hi) the maximum/comparison principle allows for the
  pressure head of the final state (per particle arrays), or ``None`` where none holds;
* ``reference(params)``: a callable ``err(solver) -> float`` (the error vs an exact solution
  or a finer-dt run of the same case), and a string saying what it is.

:func:`evaluate` runs one case × integrator and measures what the tests assert and the bench
tabulates. :func:`forced_failure` runs the case with an oversized first step and a small
``-snes_max_it`` to show the implicit solver cutting dt.
"""

from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np
from petsc4py import PETSc

from sphpetsc.app.params import Param, parameters
from sphpetsc.scene.geometry import Interval
from sphpetsc.scene.materials import Material, skeleton_bulk_modulus, storage_coefficient
from sphpetsc.scene import Scene
from sphpetsc.scene.soils import from_name

__all__ = ["IMPLICIT", "ALL", "TABLE1", "table1_soil", "table1_material", "column_scene",
           "petsc_options", "run", "evaluate", "forced_failure"]

IMPLICIT = [("implicit", "picard"), ("implicit", "modified-picard"), ("implicit", "newton")]
ALL = [("explicit", None), *IMPLICIT]

#: Table 1 of the paper (van Genuchten–Mualem; k_sat in the example's unit).
TABLE1 = {
    "ex23": dict(S_sat=1.0, S_res=0.0625, g_a=3.383, g_n=1.3774, g_l=1.25),
    "ex4": dict(S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0),
    "ex5": dict(S_sat=1.0, S_res=0.02, g_a=0.224, g_n=2.286, g_l=0.0),
}
POROSITY = 0.36
#: Table 1 C_l from K_w = 2e6 kPa, K_s = E = 300 kPa (docs/soils.md): 2.093e-2 1/m.
C_TABLE1 = storage_coefficient(2.0e6, skeleton_bulk_modulus(300.0, 1.0 / 3.0), POROSITY)
#: Water compressibility only (K_s = inf): 1.766e-6 1/m — the "tiny" saturated storage.
C_WATER = storage_coefficient(2.0e6, np.inf, POROSITY)


#: case parameters shared by the hard cases (their setup() checks them on every call)
HARD_PARAMS = dict(
    integrator=Param("", "time integrator", choices=("explicit", "implicit")),
    method=Param("", "implicit nonlinear method", choices=("picard", "modified-picard", "newton")),
    dt0=Param("day", "first implicit step", gt=0, optional=True),
    dt_max=Param("day", "largest implicit step", gt=0, optional=True),
    cfl=Param("", "explicit C_CFL of eq. (66)", gt=0, lt=0.5),
    dx=Param("m", "particle spacing", gt=0, le=0.25),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    length=Param("m", "column length", gt=0),
    seed=Param("", "random seed", ge=0, integer=True),
)


def hard_parameters(**extra):
    """@parameters with :data:`HARD_PARAMS` plus the case's own, for the arguments it has."""
    import inspect

    def deco(setup):
        names = inspect.signature(setup).parameters
        specs = {k: v for k, v in {**HARD_PARAMS, **extra}.items() if k in names}
        return parameters(**specs)(setup)

    return deco


def table1_soil(example: str = "ex4", **override):
    return from_name("van_genuchten_mualem", **{**TABLE1[example], **override})


def table1_material(example="ex4", *, k_sat=1.0, dim=1, storage=C_TABLE1, k_unit="m/day",
                    soil=True, name="", **override) -> Material:
    return Material(soil=table1_soil(example, **override) if soil else None, k_sat=k_sat,
                    porosity=POROSITY, storage=storage, dim=dim, k_unit=k_unit,
                    name=name or f"Table 1 {example}")


def column_scene(*, length: float, dx: float, material: Material, initial, output_times,
                 name: str, layers: int = 3, top_layers: bool = True) -> Scene:
    """A 1D column 0 <= z <= length (particles every dx, the ends included) with ``layers``
    boundary-particle layers below (``bottom_layers``) and above (``top_layers``, unless
    ``top_layers=False``: then the top particle ends the column); the real
    end particles are the boundaries ``bottom`` and ``top``."""
    n = int(round(length / dx))
    z = dx * np.arange(-layers, n + (layers if top_layers else 0) + 1)
    eps = 1e-9 * dx
    sc = Scene(points=z[:, None], volumes=dx, h=1.3 * dx, name=name,
               domain=Interval(0.0, length),
               boundaries={"bottom_layers": z < -eps,
                           **({"top_layers": z > length + eps} if top_layers else {}),
                           "bottom": np.abs(z) < eps, "top": np.abs(z - length) < eps,
                           "soil": (z > -eps) & (z < length + eps)},
               initial=initial, output_times=np.asarray(output_times, float))
    sc.set_material(0, material)
    return sc


@contextmanager
def petsc_options(options: dict | None):
    """Set PETSc options for the duration of a block, then delete them (tests' isolation)."""
    opts = PETSc.Options()
    options = options or {}
    for k, v in options.items():
        opts[k] = v
    try:
        yield
    finally:
        for k in options:
            del opts[k]


def run(module, integrator: str, method: str | None, params: dict, options: dict | None = None):
    """Build the case's solver inside the options block and run it; returns (solver, summary)."""
    with petsc_options({"seepage_progress": "1e9", **(options or {})}):
        kw = dict(params)
        if method is not None:
            kw["method"] = method
        sim = module.setup(integrator=integrator, **kw)
        t0 = time.perf_counter()
        s = sim.run(None)
        s["wall_time"] = time.perf_counter() - t0
    return sim, s


def evaluate(module, integrator: str, method: str | None, params: dict, *, reference=None,
             options: dict | None = None) -> dict:
    """One case × integrator: run and measure (finite, bounds, balance, error vs reference)."""
    row = {"integrator": integrator if method is None else method}
    if integrator == "explicit":
        params = {k: v for k, v in params.items() if k not in ("dt0", "dt_max")}
    try:
        sim, s = run(module, integrator, method, params, options)
    except Exception as exc:  # a failing case is a result: report it, do not hide it
        row.update(ok_run=False, error_message=f"{type(exc).__name__}: {exc}")
        return row
    h = sim.h_final
    row.update(ok_run=True, steps=s["steps"], rejected=s.get("rejected_steps", 0),
               nonlinear=s.get("nonlinear_iterations"), linear=s.get("linear_iterations"),
               balance=s["water_balance_error"], wall=s["wall_time"],
               balance_discrete=s.get("water_balance_error_discrete"),
               finite=bool(np.isfinite(h).all()), summary=s)
    b = module.bounds(sim, params)
    if b is None:
        row["bound_violation"] = None
    else:
        lo, hi = b
        row["bound_violation"] = float(max(np.max(lo - h), np.max(h - hi), 0.0))
    extra = getattr(module, "diagnostics", None)
    if extra is not None:
        row.update(extra(sim, s, params))
    if reference is not None:
        row["error"] = float(reference(sim))
    row["solver"] = sim
    return row


def forced_failure(module, params: dict, *, method: str = "modified-picard"):
    """Oversized first dt (``module.FORCED_DT0``) and a small -snes_max_it
    (``module.FORCED_MAX_IT``, default 6; plus ``module.FORCED_OPTIONS``) for the whole run:
    the solver must cut dt."""
    opts = {"snes_max_it": str(getattr(module, "FORCED_MAX_IT", 6)),
            **getattr(module, "FORCED_OPTIONS", {})}
    return run(module, "implicit", method, {**params, "dt0": module.FORCED_DT0}, opts)
