"""sphpetsc: a PETSc-based SPH solver for transient seepage in porous media.

Implements and extends Lian, Bui, Nguyen, Tran & Haque, "A general SPH framework for transient
seepage flows through unsaturated porous media considering anisotropic diffusion",
CMAME 387 (2021) 114169.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
