"""How space is discretised: kernels, particles (DMSwarm), SPH operators and their Mats.

Submodules: :mod:`.kernels`, :mod:`.operators` (pair geometry and weights, serial calls),
:mod:`.conservative`, :mod:`.particles` (distributed particles and halo), :mod:`.assembly`
(the operators as PETSc Mats), :mod:`.generators` (lattice, random, Voronoi/Lloyd,
multi-resolution, boundary layers). Import them directly; this package imports nothing so
that PETSc is not initialised by ``import sphpetsc.sph``.
"""
