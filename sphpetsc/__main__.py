"""``python -m sphpetsc CASE.py ...``: see :mod:`sphpetsc.app.cli`."""

import os
import sys

from sphpetsc.app.cli import main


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
