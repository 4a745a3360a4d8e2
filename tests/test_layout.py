"""The package layout: folders show the architecture, old import paths keep working."""

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "sphpetsc"

OLD_NAMES = {
    "sphpetsc.seepage": ["Scene", "PrescribedHead", "Flux", "SeepageFace", "Spring",
                         "SeepageProblem", "ExplicitSolver", "equilibrium", "constant"],
    "sphpetsc.solvers": ["make_solver"],
    "sphpetsc.implicit": ["ImplicitSolver"],
    "sphpetsc.generators": ["generate", "ParticleSet", "add_boundary_layers"],
    "sphpetsc.geometry": ["Domain"],
    "sphpetsc.materials": ["Material", "permeability_tensor"],
    "sphpetsc.soils": ["from_name"],
    "sphpetsc.operators": ["second_derivatives"],
    "sphpetsc.assembly": ["SPHOperators"],
    "sphpetsc.particles": ["DistributedParticles"],
    "sphpetsc.examples": ["example1_column"],
    "sphpetsc.analytic": ["gardner_steady_state"],
    "sphpetsc.postprocess": ["phreatic_line"],
    "sphpetsc.io": ["load", "RunWriter"],
}


@pytest.mark.parametrize("old", sorted(OLD_NAMES))
def test_old_import_paths_still_work(old):
    mod = importlib.import_module(old)
    for name in OLD_NAMES[old]:
        assert hasattr(mod, name), f"{old}.{name}"


def test_no_module_needs_a_thousand_lines():
    sizes = {p.relative_to(PKG): len(p.read_text().splitlines()) for p in PKG.rglob("*.py")}
    assert max(sizes.values()) < 1000, sorted(sizes.items(), key=lambda kv: -kv[1])[:3]


def test_importing_the_package_does_not_initialise_petsc():
    # the command line must call petsc4py.init(argv) before PETSc is imported
    code = ("import sys, sphpetsc, sphpetsc.scene, sphpetsc.io, sphpetsc.sph.generators; "
            "print('petsc4py.PETSc' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
