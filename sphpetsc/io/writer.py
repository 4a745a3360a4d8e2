"""RunWriter: a run's particles and fields in one HDF5 file plus an XDMF index (collective).

Rows are stored in global-id order. Every rank hands over the particles it owns; one
``Alltoallv`` (:class:`~sphpetsc.io.blocks.BlockLayout`) puts them in contiguous global-id
blocks, and each rank writes its block. The file therefore does not depend on the number of
ranks that wrote it, and a run can be continued on any number of ranks (:meth:`RunWriter.resume`).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time as _time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike

from .. import __version__
from ..errors import InputError
from .blocks import BlockLayout
from .common import (
    FORMAT_NAME,
    FORMAT_VERSION,
    HDF5_NAME,
    INTERRUPT_GROUP,
    RESTART_GROUP,
    SUMMARY_NAME,
    XDMF_NAME,
    _RESERVED_STATIC,
    _TOKEN_TAG,
    _agree,
    _as_mpi4py,
    _check_name,
    _json_default,
    _output_event,
    _per_particle,
    _run_checked,
    _signature,
    _write_atomically,
)
from .xdmf import _Dataset, _xdmf_text

__all__ = ["RunWriter", "STATIC_UNITS"]

#: units of the static datasets (``volume`` is m^d)
STATIC_UNITS = {"points": "m", "gid": "1", "region": "1", "connectivity": "1", "points_xy": "m"}


class RunWriter:
    """Write a run's particles and fields to one HDF5 file plus an XDMF index (collective).

    Every method is collective over ``comm``: all ranks call it, in the same order.

    Parameters
    ----------
    comm
        mpi4py (or petsc4py) communicator of the ranks that own particles.
    outdir
        Output directory; created if missing. ``run.h5`` is created anew (an earlier one is
        replaced: guarding a directory that holds an earlier run is the caller's business, see
        :class:`sphpetsc.io.outdir.OutputDirectory`); ``run.xdmf`` and ``summary.json`` of an
        earlier run are removed, so a stale summary never describes this run.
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
    attributes
        Optional JSON-serialisable mapping stored as the root attribute ``run_info`` (the case
        file, its parameters, the solver options: what a restart checks).
    hdf5_driver
        ``"auto"``: collective MPI-IO writes when h5py was built with MPI and there is more than
        one rank, else the serial token scheme; ``"serial"`` / ``"mpio"`` force one.

    Notes
    -----
    The particle partition is fixed for the writer's lifetime: every :meth:`write` takes
    arrays in the order of ``gid`` as given here.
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
        attributes: Mapping[str, Any] | None = None,
        hdf5_driver: str = "auto",
        _resume_step: int | None = None,
    ) -> None:
        if not isinstance(time_unit, str) or not time_unit:
            raise InputError(f"time_unit must be a non-empty string, got {time_unit!r}")
        self.comm = _as_mpi4py(comm)
        self.outdir = Path(outdir)
        self.h5_path = self.outdir / HDF5_NAME
        self.time_unit = time_unit
        self._region_names = {int(k): str(v) for k, v in (region_names or {}).items()}
        self._attributes = dict(attributes or {})
        rank, size = self.comm.rank, self.comm.size

        static, problem, dim = self._check_static(gid, points, volumes, region, extra_static)
        dims = self.comm.allgather(dim)
        if problem is None and len({d for d in dims if d is not None}) > 1:
            problem = f"points have d = {dims} on ranks 0..{size - 1}; all must agree"
        _agree(self.comm, problem)
        known = [d for d in dims if d is not None]
        self.dim = known[0] if known else 1
        signatures = self.comm.allgather(_signature(static))
        if any(s != signatures[0] for s in signatures):
            problem = f"static arrays differ in dtype or shape between ranks: {signatures}"
        _agree(self.comm, problem if rank == 0 else None)

        self.n_local = static["gid"].shape[0]
        self.n_particles = self.comm.allreduce(self.n_local)
        self._check_gid(static["gid"])
        self.blocks = BlockLayout(self.comm, static["gid"], self.n_particles)
        self.offset, self.n_block = self.blocks.start, self.blocks.n_block
        self._slab_offsets = self.blocks.starts

        block = {name: self.blocks.to_blocks(a) for name, a in static.items()}
        block["gid"] = np.arange(self.blocks.start, self.blocks.stop, dtype=np.int64)
        block["connectivity"] = block["gid"][:, None].copy()
        if self.dim == 1:
            block["points_xy"] = np.column_stack([block["points"], np.zeros(self.n_block)])
        self._static = block
        self._static_datasets = {
            name: _Dataset(f"/particles/{name}", a.dtype, (self.n_particles, *a.shape[1:]))
            for name, a in block.items()
        }
        self._steps: list[tuple[float, dict[str, _Dataset]]] = []
        self._output_seconds = 0.0
        self._closed = False
        if hdf5_driver not in ("auto", "serial", "mpio"):
            raise InputError(f"hdf5_driver must be auto, serial or mpio, got {hdf5_driver!r}")
        have_mpi = bool(h5py.get_config().mpi)
        if hdf5_driver == "mpio" and not have_mpi and size > 1:
            raise InputError("hdf5_driver 'mpio' needs h5py built with MPI (Debian: "
                             "python3-h5py-mpi; pip: HDF5_MPI=ON pip install --no-binary=h5py "
                             "h5py)")
        #: collective writes through MPI-IO, or the serial token scheme
        self._mpio = have_mpi and size > 1 and hdf5_driver != "serial"

        with _output_event("SPHOutputCreate"):
            if _resume_step is None:
                _agree(self.comm, _run_checked(self._prepare_directory) if rank == 0 else None,
                       OSError)
                self._transaction("w", self._create_static, self._write_static_slab,
                                  lambda f: None)
            else:
                self._reopen(_resume_step)
            self._publish_xdmf()

    @classmethod
    def resume(cls, comm: Any, outdir: str | os.PathLike[str], *, step: int,
               **kw: Any) -> "RunWriter":
        """Continue writing an existing run after its output ``step`` (collective).

        The particles (``gid``, ``points``, ...; any partition) must be those of the file:
        their coordinates are compared exactly. Steps after ``step`` and an interrupt
        checkpoint are removed; later :meth:`write` calls append.
        """
        return cls(comm, outdir, _resume_step=int(step), **kw)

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
        if point_array.ndim == 1 and point_array.size == 0:
            point_array = point_array.reshape(0, 1)
        if point_array.ndim != 2 or point_array.shape[1] not in (1, 2, 3):
            return {}, f"points must be (m, d) with d in 1..3, got shape {point_array.shape}", None
        m = point_array.shape[0]
        gid_array = np.asarray(gid)
        region_array = np.asarray(region)
        if gid_array.shape != (m,) or (m and gid_array.dtype.kind not in "iu"):
            return {}, f"gid must be ({m},) integers, got {gid_array.dtype} {gid_array.shape}", None
        if region_array.shape != (m,) or (m and region_array.dtype.kind not in "iu"):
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
        return static, None, point_array.shape[1] if m else None

    def _check_gid(self, gid: np.ndarray) -> None:
        """Collective check that gid is a permutation of 0..N-1 (min, max, sum, uniqueness)."""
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
        """Create datasets, write every rank's block, then commit (collective).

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
        f.attrs["row_order"] = "gid"
        f.attrs["region_names"] = json.dumps({str(k): v for k, v in self._region_names.items()})
        f.attrs["run_info"] = json.dumps(self._attributes, default=_json_default)
        f.create_dataset("slab_offsets", data=self._slab_offsets)
        particles = f.create_group("particles")
        for name, dataset in self._static_datasets.items():
            ds = particles.create_dataset(name, shape=dataset.shape, dtype=dataset.dtype)
            ds.attrs["unit"] = STATIC_UNITS.get(name, f"m^{self.dim}" if name == "volume" else "")
        f.create_dataset("times", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,))
        f["times"].attrs["unit"] = self.time_unit
        f.create_group("steps")

    def _write_static_slab(self, f: h5py.File) -> None:
        if self.n_block:
            for name, array in self._static.items():
                f["particles"][name][self.offset : self.offset + self.n_block] = array

    def _reopen(self, step: int) -> None:
        """Resume: check the file's particles, drop steps after ``step``, rebuild the index."""
        problem = None
        steps: list[tuple[float, dict[str, _Dataset]]] = []
        try:
            with h5py.File(self.h5_path, "r") as f:
                n, dim = int(f.attrs["n_particles"]), int(f.attrs["dim"])
                if n != self.n_particles or dim != self.dim:
                    problem = (f"{self.h5_path} holds {n} particles in {dim}D; this scene has "
                               f"{self.n_particles} in {self.dim}D")
                elif f.attrs.get("row_order") != "gid":
                    problem = f"{self.h5_path} predates restartable output (format 1)"
                else:
                    pts = f["particles/points"][self.offset: self.offset + self.n_block]
                    if not np.array_equal(pts, self._static["points"]):
                        problem = (f"the particles of this scene differ from those of "
                                   f"{self.h5_path} (same case parameters?)")
                    times = f["times"][...]
                    if step >= times.size:
                        problem = f"{self.h5_path} has no output step {step}"
                    for k in range(min(step + 1, times.size)):
                        group = f[f"steps/{k:06d}"]
                        steps.append((float(times[k]), {
                            name: _Dataset(f"/steps/{k:06d}/{name}", ds.dtype, ds.shape)
                            for name, ds in sorted(group.items()) if name != RESTART_GROUP}))
        except (OSError, KeyError) as exc:
            problem = f"cannot resume {self.h5_path}: {exc}"
        _agree(self.comm, problem)
        self._steps = steps

        def truncate() -> None:
            with h5py.File(self.h5_path, "a") as f:
                for name in list(f["steps"]):
                    if int(name) > step:
                        del f["steps"][name]
                if INTERRUPT_GROUP in f:
                    del f[INTERRUPT_GROUP]
                f["times"].resize((step + 1,))

        _agree(self.comm, _run_checked(truncate) if self.comm.rank == 0 else None, OSError)
        self.comm.Barrier()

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

    def _blocks_of(self, fields: Mapping[str, ArrayLike], what: str) -> dict[str, np.ndarray]:
        """Validate owned-order arrays (collective) and move them to gid blocks."""
        arrays: dict[str, np.ndarray] = {}
        problem = None
        for name, value in fields.items():
            problem = problem or _check_name(name, what)
            if problem is None:
                arrays[name], problem = _per_particle(name, value, self.n_local)
        _agree(self.comm, problem)
        signatures = self.comm.allgather(_signature(arrays))
        if any(s != signatures[0] for s in signatures):
            problem = f"ranks disagree on the {what} names/dtypes/shapes: {signatures}"
        _agree(self.comm, problem if self.comm.rank == 0 else None)
        return {name: self.blocks.to_blocks(a) for name, a in sorted(arrays.items())}

    # -- public -------------------------------------------------------------------------------
    def write(
        self,
        time: float,
        fields: Mapping[str, ArrayLike],
        *,
        units: Mapping[str, str] | None = None,
        restart: tuple[Mapping[str, Any], Mapping[str, ArrayLike]] | None = None,
    ) -> None:
        """Append one output time (collective).

        Parameters
        ----------
        time
            Output time in ``time_unit``; strictly larger than the previous one, equal on all ranks.
        fields
            name -> (m,) or (m, k) array over this rank's owned particles, in the order of the
            ``gid`` given to the constructor; e.g. ``h``, ``H``, ``Sr``, ``k``, ``q`` and the
            boundary state. Names, dtypes and trailing shapes must agree across ranks.
        units
            name -> unit string, stored as the dataset attribute ``unit``.
        restart
            ``(state, arrays)``: the solver state needed to continue from this time (JSON
            attribute) and per-particle arrays, stored under ``steps/<k>/_restart`` (not shown
            in the XDMF).

        Notes
        -----
        On return the HDF5 file is closed and holds the new step, and the XDMF lists it.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.outdir} is closed")
        start = _time.perf_counter()
        t = float(time)
        problem = None
        if not math.isfinite(t):
            problem = f"output time {time!r} is not finite"
        elif self._steps and t <= self._steps[-1][0]:
            problem = f"output time {t!r} is not after the previous one {self._steps[-1][0]!r}"
        elif not fields:
            problem = "no fields given"
        _agree(self.comm, problem)
        times = self.comm.allgather(t)
        _agree(self.comm, f"ranks disagree on the output time: {times}"
               if any(x != times[0] for x in times) and self.comm.rank == 0 else None)
        arrays = self._blocks_of(fields, "field")
        state_json, restart_arrays = None, {}
        if restart is not None:
            # rank 0's state on every rank: HDF5 metadata written through MPI-IO must be
            # identical everywhere (a per-rank wall time of another length hung H5Fclose)
            state_json = self.comm.bcast(json.dumps(restart[0], default=_json_default), root=0)
            restart_arrays = self._blocks_of(restart[1], "restart array")
        units = self.comm.bcast(dict(units or {}), root=0)

        index = len(self._steps)
        group = f"steps/{index:06d}"
        datasets = {
            name: _Dataset(f"/{group}/{name}", a.dtype, (self.n_particles, *a.shape[1:]))
            for name, a in arrays.items()
        }

        def create(f: h5py.File) -> None:
            step = f.create_group(group)
            step.attrs["time"] = t
            for name, dataset in datasets.items():
                ds = step.create_dataset(name, shape=dataset.shape, dtype=dataset.dtype)
                if name in units:
                    ds.attrs["unit"] = units[name]
            if state_json is not None:
                r = step.create_group(RESTART_GROUP)
                r.attrs["state"] = state_json
                for name, a in restart_arrays.items():
                    r.create_dataset(name, shape=(self.n_particles, *a.shape[1:]), dtype=a.dtype)

        def write_slab(f: h5py.File) -> None:
            if self.n_block:
                sl = slice(self.offset, self.offset + self.n_block)
                for name, array in arrays.items():
                    f[group][name][sl] = array
                for name, array in restart_arrays.items():
                    f[group][RESTART_GROUP][name][sl] = array

        def commit(f: h5py.File) -> None:
            f["times"].resize((index + 1,))
            f["times"][index] = t
            if INTERRUPT_GROUP in f:  # a later regular output supersedes an interrupt
                del f[INTERRUPT_GROUP]

        with _output_event("SPHOutputWrite"):
            self._transaction("a", create, write_slab, commit)
            self._steps.append((t, datasets))
            self._publish_xdmf()
        self._output_seconds += _time.perf_counter() - start

    def write_interrupt(self, time: float, state: Mapping[str, Any],
                        arrays: Mapping[str, ArrayLike]) -> None:
        """Store a checkpoint at a time that is not an output time (collective).

        Written when a run is interrupted (SIGINT/SIGTERM): the group ``/interrupt`` holds the
        time, the solver state and its per-particle arrays; a restart prefers it to the last
        output step when it is later. The next regular output removes it.
        """
        t = self.comm.bcast(float(time), root=0)
        state_json = self.comm.bcast(json.dumps(state, default=_json_default), root=0)
        blocks = self._blocks_of(arrays, "restart array")

        def create(f: h5py.File) -> None:
            if INTERRUPT_GROUP in f:
                del f[INTERRUPT_GROUP]
            g = f.create_group(INTERRUPT_GROUP)
            g.attrs["time"] = t
            g.attrs["state"] = state_json
            g.attrs["complete"] = False
            for name, a in blocks.items():
                g.create_dataset(name, shape=(self.n_particles, *a.shape[1:]), dtype=a.dtype)

        def write_slab(f: h5py.File) -> None:
            if self.n_block:
                for name, a in blocks.items():
                    f[INTERRUPT_GROUP][name][self.offset: self.offset + self.n_block] = a

        def commit(f: h5py.File) -> None:
            f[INTERRUPT_GROUP].attrs["complete"] = True

        with _output_event("SPHOutputWrite"):
            self._transaction("a", create, write_slab, commit)

    def close(self, summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Write ``summary.json`` and the final XDMF; the writer cannot be used afterwards.

        Parameters
        ----------
        summary
            The solver's run record (wall time, steps, rejected steps, nonlinear/linear
            iterations, water-balance error, active effects, ``status``...). Only rank 0's dict
            is written. The writer adds ``time_unit``, ``n_particles``, ``dim``, ``n_ranks``,
            ``n_outputs``, ``output_times``, ``fields``, ``output_wall_time`` (s, max over
            ranks), ``sphpetsc_version``, ``files``, ``status`` (``"completed"`` unless the
            caller set it) and, if petsc4py is in use, ``petsc_options``; a key the caller
            already set is kept, except that a different ``time_unit`` is an error.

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
            "status": "completed",
            "n_particles": self.n_particles,
            "dim": self.dim,
            "n_ranks": self.comm.size,
            "n_outputs": len(self._steps),
            "output_times": [t for t, _ in self._steps],
            "fields": field_names,
            "output_wall_time": output_seconds,
            "sphpetsc_version": __version__,
            "files": {"hdf5": HDF5_NAME, "xdmf": XDMF_NAME},
            "hdf5_writes": "mpio" if self._mpio else "serial",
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
