"""What exists: the scene, its geometry, materials and soils, boundary and initial conditions.

Nothing here discretises or solves; :mod:`sphpetsc.problem` and :mod:`sphpetsc.time` do.
"""

from .conditions import BOUNDARY_CONDITIONS, Flux, PrescribedHead, SeepageFace, Spring
from .initial import constant, equilibrium, hydrostatic_below
from .scene import Scene

__all__ = ["Scene", "PrescribedHead", "Flux", "SeepageFace", "Spring", "BOUNDARY_CONDITIONS",
           "equilibrium", "hydrostatic_below", "constant"]
