"""Run output: one HDF5 file and an XDMF index per run, probe CSVs, ``summary.json``, and a reader.

The layout is documented in ``docs/output.md``; the reader :func:`load` is a public contract used by
scripts outside the project.

Writing works on 1..N MPI ranks without gathering particles on one rank: every rank passes the
particles it owns, with their global ids, and writes them as a contiguous slab of each dataset at
the offset given by an exclusive scan of the local counts ("rank order"). The reader puts the rows
back into global-id order.

Notes
-----
Debian's h5py is serial, so by default the ranks take turns: a token goes from rank 0 to rank
``size - 1``; the holder opens the file in append mode, writes its slab and closes it. Rank 0 first
creates the datasets of the step, and the last rank commits it by appending its time to ``/times``.
A step is therefore visible to the reader only once every slab is on disk, and between two writes
the file is closed and valid, so a run that dies keeps its last good output. If h5py was built
with MPI (``h5py.get_config().mpi``), the same layout is written collectively with
``driver="mpio"``. Per-(step, field) datasets rather than one ``(T, N)`` array per field keep the
XDMF references plain (no HyperSlab, which meshio cannot read) and need no resizing of large
datasets.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import math
import os
import re
import sys
import time as _time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike

from . import __version__
from .errors import InputError

__all__ = [
    "HDF5_NAME",
    "SUMMARY_NAME",
    "XDMF_NAME",
    "ProbeLocation",
    "ProbeWriter",
    "RunOutput",
    "RunWriter",
    "load",
    "locate_probes",
    "nearest_values",
    "read_probes",
    "write_vtu",
]

logger = logging.getLogger(__name__)

HDF5_NAME = "run.h5"
"""Name of the HDF5 file inside the output directory."""
XDMF_NAME = "run.xdmf"
"""Name of the XDMF index (open this one in ParaView)."""
SUMMARY_NAME = "summary.json"
"""Name of the run summary, written by :meth:`RunWriter.close`."""

FORMAT_NAME = "sphpetsc-run"
FORMAT_VERSION = 1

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


# ----------------------------------------------------------------------------------------------
# XDMF
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Dataset:
    """An HDF5 dataset as the XDMF sees it: path, dtype and global shape."""

    path: str
    dtype: np.dtype
    shape: tuple[int, ...]


def _data_item(parent: ET.Element, dataset: _Dataset) -> None:
    number_type, _ = _XDMF_NUMBER_TYPES[dataset.dtype.kind]
    if dataset.dtype.itemsize == 1 and number_type != "Float":
        number_type = "Char" if number_type == "Int" else "UChar"
    item = ET.SubElement(
        parent,
        "DataItem",
        Dimensions=" ".join(str(n) for n in dataset.shape),
        NumberType=number_type,
        Precision=str(dataset.dtype.itemsize),
        Format="HDF",
    )
    item.text = f"{HDF5_NAME}:{dataset.path}"


def _attribute(grid: ET.Element, name: str, dataset: _Dataset) -> None:
    components = dataset.shape[1] if len(dataset.shape) == 2 else 1
    kinds = {1: "Scalar", 2: "Vector", 3: "Vector", 6: "Tensor6", 9: "Tensor"}
    kind = kinds.get(components, "Matrix")
    attribute = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center="Node")
    _data_item(attribute, dataset)


def _xdmf_text(
    *,
    n_particles: int,
    geometry: _Dataset,
    connectivity: _Dataset,
    static: Mapping[str, _Dataset],
    steps: Sequence[tuple[float, Mapping[str, _Dataset]]],
    time_unit: str,
) -> str:
    """XDMF 3 text: a temporal collection with one Polyvertex grid per output time."""
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    ET.SubElement(domain, "Information", Name="time_unit", Value=time_unit)
    collection = ET.SubElement(
        domain, "Grid", Name="particles", GridType="Collection", CollectionType="Temporal"
    )
    geometry_type = "XYZ" if geometry.shape[1] == 3 else "XY"
    for index, (time, fields) in enumerate(steps):
        grid = ET.SubElement(collection, "Grid", Name=f"step_{index:06d}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(time)))
        topology = ET.SubElement(
            grid,
            "Topology",
            TopologyType="Polyvertex",
            NumberOfElements=str(n_particles),
            NodesPerElement="1",
        )
        _data_item(topology, connectivity)
        _data_item(ET.SubElement(grid, "Geometry", GeometryType=geometry_type), geometry)
        for name, dataset in {**static, **fields}.items():
            _attribute(grid, name, dataset)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ----------------------------------------------------------------------------------------------
# RunWriter
# ----------------------------------------------------------------------------------------------
class RunWriter:
    """Write a run's particles and fields to one HDF5 file plus an XDMF index (collective).

    Every method is collective over ``comm``: all ranks call it, in the same order.

    Parameters
    ----------
    comm
        mpi4py (or petsc4py) communicator of the ranks that own particles.
    outdir
        Output directory; created if missing. An earlier run's ``run.h5``, ``run.xdmf`` and
        ``summary.json`` in it are replaced.
    gid
        (m,) global ids of this rank's owned particles; over all ranks a permutation of 0..N-1.
    points
        (m, d) coordinates in m, d in {1, 2, 3}.
    volumes
        (m,) particle volumes (m^d), positive.
    region
        (m,) integer region id of each particle.
    time_unit
        Unit of the times passed to :meth:`write` (the case's unit, e.g. ``"s"``, ``"h"``).
    extra_static
        Further per-particle arrays that do not change in time (e.g. soil id, boundary kind),
        stored under ``/particles/<name>``; read back with :meth:`RunOutput.static`.
    region_names
        Optional names of the region ids, recorded for the reader and ParaView users.

    Notes
    -----
    The particle partition is fixed for the writer's lifetime: every :meth:`write` takes arrays
    in the order of ``gid`` as given here; a repartitioned run needs a new writer. Offsets come
    from an allgather of the local counts (an exclusive scan, and ``/slab_offsets`` for the file).
    """

    def __init__(
        self,
        comm: Any,
        outdir: str | os.PathLike[str],
        *,
        gid: ArrayLike,
        points: ArrayLike,
        volumes: ArrayLike,
        region: ArrayLike,
        time_unit: str,
        extra_static: Mapping[str, ArrayLike] | None = None,
        region_names: Mapping[int, str] | None = None,
    ) -> None:
        if not isinstance(time_unit, str) or not time_unit:
            raise InputError(f"time_unit must be a non-empty string, got {time_unit!r}")
        self.comm = _as_mpi4py(comm)
        self.outdir = Path(outdir)
        self.h5_path = self.outdir / HDF5_NAME
        self.time_unit = time_unit
        self._region_names = {int(k): str(v) for k, v in (region_names or {}).items()}
        rank, size = self.comm.rank, self.comm.size

        static, problem, dim = self._check_static(gid, points, volumes, region, extra_static)
        dims = self.comm.allgather(dim)
        if problem is None and len(set(dims)) != 1:
            problem = f"points have d = {dims} on ranks 0..{size - 1}; all must agree"
        _agree(self.comm, problem)
        self.dim = dims[0]
        signatures = self.comm.allgather(_signature(static))
        if any(s != signatures[0] for s in signatures):
            problem = f"static arrays differ in dtype or shape between ranks: {signatures}"
        _agree(self.comm, problem if rank == 0 else None)

        self.n_local = static["gid"].shape[0]
        counts = self.comm.allgather(self.n_local)
        self.n_particles = sum(counts)
        self.offset = sum(counts[:rank])
        self._slab_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._check_gid(static["gid"])

        static["connectivity"] = (self.offset + np.arange(self.n_local, dtype=np.int64))[:, None]
        if self.dim == 1:
            static["points_xy"] = np.column_stack([static["points"], np.zeros(self.n_local)])
        self._static = static
        self._static_datasets = {
            name: _Dataset(f"/particles/{name}", a.dtype, (self.n_particles, *a.shape[1:]))
            for name, a in static.items()
        }
        self._steps: list[tuple[float, dict[str, _Dataset]]] = []
        self._output_seconds = 0.0
        self._closed = False
        self._mpio = bool(h5py.get_config().mpi) and size > 1

        with _output_event("SPHOutputCreate"):
            _agree(self.comm, _run_checked(self._prepare_directory) if rank == 0 else None, OSError)
            self._transaction("w", self._create_static, self._write_static_slab, lambda f: None)
            self._publish_xdmf()

    # -- validation ---------------------------------------------------------------------------
    @staticmethod
    def _check_static(
        gid: ArrayLike,
        points: ArrayLike,
        volumes: ArrayLike,
        region: ArrayLike,
        extra_static: Mapping[str, ArrayLike] | None,
    ) -> tuple[dict[str, np.ndarray], str | None, int | None]:
        """Local checks of the static arrays; returns (arrays, problem, d)."""
        point_array = np.ascontiguousarray(points, dtype=np.float64)
        if point_array.ndim != 2 or point_array.shape[1] not in (1, 2, 3):
            return {}, f"points must be (m, d) with d in 1..3, got shape {point_array.shape}", None
        m = point_array.shape[0]
        gid_array = np.asarray(gid)
        region_array = np.asarray(region)
        if gid_array.shape != (m,) or gid_array.dtype.kind not in "iu":
            return {}, f"gid must be ({m},) integers, got {gid_array.dtype} {gid_array.shape}", None
        if region_array.shape != (m,) or region_array.dtype.kind not in "iu":
            return {}, f"region must be ({m},) integers, got {region_array.shape}", None
        volume_array = np.ascontiguousarray(volumes, dtype=np.float64)
        if volume_array.shape != (m,) or not np.all(volume_array > 0):
            return {}, f"volumes must be ({m},) and positive, got shape {volume_array.shape}", None
        static = {
            "points": point_array,
            "gid": gid_array.astype(np.int64),
            "volume": volume_array,
            "region": region_array.astype(np.int32),
        }
        for name, value in (extra_static or {}).items():
            problem = _check_name(name, "static array")
            if problem is None and name in _RESERVED_STATIC:
                problem = f"static array name {name!r} is reserved ({', '.join(_RESERVED_STATIC)})"
            if problem is None:
                static[name], problem = _per_particle(name, value, m)
            if problem:
                return {}, problem, None
        return static, None, point_array.shape[1]

    def _check_gid(self, gid: np.ndarray) -> None:
        """Cheap collective check that gid looks like a permutation of 0..N-1.

        min, max, sum and local uniqueness; the reader checks the full permutation.
        """
        from mpi4py import MPI

        n = self.n_particles
        low = self.comm.allreduce(int(gid.min()) if gid.size else n, op=MPI.MIN)
        high = self.comm.allreduce(int(gid.max()) if gid.size else -1, op=MPI.MAX)
        total = self.comm.allreduce(int(gid.sum()), op=MPI.SUM)
        problem = None
        if n == 0:
            problem = "no particles on any rank"
        elif low != 0 or high != n - 1 or total != n * (n - 1) // 2:
            problem = f"gid is not a permutation of 0..{n - 1} (min {low}, max {high})"
        elif np.unique(gid).size != gid.size:
            problem = "gid has duplicates on this rank"
        _agree(self.comm, problem)

    # -- file transactions --------------------------------------------------------------------
    def _transaction(
        self,
        mode: str,
        create: Callable[[h5py.File], None],
        write_slab: Callable[[h5py.File], None],
        commit: Callable[[h5py.File], None],
    ) -> None:
        """Create datasets, write every rank's slab, then commit (collective).

        ``create`` and ``commit`` see only global metadata, so they may run on rank 0 / the last
        rank alone (serial h5py) or on all ranks (mpio, where HDF5 metadata calls are collective).
        """
        if self._mpio:
            with h5py.File(self.h5_path, mode, driver="mpio", comm=self.comm) as f:
                create(f)
                write_slab(f)
                commit(f)
            self.comm.Barrier()
            return
        rank, size = self.comm.rank, self.comm.size
        upstream_ok = self.comm.recv(source=rank - 1, tag=_TOKEN_TAG) if rank > 0 else True

        def take_turn() -> None:
            with h5py.File(self.h5_path, mode if rank == 0 else "a") as f:
                if rank == 0:
                    create(f)
                write_slab(f)
                if rank == size - 1:
                    commit(f)

        problem = _run_checked(take_turn) if upstream_ok else None
        if rank < size - 1:
            self.comm.send(upstream_ok and problem is None, dest=rank + 1, tag=_TOKEN_TAG)
        _agree(self.comm, problem, OSError)

    def _prepare_directory(self) -> None:
        self.outdir.mkdir(parents=True, exist_ok=True)
        for name in (SUMMARY_NAME, XDMF_NAME):
            (self.outdir / name).unlink(missing_ok=True)

    def _create_static(self, f: h5py.File) -> None:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["sphpetsc_version"] = __version__
        f.attrs["time_unit"] = self.time_unit
        f.attrs["n_particles"] = self.n_particles
        f.attrs["dim"] = self.dim
        f.attrs["n_ranks"] = self.comm.size
        f.attrs["region_names"] = json.dumps({str(k): v for k, v in self._region_names.items()})
        f.create_dataset("slab_offsets", data=self._slab_offsets)
        particles = f.create_group("particles")
        for name, dataset in self._static_datasets.items():
            particles.create_dataset(name, shape=dataset.shape, dtype=dataset.dtype)
        f.create_dataset("times", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,))
        f.create_group("steps")

    def _write_static_slab(self, f: h5py.File) -> None:
        if self.n_local:
            for name, array in self._static.items():
                f["particles"][name][self.offset : self.offset + self.n_local] = array

    def _publish_xdmf(self) -> None:
        """Rank 0 (re)writes the XDMF for the committed steps (collective for error handling)."""

        def publish() -> None:
            text = _xdmf_text(
                n_particles=self.n_particles,
                geometry=self._static_datasets["points_xy" if self.dim == 1 else "points"],
                connectivity=self._static_datasets["connectivity"],
                static={
                    name: d
                    for name, d in self._static_datasets.items()
                    if name not in ("points", "points_xy", "connectivity")
                },
                steps=self._steps,
                time_unit=self.time_unit,
            )
            _write_atomically(self.outdir / XDMF_NAME, text)

        _agree(self.comm, _run_checked(publish) if self.comm.rank == 0 else None, OSError)

    # -- public -------------------------------------------------------------------------------
    def write(self, time: float, fields: Mapping[str, ArrayLike]) -> None:
        """Append one output time (collective).

        Parameters
        ----------
        time
            Output time in ``time_unit``; strictly larger than the previous one, equal on all ranks.
        fields
            name -> (m,) or (m, k) array over this rank's owned particles, in the order of the
            ``gid`` given to the constructor; e.g. ``h``, ``H``, ``Sr``, ``k``, ``q`` and the
            boundary state. Names, dtypes and trailing shapes must agree across ranks.

        Notes
        -----
        On return the HDF5 file is closed and holds the new step, and the XDMF lists it.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.outdir} is closed")
        start = _time.perf_counter()
        t = float(time)
        arrays: dict[str, np.ndarray] = {}
        problem = None
        if not math.isfinite(t):
            problem = f"output time {time!r} is not finite"
        elif self._steps and t <= self._steps[-1][0]:
            problem = f"output time {t!r} is not after the previous one {self._steps[-1][0]!r}"
        elif not fields:
            problem = "no fields given"
        for name, value in fields.items():
            problem = problem or _check_name(name, "field")
            if problem is None:
                arrays[name], problem = _per_particle(name, value, self.n_local)
        _agree(self.comm, problem)
        reports = self.comm.allgather((t, _signature(arrays)))
        if any(report != reports[0] for report in reports):
            problem = f"ranks disagree on the output time or field names/dtypes/shapes: {reports}"
        _agree(self.comm, problem if self.comm.rank == 0 else None)

        index = len(self._steps)
        group = f"steps/{index:06d}"
        datasets = {
            name: _Dataset(f"/{group}/{name}", a.dtype, (self.n_particles, *a.shape[1:]))
            for name, a in sorted(arrays.items())
        }

        def create(f: h5py.File) -> None:
            step = f.create_group(group)
            step.attrs["time"] = t
            for name, dataset in datasets.items():
                step.create_dataset(name, shape=dataset.shape, dtype=dataset.dtype)

        def write_slab(f: h5py.File) -> None:
            if self.n_local:
                for name, array in arrays.items():
                    f[group][name][self.offset : self.offset + self.n_local] = array

        def commit(f: h5py.File) -> None:
            f["times"].resize((index + 1,))
            f["times"][index] = t

        with _output_event("SPHOutputWrite"):
            self._transaction("a", create, write_slab, commit)
            self._steps.append((t, datasets))
            self._publish_xdmf()
        self._output_seconds += _time.perf_counter() - start

    def close(self, summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Write ``summary.json`` and the final XDMF; the writer cannot be used afterwards.

        Parameters
        ----------
        summary
            The solver's run record (wall time, steps, rejected steps, nonlinear/linear
            iterations, water-balance error, active effects, ...). Only rank 0's dict is written.
            The writer adds ``time_unit``, ``n_particles``, ``dim``, ``n_ranks``, ``n_outputs``,
            ``output_times``, ``fields``, ``output_wall_time`` (s, max over ranks),
            ``sphpetsc_version``, ``files`` and, if petsc4py is in use, ``petsc_options``; a key
            the caller already set is kept, except that a different ``time_unit`` is an error.

        Returns
        -------
        dict
            The summary as written (on every rank, from that rank's ``summary``).
        """
        from mpi4py import MPI

        if self._closed:
            raise RuntimeError(f"RunWriter for {self.outdir} is already closed")
        record = dict(summary or {})
        problem = None
        if record.setdefault("time_unit", self.time_unit) != self.time_unit:
            problem = f"summary time_unit {record['time_unit']!r} != writer's {self.time_unit!r}"
        _agree(self.comm, problem if self.comm.rank == 0 else None)
        output_seconds = self.comm.allreduce(self._output_seconds, op=MPI.MAX)
        field_names = sorted({name for _, datasets in self._steps for name in datasets})
        additions: dict[str, Any] = {
            "n_particles": self.n_particles,
            "dim": self.dim,
            "n_ranks": self.comm.size,
            "n_outputs": len(self._steps),
            "output_times": [t for t, _ in self._steps],
            "fields": field_names,
            "output_wall_time": output_seconds,
            "sphpetsc_version": __version__,
            "files": {"hdf5": HDF5_NAME, "xdmf": XDMF_NAME},
        }
        petsc = sys.modules.get("petsc4py.PETSc")
        if petsc is not None:
            additions["petsc_options"] = {k: str(v) for k, v in petsc.Options().getAll().items()}
        for key, value in additions.items():
            record.setdefault(key, value)

        def publish() -> None:
            text = json.dumps(record, indent=2, sort_keys=True, default=_json_default)
            _write_atomically(self.outdir / SUMMARY_NAME, text + "\n")

        with _output_event("SPHOutputWrite"):
            self._publish_xdmf()
            _agree(self.comm, _run_checked(publish) if self.comm.rank == 0 else None, OSError)
        self._closed = True
        return record


# ----------------------------------------------------------------------------------------------
# reader
# ----------------------------------------------------------------------------------------------
class _LookupError(KeyError):
    """KeyError whose message prints without quotes."""

    def __str__(self) -> str:
        return str(self.args[0])


class RunOutput:
    """A run's output directory, read back in global-id order (serial, no MPI needed).

    Attributes
    ----------
    outdir : Path
        The output directory.
    times : ndarray
        (T,) output times, in ``time_unit``; only steps fully written are listed.
    points : ndarray
        (N, d) particle coordinates in m, row i is the particle with global id i.
    volumes : ndarray
        (N,) particle volumes.
    region : ndarray
        (N,) region ids.
    region_names : dict[int, str]
        Names of the region ids, if the run recorded them.
    time_unit : str
        Unit of ``times`` (also ``summary["time_unit"]`` once the run has closed).
    summary : dict
        Contents of ``summary.json``; ``{}`` if the run has not closed (crashed or still running).
    complete : bool
        True if ``summary.json`` exists, i.e. the writer was closed.
    field_names : tuple of str
        Names of the time-dependent fields (over all steps).
    static_names : tuple of str
        Names accepted by :meth:`static`.
    """

    def __init__(self, outdir: str | os.PathLike[str]) -> None:
        self.outdir = Path(outdir)
        self._h5_path = self.outdir / HDF5_NAME
        if not self._h5_path.is_file():
            raise FileNotFoundError(f"no {HDF5_NAME} in {self.outdir}: not a sphpetsc output dir")
        with h5py.File(self._h5_path, "r") as f:
            if f.attrs.get("format") != FORMAT_NAME:
                raise ValueError(f"{self._h5_path} is not a {FORMAT_NAME} file")
            if int(f.attrs["format_version"]) > FORMAT_VERSION:
                raise ValueError(
                    f"{self._h5_path} has format version {f.attrs['format_version']}; "
                    f"this sphpetsc reads up to {FORMAT_VERSION}"
                )
            gid = f["particles/gid"][...]
            self._order = np.argsort(gid, kind="stable")
            if not np.array_equal(gid[self._order], np.arange(gid.size)):
                raise ValueError(f"{self._h5_path}: /particles/gid is not a permutation of 0..N-1")
            self.time_unit = str(f.attrs["time_unit"])
            self.region_names = {
                int(k): v for k, v in json.loads(f.attrs.get("region_names", "{}")).items()
            }
            hidden = {"gid", "connectivity", "points_xy"}
            self._static = {
                name: f["particles"][name][...][self._order]
                for name in f["particles"]
                if name not in hidden
            }
            self.times = f["times"][...]
            self._step_fields = [tuple(f[f"steps/{i:06d}"]) for i in range(self.times.size)]
        self.points = self._static["points"]
        self.volumes = self._static["volume"]
        self.region = self._static["region"]
        self.static_names = tuple(self._static)
        self.field_names = tuple(dict.fromkeys(n for names in self._step_fields for n in names))
        summary_path = self.outdir / SUMMARY_NAME
        self.complete = summary_path.is_file()
        self.summary: dict[str, Any] = (
            json.loads(summary_path.read_text(encoding="utf-8")) if self.complete else {}
        )

    def __repr__(self) -> str:
        state = "complete" if self.complete else "incomplete (no summary.json)"
        return (
            f"RunOutput({str(self.outdir)!r}: {self.points.shape[0]} particles, d={self.dim}, "
            f"{self.times.size} times in {self.time_unit}, fields {list(self.field_names)}, "
            f"{state})"
        )

    @property
    def dim(self) -> int:
        """Spatial dimension d."""
        return self.points.shape[1]

    def time_index(self, time: float, *, rtol: float = 1e-9) -> int:
        """Index into :attr:`times` of an output time.

        Parameters
        ----------
        time
            One of :attr:`times`, matched to within ``rtol * max(|time|, max |times|)``.
        rtol
            Relative tolerance.

        Raises
        ------
        KeyError
            If no output time matches; the message lists the valid times.
        """
        if self.times.size:
            scale = max(abs(float(time)), float(np.max(np.abs(self.times))))
            distance = np.abs(self.times - float(time))
            index = int(np.argmin(distance))
            if distance[index] <= rtol * scale:
                return index
        raise _LookupError(
            f"time {time!r} is not an output time of {self.outdir}; "
            f"valid times ({self.time_unit}): {self.times.tolist()}"
        )

    def field(self, name: str, time: float, *, rtol: float = 1e-9) -> np.ndarray:
        """One field at one output time, in global-id order.

        Parameters
        ----------
        name
            Field name, e.g. ``"h"``, ``"H"``, ``"Sr"``, ``"k"``, ``"q"``.
        time
            One of :attr:`times` (see :meth:`time_index` for the tolerance).
        rtol
            Relative tolerance of the time match.

        Returns
        -------
        ndarray
            (N,) or (N, k) array; row i belongs to the particle with global id i.

        Raises
        ------
        KeyError
            Unknown time or name; the message lists the valid ones.
        """
        index = self.time_index(time, rtol=rtol)
        if name not in self._step_fields[index]:
            raise _LookupError(
                f"no field {name!r} at time {self.times[index]!r}; "
                f"valid names: {list(self._step_fields[index])}"
            )
        with h5py.File(self._h5_path, "r") as f:
            return f[f"steps/{index:06d}/{name}"][...][self._order]

    def static(self, name: str) -> np.ndarray:
        """A time-independent per-particle array (``points``, ``volume``, ``region``, extras).

        Raises
        ------
        KeyError
            Unknown name; the message lists the valid ones.
        """
        if name not in self._static:
            raise _LookupError(f"no static array {name!r}; valid names: {list(self._static)}")
        return self._static[name]


def load(outdir: str | os.PathLike[str]) -> RunOutput:
    """Open a run's output directory (serial; works while the run is still going or crashed).

    Parameters
    ----------
    outdir
        Directory given to :class:`RunWriter`.

    Returns
    -------
    RunOutput
        ``.times``, ``.points``, ``.volumes``, ``.region``, ``.summary``, ``.field(name, time)``.
    """
    return RunOutput(outdir)


# ----------------------------------------------------------------------------------------------
# probes
# ----------------------------------------------------------------------------------------------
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

        def start() -> None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(",".join(("time", *self.names)) + "\n", encoding="utf-8")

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


def read_probes(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a probe CSV written by :class:`ProbeWriter`.

    Returns
    -------
    dict
        ``"time"`` and each probe name -> (rows,) float64 array.
    """
    with Path(path).open(newline="", encoding="utf-8") as stream:
        rows = list(csv.reader(stream))
    header, data = rows[0], np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    return {name: data[:, column] for column, name in enumerate(header)}


def write_vtu(
    path: str | os.PathLike[str], points: ArrayLike, fields: Mapping[str, ArrayLike]
) -> None:
    """Write one snapshot as a VTU of vertices (serial convenience, e.g. from :func:`load`).

    Parameters
    ----------
    path
        Output ``.vtu`` file.
    points
        (N, d) coordinates, d in 1..3 (padded to 3D with zeros).
    fields
        name -> (N,) or (N, k) point data.
    """
    import meshio

    coordinates = np.asarray(points, dtype=np.float64)
    padded = np.zeros((coordinates.shape[0], 3))
    padded[:, : coordinates.shape[1]] = coordinates
    cells = [("vertex", np.arange(coordinates.shape[0], dtype=np.int64)[:, None])]
    point_data = {name: np.asarray(value) for name, value in fields.items()}
    meshio.Mesh(padded, cells, point_data=point_data).write(path, file_format="vtu")
