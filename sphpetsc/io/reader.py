"""Reading a run back: :func:`load` and :class:`RunOutput` (serial, no MPI needed)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike

from .common import (FORMAT_NAME, FORMAT_VERSION, HDF5_NAME, INTERRUPT_GROUP, RESTART_GROUP,
                     SUMMARY_NAME)

__all__ = ["RunOutput", "load", "write_vtu"]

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
            if f.attrs.get("row_order") == "gid":  # format 2: rows are in gid order
                self._order = slice(None)
                if not np.array_equal(gid, np.arange(gid.size)):
                    raise ValueError(f"{self._h5_path}: rows are not in global-id order")
            else:  # format 1: rank order, sorted here
                self._order = np.argsort(gid, kind="stable")
                if not np.array_equal(gid[self._order], np.arange(gid.size)):
                    raise ValueError(
                        f"{self._h5_path}: /particles/gid is not a permutation of 0..N-1")
            self.run_info = json.loads(f.attrs.get("run_info", "{}"))
            self.format_version = int(f.attrs["format_version"])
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
            self._step_fields = [tuple(n for n in f[f"steps/{i:06d}"] if n != RESTART_GROUP)
                                 for i in range(self.times.size)]
            self._units = {}
            for i in range(self.times.size):
                for n, ds in f[f"steps/{i:06d}"].items():
                    if n != RESTART_GROUP and "unit" in ds.attrs:
                        self._units.setdefault(n, str(ds.attrs["unit"]))
            self.restartable = [RESTART_GROUP in f[f"steps/{i:06d}"] for i in range(self.times.size)]
            self.interrupt_time = None
            g = f.get(INTERRUPT_GROUP)
            if g is not None and bool(g.attrs.get("complete", False)):
                self.interrupt_time = float(g.attrs["time"])
        self.points = self._static["points"]
        self.volumes = self._static["volume"]
        self.region = self._static["region"]
        self.static_names = tuple(self._static)
        self.field_names = tuple(dict.fromkeys(n for names in self._step_fields for n in names))
        summary_path = self.outdir / SUMMARY_NAME
        self.summary: dict[str, Any] = (
            json.loads(summary_path.read_text(encoding="utf-8")) if summary_path.is_file() else {}
        )
        #: "completed", "failed", "interrupted", or "running" (no summary yet: still running,
        #: or killed without a chance to write one)
        self.status = str(self.summary.get("status", "completed")) if self.summary else "running"
        self.complete = self.status == "completed"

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

    def unit(self, name: str) -> str:
        """Unit of a field or static array (``"m"``, ``"m/day"``, ``"1"``; "" if unrecorded)."""
        if name in self._units:
            return self._units[name]
        with h5py.File(self._h5_path, "r") as f:
            ds = f["particles"].get(name)
            return str(ds.attrs.get("unit", "")) if ds is not None else ""

    def restart_point(self, *, prefer_interrupt: bool = True) -> tuple[float, int | None]:
        """The latest state a run can continue from: (time, step index or None = interrupt).

        Raises
        ------
        ValueError
            If no output step carries restart data.
        """
        steps = [i for i, ok in enumerate(self.restartable) if ok]
        last = steps[-1] if steps else None
        if prefer_interrupt and self.interrupt_time is not None and (
                last is None or self.interrupt_time > self.times[last]):
            return self.interrupt_time, None
        if last is None:
            raise ValueError(f"{self.outdir} holds no restartable output step")
        return float(self.times[last]), last

    def restart_data(self, step: int | None, start: int = 0, stop: int | None = None
                     ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(solver state, per-particle arrays rows [start, stop)) of a restart point.

        ``step`` is an output step index, or None for the interrupt checkpoint. Rows are in
        global-id order (format 2 files only).
        """
        with h5py.File(self._h5_path, "r") as f:
            g = f[INTERRUPT_GROUP] if step is None else f[f"steps/{step:06d}/{RESTART_GROUP}"]
            state = json.loads(g.attrs["state"])
            arrays = {n: ds[start:stop] for n, ds in g.items()}
        return state, arrays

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
