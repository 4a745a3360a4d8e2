"""sphpetsc: a PETSc-based SPH solver for transient seepage in porous media.

Implements and extends Lian, Bui, Nguyen, Tran & Haque, "A general SPH framework for transient
seepage flows through unsaturated porous media considering anisotropic diffusion",
CMAME 387 (2021) 114169.

Where things live (the folders show the architecture):

=================  ==========================================================================
``scene/``         what exists: Scene, geometry, materials, soils, boundary/initial conditions
``sph/``           how space is discretised: kernels, particles, operators, Mats, generators
``problem/``       the discretised problem: terms of eq. (57)/(72), boundary data
``time/``          how time advances: explicit leap-frog, implicit theta/SNES, make_solver
``io/``            what is written: HDF5/XDMF, probes, summary, the reader ``load``
``analysis/``      exact solutions and post-processing
``app/``           the command line, options, progress and summaries
=================  ==========================================================================

The common names are importable from here without importing PETSc first
(``sphpetsc.Scene``, ``sphpetsc.make_solver``, ``sphpetsc.load`` ...).
"""

from importlib import import_module

from . import _compat

__version__ = "0.1.0"

_compat.install()

_PUBLIC = {
    "Scene": "sphpetsc.scene", "PrescribedHead": "sphpetsc.scene", "Flux": "sphpetsc.scene",
    "SeepageFace": "sphpetsc.scene", "Spring": "sphpetsc.scene",
    "FreeDrainage": "sphpetsc.scene", "column": "sphpetsc.scene",
    "equilibrium": "sphpetsc.scene", "hydrostatic_below": "sphpetsc.scene",
    "constant": "sphpetsc.scene", "Material": "sphpetsc.scene.materials",
    "Domain": "sphpetsc.scene.geometry", "make_solver": "sphpetsc.time",
    "ExplicitSolver": "sphpetsc.time", "ImplicitSolver": "sphpetsc.time",
    "SeepageProblem": "sphpetsc.problem", "load": "sphpetsc.io",
    "InputError": "sphpetsc.errors", "SolverError": "sphpetsc.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name):
    if name in _PUBLIC:
        return getattr(import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'sphpetsc' has no attribute {name!r}")
