"""Probes: values at fixed points, located once over all ranks, written as CSV."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .common import _agree, _as_mpi4py, _run_checked

__all__ = ["ProbeLocation", "ProbeWriter", "locate_probes", "nearest_values", "read_probes",
           "probe_header"]

@dataclass(frozen=True)
class ProbeLocation:
    """The particle nearest to each probe, found over all ranks.

    Attributes
    ----------
    local_index : ndarray
        (P,) index into this rank's owned arrays of the nearest particle, -1 if another rank
        owns it.
    gid : ndarray
        (P,) global id of the nearest particle (the same on every rank).
    distance : ndarray
        (P,) distance from the probe to that particle, in m.
    n_local : int
        Number of particles this rank owns (the length :meth:`values` expects).
    """

    local_index: np.ndarray
    gid: np.ndarray
    distance: np.ndarray
    n_local: int

    def values(self, comm: Any, local_values: ArrayLike) -> np.ndarray:
        """Values at the probes, on every rank (collective).

        Parameters
        ----------
        comm
            The communicator used by :func:`locate_probes`.
        local_values
            (m,) or (m, k) values over this rank's owned particles.

        Returns
        -------
        ndarray
            (P,) or (P, k) float64: each probe's value at its nearest particle.

        Notes
        -----
        Exactly one rank contributes each probe's value and the others add zeros, so the sum
        reduction returns it unchanged.
        """
        from mpi4py import MPI

        mpi_comm = _as_mpi4py(comm)
        values = np.asarray(local_values, dtype=np.float64)
        shapes = mpi_comm.allgather(values.shape[1:])
        problem = None
        if values.ndim not in (1, 2) or values.shape[0] != self.n_local:
            problem = f"values have shape {values.shape}; expected {self.n_local} rows"
        elif any(shape != shapes[0] for shape in shapes):
            problem = f"values have different trailing shapes on different ranks: {shapes}"
        _agree(mpi_comm, problem)
        out = np.zeros((self.local_index.size, *values.shape[1:]))
        mine = self.local_index >= 0
        out[mine] = values[self.local_index[mine]]
        mpi_comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
        return out


def locate_probes(
    comm: Any, points: ArrayLike, gid: ArrayLike, probe_points: ArrayLike
) -> ProbeLocation:
    """Find the globally nearest owned particle of each probe (collective).

    Parameters
    ----------
    comm
        mpi4py or petsc4py communicator.
    points
        (m, d) coordinates of this rank's owned particles.
    gid
        (m,) their global ids.
    probe_points
        (P, d) probe coordinates, the same on every rank.

    Returns
    -------
    ProbeLocation

    Notes
    -----
    Equidistant particles are resolved by the smallest global id, so the choice does not depend
    on the partition: a MINLOC over (distance, gid), done as a MIN of the distances followed by a
    MIN of the gids among the ranks that attain it.
    """
    from mpi4py import MPI
    from scipy.spatial import cKDTree

    mpi_comm = _as_mpi4py(comm)
    owned = np.asarray(points, dtype=np.float64)
    owned_gid = np.asarray(gid, dtype=np.int64)
    probes = np.atleast_2d(np.asarray(probe_points, dtype=np.float64))
    n_probes = probes.shape[0]
    local_distance = np.full(n_probes, np.inf)
    local_gid = np.full(n_probes, np.iinfo(np.int64).max)
    local_index = np.full(n_probes, -1, dtype=np.int64)
    problem = None
    if owned.shape[0] and (owned.ndim != 2 or owned.shape[1] != probes.shape[1]):
        problem = f"particles {owned.shape} and probes {probes.shape} differ in dimension"
    elif owned_gid.shape != owned.shape[:1]:
        problem = f"gid {owned_gid.shape} does not match points {owned.shape}"
    _agree(mpi_comm, problem)
    if owned.shape[0]:
        tree = cKDTree(owned)
        nearest, _ = tree.query(probes)
        for p, probe in enumerate(probes):
            # all particles at the nearest distance, with distances computed the same on every rank
            candidates = np.asarray(tree.query_ball_point(probe, nearest[p] * (1 + 1e-12) + 1e-300))
            distances = np.sqrt(((owned[candidates] - probe) ** 2).sum(axis=1))
            ties = candidates[distances == distances.min()]
            best = ties[np.argmin(owned_gid[ties])]
            local_distance[p], local_gid[p], local_index[p] = distances.min(), owned_gid[best], best
    distance = np.empty(n_probes)
    mpi_comm.Allreduce(local_distance, distance, op=MPI.MIN)
    candidate_gid = np.where(local_distance == distance, local_gid, np.iinfo(np.int64).max)
    nearest_gid = np.empty(n_probes, dtype=np.int64)
    mpi_comm.Allreduce(candidate_gid, nearest_gid, op=MPI.MIN)
    local_index = np.where(candidate_gid == nearest_gid, local_index, -1)
    return ProbeLocation(
        local_index=local_index, gid=nearest_gid, distance=distance, n_local=owned.shape[0]
    )


def nearest_values(
    comm: Any, points: ArrayLike, values: ArrayLike, probe_points: ArrayLike, *, gid: ArrayLike
) -> np.ndarray:
    """Values at the particles nearest to the probes, on every rank (collective).

    Parameters
    ----------
    comm
        mpi4py or petsc4py communicator.
    points
        (m, d) coordinates of this rank's owned particles.
    values
        (m,) or (m, k) values over them.
    probe_points
        (P, d) probe coordinates, the same on every rank.
    gid
        (m,) global ids of the owned particles (break ties between equidistant particles).

    Returns
    -------
    ndarray
        (P,) or (P, k) float64.
    """
    return locate_probes(comm, points, gid, probe_points).values(comm, values)


class ProbeWriter:
    """Record one quantity at fixed probe points as CSV rows ``time,<name1>,<name2>,...``.

    Probes take the value of their globally nearest particle (see :func:`locate_probes`), located
    once here since particles do not move. Rank 0 writes; each row is flushed to disk.

    Parameters
    ----------
    comm
        mpi4py or petsc4py communicator (collective constructor and :meth:`write`).
    path
        CSV file; replaced if it exists. Use one file per quantity, e.g. ``probes_H.csv``.
    names
        (P,) probe names: unique, no commas, quotes or line breaks.
    probe_points
        (P, d) probe coordinates in m.
    points
        (m, d) this rank's owned particle coordinates.
    gid
        (m,) their global ids.

    Attributes
    ----------
    location : ProbeLocation
        Nearest particle, its gid and its distance for each probe.
    """

    def __init__(
        self,
        comm: Any,
        path: str | os.PathLike[str],
        names: Sequence[str],
        probe_points: ArrayLike,
        *,
        points: ArrayLike,
        gid: ArrayLike,
        quantity: str | None = None,
        unit: str = "",
        time_unit: str | None = None,
        resume_after: float | None = None,
    ) -> None:
        self.comm = _as_mpi4py(comm)
        self.path = Path(path)
        self.names = tuple(names)
        problem = None
        if len(set(self.names)) != len(self.names) or not self.names:
            problem = f"probe names must be unique and non-empty: {self.names}"
        elif any(not n or set(n) & set(',"\r\n') for n in self.names):
            problem = f"probe names may not be empty or contain commas, quotes or newlines: {names}"
        elif np.atleast_2d(probe_points).shape[0] != len(self.names):
            problem = f"{len(self.names)} names for {np.atleast_2d(probe_points).shape[0]} probes"
        _agree(self.comm, problem)
        self.location = locate_probes(self.comm, points, gid, probe_points)

        self.header = probe_header(self.names, np.atleast_2d(probe_points), quantity=quantity,
                                   unit=unit, time_unit=time_unit)

        def start() -> None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if resume_after is not None and self.path.is_file():
                # a restart: keep the rows up to the restart time, drop any later ones
                lines = self.path.read_text(encoding="utf-8").splitlines()
                keep = [ln for ln in lines[1:]
                        if ln and float(ln.split(",", 1)[0]) <= resume_after * (1 + 1e-12)]
                self.path.write_text("\n".join([lines[0], *keep]) + "\n", encoding="utf-8")
                return
            self.path.write_text(",".join(self.header) + "\n", encoding="utf-8")

        _agree(self.comm, _run_checked(start) if self.comm.rank == 0 else None, OSError)

    def write(self, time: float, local_values: ArrayLike) -> np.ndarray:
        """Append the row for one time (collective).

        Parameters
        ----------
        time
            Output time (the case's time unit).
        local_values
            (m,) values of the recorded quantity over this rank's owned particles.

        Returns
        -------
        ndarray
            (P,) probe values (on every rank).
        """
        values = np.asarray(local_values)
        problem = None if values.ndim == 1 else f"probe values must be (m,), not {values.shape}"
        _agree(self.comm, problem)
        probe_values = self.location.values(self.comm, values)

        def append() -> None:
            with self.path.open("a", encoding="utf-8") as stream:
                stream.write(",".join(f"{v:.17g}" for v in (float(time), *probe_values)) + "\n")

        _agree(self.comm, _run_checked(append) if self.comm.rank == 0 else None, OSError)
        return probe_values


def probe_header(names: Sequence[str], points: np.ndarray, *, quantity: str | None = None,
                 unit: str = "", time_unit: str | None = None) -> list[str]:
    """CSV header: ``time [T]`` then ``<quantity> [unit] @ <name> (x=.. z=..)`` per probe.

    Without ``quantity`` the columns are the bare names (``time,<name1>,...``).
    """
    if quantity is None:
        return ["time", *names]
    axes = ("x", "z") if points.shape[1] == 2 else (("z",) if points.shape[1] == 1
                                                      else ("x", "y", "z"))
    u = f" [{unit}]" if unit else ""
    cols = [f"time [{time_unit}]" if time_unit else "time"]
    for name, pt in zip(names, points):
        where = " ".join(f"{a}={v:.6g}" for a, v in zip(axes, pt))
        cols.append(f"{quantity}{u} @ {name} ({where})")
    return cols


def _column_key(column: str) -> str:
    if column.startswith("time"):
        return "time"
    if " @ " in column:
        return column.split(" @ ", 1)[1].split(" (", 1)[0]
    return column


def read_probes(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a probe CSV written by :class:`ProbeWriter`.

    Returns
    -------
    dict
        ``"time"`` and each probe name -> (rows,) float64 array (the keys are the probe
        names also when the header carries the quantity, unit and location).
    """
    with Path(path).open(newline="", encoding="utf-8") as stream:
        rows = list(csv.reader(stream))
    header, data = rows[0], np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    return {_column_key(name): data[:, column] for column, name in enumerate(header)}


