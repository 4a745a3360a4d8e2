"""``python -m sphpetsc CASE.py ...``: see :mod:`sphpetsc.app.cli`."""

import os
import sys

#: Open MPI components a single process started without mpiexec (a "singleton") does not
#: need: its start-up probes the network transports and launches a helper daemon, 0.38-0.44 s
#: of MPI_Init on this machine against 0.08 s with these (issue 11: start-up dominates small
#: 1D runs). Set only for a singleton, only where the user has not set them (their
#: environment wins); other MPI implementations ignore OMPI_* variables.
SINGLETON_MCA = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_pml": "ob1",
                 "OMPI_MCA_btl": "self,vader", "OMPI_MCA_mtl": "^ofi", "OMPI_MCA_osc": "^ucx"}


def _singleton_start_up() -> None:
    launched = any(k in os.environ for k in ("OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK",
                                             "PMI_SIZE", "SLURM_STEP_ID"))
    if not launched and os.environ.get("SPHPETSC_MPI_DEFAULTS", "1") != "0":
        for key, value in SINGLETON_MCA.items():
            os.environ.setdefault(key, value)


if __name__ == "__main__":
    _singleton_start_up()

from sphpetsc.app.cli import main  # noqa: E402


def _exit(code: int) -> None:
    """Exit with ``code`` on every rank without an MPI_Abort.

    A non-zero code here is a decision all ranks made together (a refused input, a failed
    solve, an interrupt), so finalize PETSc and MPI and leave with that code; ``python -m
    mpi4py`` would otherwise turn any non-zero exit into an MPI_Abort of the whole job.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    if code:
        try:
            from petsc4py import PETSc

            PETSc._finalize()
            from mpi4py import MPI

            if MPI.Is_initialized() and not MPI.Is_finalized():
                MPI.Finalize()
        except Exception:  # pragma: no cover - best effort before a hard exit
            pass
        os._exit(code)
    sys.exit(0)


if __name__ == "__main__":
    _exit(main())
