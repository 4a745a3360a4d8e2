"""Command line: case options apart from PETSc options, -help, parallel run writes output."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mpiutil import mpirun

ROOT = Path(__file__).resolve().parents[1]
DEMO = str(ROOT / "cases" / "operators_demo.py")


def run(args, **kw):
    return subprocess.run([sys.executable, "-m", "sphpetsc", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT, **kw)


def test_help_shows_case_and_petsc_options():
    p = run([DEMO, "-help"])
    assert p.returncode == 0, p.stderr
    assert "--jitter" in p.stdout and "--kernel" in p.stdout  # case parameters
    assert "-log_view" in p.stdout or "-options_" in p.stdout  # PETSc's own help


def test_case_options_parsed_apart_from_petsc_options(tmp_path):
    p = run([DEMO, "--n", "24", "--kernel", "wendland", "-o", str(tmp_path),
             "-options_left", "-my_unused_petsc_option", "3"])
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["partition"]["particles"] == 24 * 24
    # PETSc saw (and reports unused) the option meant for it, not for the case
    assert "my_unused_petsc_option" in p.stdout + p.stderr


def test_bad_case_file_and_bad_value():
    assert run(["no_such_case.py"]).returncode != 0
    p = run([DEMO, "--kernel", "gaussian", "--n", "10"])
    assert p.returncode == 2 and "valid values are cubic | wendland" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.mpi
def test_demo_on_two_ranks(tmp_path):
    mpirun(2, ["-m", "sphpetsc", DEMO, "--n", "40", "-o", str(tmp_path)])
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["partition"]["ranks"] == 2
    errs = s["schemes"]
    # eq. (52) beats eq. (39) on the disordered set; consistent is exact for x^2 + y^2
    assert errs["lian2021"]["max_error"]["x2+y2"] < errs["espanol-revenga"]["max_error"]["x2+y2"]
    assert errs["consistent"]["max_error"]["x2+y2"] < 1e-8
