"""The ``-seepage_*`` options of the implicit solver (:class:`sphpetsc.time.ImplicitSolver`).

Registered on import (``sphpetsc.app.options``: ``-help`` lists them, unknown ones are
refused); the solver reads them when it is built.
"""

from __future__ import annotations

import math

from ..app import options

__all__ = ["METHODS"]

#: nonlinear method -> (residual form, Jacobian)
METHODS = {"picard": ("h", "picard"), "modified-picard": ("mixed", "picard"),
           "newton": ("mixed", "newton")}

options.register("method", str, "newton", "", "nonlinear method of each implicit step "
                 "(Picard = h form, modified Picard = mixed form of Celia et al. 1990, Newton)",
                 choices=tuple(METHODS), applies="implicit")
options.register("form", str, None, "", "residual form (default: from -seepage_method)",
                 choices=("h", "mixed"), applies="implicit")
options.register("jacobian", str, None, "", "Jacobian (default: from -seepage_method)",
                 choices=("picard", "newton"), applies="implicit")
options.register("dt0", float, None, "T", "first time step (default: a tenth of the first "
                 "output time; 1e-3 of it with -seepage_rtol/-seepage_atol)", valid="> 0, finite", check=lambda v: 0 < v < math.inf,
                 applies="implicit")
options.register("dt_max", float, math.inf, "T", "largest time step", valid="> 0 (inf: none)",
                 check=lambda v: v > 0, applies="implicit")
options.register("dt_grow", float, 1.5, "1", "step growth factor after an easy step",
                 valid="1 <= value < inf", check=lambda v: 1 <= v < math.inf, applies="implicit")
options.register("dt_cut", float, 0.5, "1", "step cut factor after a failed step",
                 valid="0 < value < 1", check=lambda v: 0 < v < 1, applies="implicit")
options.register("easy_its", int, 6, "", "SNES iterations at or below which dt grows "
                 "(12 with -seepage_steady)",
                 valid=">= 1", check=lambda v: v >= 1, applies="implicit")
options.register("max_retries", int, 12, "", "cuts of one step before the run stops",
                 valid=">= 0", check=lambda v: v >= 0, applies="implicit")
options.register("dh_max", float, math.inf, "m", "reject a step whose largest head change "
                 "exceeds this (inf: off)", valid="> 0", check=lambda v: v > 0,
                 applies="implicit")
options.register("theta", float, 1.0, "1", "theta method: 1 backward Euler, 0.5 "
                 "Crank-Nicolson", valid="0.5 <= value <= 1", check=lambda v: 0.5 <= v <= 1,
                 applies="implicit")
options.register("dt_min", float, None, "T", "smallest time step before the run stops as "
                 "stalled (default: 1e-12 of the simulated time)", valid="> 0",
                 check=lambda v: 0 < v < math.inf, applies="implicit")
options.register("rtol", float, 1e-2, "1", "local time error of a step, relative to the head "
                 "range (sphpetsc.time.timeerror; 0 with -seepage_atol 0: no error control)",
                 valid=">= 0", check=lambda v: 0 <= v < math.inf, applies="implicit")
options.register("accuracy", float, None, "1", "global time error to aim for, relative to the "
                 "head range: sets -seepage_rtol from the integrator's measured law "
                 "(sphpetsc.time.timeerror.accuracy_rtol; docs/time-accuracy.md)",
                 valid="0 < value < 1", check=lambda v: 0 < v < 1, applies="implicit")
options.register("atol", float, 0.0, "m", "local time error of a step, absolute",
                 valid=">= 0", check=lambda v: 0 <= v < math.inf, applies="implicit")
options.register("steady", bool, False, "", "solve for the steady state by pseudo-transient "
                 "continuation from the scene's initial state instead of marching to the output "
                 "times (also -ts_type pseudo)", applies="implicit")
options.register("steady_tol", float, 1e-8, "1", "steady residual (storage rate over the "
                 "through-flow) at which -seepage_steady stops", valid="0 < value < 1",
                 check=lambda v: 0 < v < 1, applies="implicit")
options.register("active_set_its", int, 10, "", "re-solves of a step while a seepage face, "
                 "ponding or spring set changes", valid=">= 1", check=lambda v: v >= 1,
                 applies="implicit")
