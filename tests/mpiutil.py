"""Run a script under mpiexec from pytest (subprocess, timeout, OpenMPI root/oversubscribe)."""

import os
import shutil
import subprocess
import sys

import pytest

MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    "OMPI_MCA_rmaps_base_oversubscribe": "1",
    "OMP_NUM_THREADS": "1",
}


def mpirun(n: int, args: list[str], timeout: float = 300.0) -> subprocess.CompletedProcess:
    """``mpiexec -n n python -m mpi4py args...``; fails the test with the output on error."""
    exe = shutil.which("mpiexec")
    if exe is None:
        pytest.fail("mpiexec not found (make setup installs openmpi-bin)")
    env = dict(os.environ)
    env.update(MPI_ENV)
    cmd = [exe, "-n", str(n), sys.executable, "-m", "mpi4py", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc
