"""What exists: the scene, its geometry, materials and soils, boundary and initial conditions.

Nothing here discretises or solves; :mod:`sphpetsc.problem` and :mod:`sphpetsc.time` do.
"""

from .box import box
from .column import column
from .conditions import (BOUNDARY_CONDITIONS, Flux, FreeDrainage, PrescribedHead, SeepageFace,
                         Spring)
from .generated import DomainScene, Lattice, MultiRes, Voronoi
from .initial import constant, equilibrium, hydrostatic_below
from .extrude import extrude
from .scene import Scene
from .selectors import above, below, everywhere, images, on, region, where

__all__ = ["Scene", "DomainScene", "Lattice", "Voronoi", "MultiRes", "PrescribedHead", "Flux",
           "SeepageFace", "Spring", "FreeDrainage", "column", "box", "extrude", "BOUNDARY_CONDITIONS", "equilibrium", "hydrostatic_below",
           "constant", "on", "images", "region", "below", "above", "where", "everywhere"]
