"""Module names of sphpetsc <= 0.1 (one flat folder), still importable.

Case files and scripts written against the flat layout (``from sphpetsc.seepage import
Scene``) keep working: a meta-path finder maps each old module name to its new home. A name
that moved as a whole is the new module itself; ``sphpetsc.seepage``, which was split, is a
module holding the public names of its parts. Nothing is imported until an old name is used.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

#: old name -> new module (moved whole) or tuple of modules (split)
MOVED = {
    "sphpetsc.geometry": "sphpetsc.scene.geometry",
    "sphpetsc.materials": "sphpetsc.scene.materials",
    "sphpetsc.soils": "sphpetsc.scene.soils",
    "sphpetsc.examples": "sphpetsc.scene.examples",
    "sphpetsc.kernels": "sphpetsc.sph.kernels",
    "sphpetsc.operators": "sphpetsc.sph.operators",
    "sphpetsc.conservative": "sphpetsc.sph.conservative",
    "sphpetsc.particles": "sphpetsc.sph.particles",
    "sphpetsc.assembly": "sphpetsc.sph.assembly",
    "sphpetsc.generators": "sphpetsc.sph.generators",
    "sphpetsc.implicit": "sphpetsc.time.implicit",
    "sphpetsc.solvers": "sphpetsc.time.select",
    "sphpetsc.analytic": "sphpetsc.analysis.analytic",
    "sphpetsc.postprocess": "sphpetsc.analysis.postprocess",
    "sphpetsc.seepage": ("sphpetsc.scene", "sphpetsc.problem", "sphpetsc.time",
                         "sphpetsc.io.recorder"),
}


class _Alias(importlib.abc.Loader):
    def __init__(self, target):
        self.target = target

    def create_module(self, spec):
        if isinstance(self.target, str):
            return importlib.import_module(self.target)
        return None  # a fresh module for a split one

    def exec_module(self, module):
        if isinstance(self.target, str):
            return
        names = []
        for new in self.target:
            mod = importlib.import_module(new)
            for name in getattr(mod, "__all__", ()):
                setattr(module, name, getattr(mod, name))
                names.append(name)
        module.__all__ = names


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(MOVED[fullname]))


def install():
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
