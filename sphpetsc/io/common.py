"""Helpers shared by the writers and readers of run output.

Run output: one HDF5 file and an XDMF index per run, probe CSVs, ``summary.json``, and a reader.

The layout is documented in ``docs/output.md``; the reader :func:`load` is a public contract used by
scripts outside the project.

Writing works on 1..N MPI ranks without gathering particles on one rank: every rank passes the
particles it owns, with their global ids; one exchange puts them into contiguous global-id blocks
and each rank writes its block (:mod:`sphpetsc.io.blocks`). Files are in global-id order whatever
the number of ranks that wrote them, which is what lets a run restart on another rank count.

Notes
-----
Debian's h5py is serial, so by default the ranks take turns: a token goes from rank 0 to rank
``size - 1``; the holder opens the file in append mode, writes its block and closes it. Rank 0 first
creates the datasets of the step, and the last rank commits it by appending its time to ``/times``.
A step is therefore visible to the reader only once every block is on disk, and between two writes
the file is closed and valid, so a run that dies keeps its last good output. If h5py was built
with MPI (``h5py.get_config().mpi``), the same layout is written collectively with
``driver="mpio"``. Per-(step, field) datasets rather than one ``(T, N)`` array per field keep the
XDMF references plain (no HyperSlab, which meshio cannot read) and need no resizing of large
datasets.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError

logger = logging.getLogger("sphpetsc.io")

HDF5_NAME = "run.h5"
"""Name of the HDF5 file inside the output directory."""
XDMF_NAME = "run.xdmf"
"""Name of the XDMF index (open this one in ParaView)."""
SUMMARY_NAME = "summary.json"
"""Name of the run summary, written by :meth:`RunWriter.close`."""

FORMAT_NAME = "sphpetsc-run"
#: 2: rows in global-id order (1: rank order with a gid permutation), units, restart data
FORMAT_VERSION = 2
#: per-step group holding what a restart needs (solver state attribute, per-particle arrays)
RESTART_GROUP = "_restart"
#: root group of the checkpoint written when a run is interrupted between output times
INTERRUPT_GROUP = "interrupt"

_NAME_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# /particles datasets the writer owns; extra static arrays may not use these names
_RESERVED_STATIC = ("points", "gid", "volume", "region", "connectivity", "points_xy")
_TOKEN_TAG = 7301
_XDMF_NUMBER_TYPES = {
    "f": ("Float", {4, 8}),
    "i": ("Int", {1, 2, 4, 8}),
    "u": ("UInt", {1, 2, 4, 8}),
}
_log_events: dict[str, Any] = {}


# ----------------------------------------------------------------------------------------------
# helpers shared by the writers
# ----------------------------------------------------------------------------------------------
def _as_mpi4py(comm: Any) -> Any:
    """Return an mpi4py communicator for an mpi4py or petsc4py communicator."""
    return comm.tompi4py() if hasattr(comm, "tompi4py") else comm


def _agree(comm: Any, problem: str | None, exc_type: type[Exception] = InputError) -> None:
    """Raise ``exc_type`` on every rank if any rank reports a problem (collective).

    Parameters
    ----------
    comm
        mpi4py communicator.
    problem
        This rank's error message, or None if all is well.
    exc_type
        Exception class raised on all ranks, with the messages of all failing ranks.
    """
    reports = comm.allgather(problem)
    failures = [f"rank {rank}: {message}" for rank, message in enumerate(reports) if message]
    if failures:
        raise exc_type("; ".join(failures))


def _run_checked(action: Callable[[], None]) -> str | None:
    """Run ``action`` and return its exception as a message (None on success)."""
    try:
        action()
    except Exception as exc:  # reported to all ranks by _agree
        logger.exception("output action failed")
        return f"{type(exc).__name__}: {exc}"
    return None


@contextlib.contextmanager
def _output_event(name: str) -> Iterator[None]:
    """Time a block as a PETSc log event if petsc4py is already in use (shows in -log_view)."""
    petsc = sys.modules.get("petsc4py.PETSc")
    if petsc is None:
        yield
        return
    if name not in _log_events:
        _log_events[name] = petsc.Log.Event(name)
    event = _log_events[name]
    event.begin()
    try:
        yield
    finally:
        event.end()


def _check_name(name: str, what: str) -> str | None:
    if not isinstance(name, str) or not _NAME_PATTERN.match(name):
        return f"{what} name {name!r} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)"
    return None


def _per_particle(name: str, value: ArrayLike, m: int) -> tuple[np.ndarray | None, str | None]:
    """Validate a per-particle array with ``m`` rows (1D or 2D, numeric; bool becomes uint8)."""
    array = np.ascontiguousarray(value)
    if array.dtype == np.bool_:
        array = array.astype(np.uint8)
    if array.dtype.kind not in _XDMF_NUMBER_TYPES:
        return None, f"{name!r} has dtype {array.dtype}; use a float, int or bool array"
    if array.dtype.itemsize not in _XDMF_NUMBER_TYPES[array.dtype.kind][1]:
        return None, f"{name!r} has unsupported dtype {array.dtype}"
    if array.ndim not in (1, 2) or array.shape[0] != m:
        return None, f"{name!r} has shape {array.shape}; expected ({m},) or ({m}, k) owned rows"
    return array, None


def _signature(arrays: Mapping[str, np.ndarray]) -> tuple[tuple[str, str, tuple[int, ...]], ...]:
    """Names, dtypes and trailing shapes: what must agree across ranks."""
    return tuple((name, a.dtype.str, a.shape[1:]) for name, a in sorted(arrays.items()))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (Path, os.PathLike)):
        return os.fspath(value)
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    raise TypeError(f"summary value of type {type(value).__name__} is not JSON serialisable")


def _write_atomically(path: Path, text: str) -> None:
    """Write a text file through a temporary file and a rename, so readers never see half."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


