"""How time advances: the explicit leap-frog (eqs. 62-66) and implicit theta/SNES solvers.

:func:`make_solver` picks one from the options (``-seepage_integrator``, ``-ts_type``).
"""

from .explicit import ExplicitSolver
from .implicit import METHODS, ImplicitSolver
from .select import INTEGRATORS, make_solver

__all__ = ["ExplicitSolver", "ImplicitSolver", "METHODS", "INTEGRATORS", "make_solver"]
