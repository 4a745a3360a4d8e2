"""Outputs, water balance, checkpoints and the end of a run, shared by the solvers (collective).

A :class:`RunRecorder` owns everything a run writes: it claims the output directory
(:class:`~sphpetsc.io.outdir.OutputDirectory`), writes the initial state and every output time
(fields with units, probes, the balance record) together with what a restart needs, writes an
interrupt checkpoint on request, and closes the run: ``summary.json`` with its ``status``
(``completed``, ``failed``, ``interrupted``), the end-of-run water-balance check, and the lock
released. :func:`read_restart` reads a restart point back on any number of ranks.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from petsc4py import PETSc

from ..errors import InputError

if TYPE_CHECKING:
    from ..problem.problem import SeepageProblem

__all__ = ["RunRecorder", "RestartPoint", "read_restart", "PROBES_NAME"]

log = logging.getLogger(__name__)

_EV_OUTPUT = PETSc.Log.Event("seepage_output")

PROBES_NAME = "probes.csv"


@dataclass
class RestartPoint:
    """Where a run continues: its directory, time, output step (None: interrupt checkpoint),
    the saved state (recorder and solver) and the per-particle arrays in owned order."""

    outdir: Path
    time: float
    step: int | None
    state: dict
    arrays: dict


def read_restart(pb: "SeepageProblem", outdir) -> RestartPoint:
    """Read the latest restart point of the run in ``outdir`` for these particles (collective).

    Each rank reads one contiguous global-id block and the blocks are moved to the owners, so
    the number of ranks may differ from the run that wrote it.
    """
    from .blocks import BlockLayout
    from .reader import RunOutput

    comm = pb.comm
    problem, info = None, None
    try:
        out = RunOutput(outdir)
        t, step = out.restart_point()
        if out.points.shape[0] != pb.p.n_global:
            problem = (f"{outdir} holds {out.points.shape[0]} particles, this scene "
                       f"{pb.p.n_global}: not the same case (or not the same parameters)")
        info = (t, step, out.run_info)
    except (OSError, ValueError, KeyError) as exc:
        problem = f"cannot restart from {outdir}: {exc}"
    problems = comm.allgather(problem)
    if any(problems):
        raise InputError(next(p for p in problems if p))
    t, step, run_info = info
    layout = BlockLayout(comm, pb.p.gid, pb.p.n_global)
    state, block = out.restart_data(step, layout.start, layout.stop)
    arrays = {name: layout.from_blocks(a) for name, a in block.items()}
    return RestartPoint(Path(outdir), float(t), step, {**state, "run_info": run_info}, arrays)


class RunRecorder:
    """Outputs (HDF5/XDMF, probes), the water balance and checkpoints of one run.

    Parameters
    ----------
    pb
        The problem.
    outdir
        Output directory, or None (nothing written; the balance is still recorded).
    h0
        The initial pressure head (owned particles); its storage is the balance's origin.
    overwrite
        Replace an earlier run in ``outdir`` (kept in ``previous/`` until this one completes).
    resume
        A :class:`RestartPoint`: continue writing its run.
    run_info
        What the restart checks (case, parameters, options), stored in ``run.h5``.
    """

    KEYS = ("boundary_in", "flux_in", "runoff", "seepage_out", "spring_out")

    def __init__(self, pb: SeepageProblem, outdir, h0: np.ndarray, *, overwrite: bool = False,
                 resume: RestartPoint | None = None, run_info: dict | None = None):
        from .outdir import OutputDirectory
        from .probes import ProbeWriter
        from .writer import RunWriter

        self.pb = pb
        sc, p = pb.scene, pb.p
        self.balance = {k: 0.0 for k in self.KEYS}
        #: water exchanged through prescribed heads in both directions (the sum of the
        #: magnitudes of the pair fluxes): the scale of the balance when in- and outflow
        #: through prescribed heads cancel (steady flow between two reservoirs)
        self.boundary_through = 0.0
        #: water moved inside the domain between records, summed per particle
        #: (sum over records of sum_i V_i |theta_i - theta_i,prev|): the scale of the balance
        #: of a closed domain, in which water redistributes but the net exchange is zero
        self.redistributed = 0.0
        #: booked by the implicit solver (None: not measured)
        self.scheme_source = None
        self.storage0 = pb.storage(h0)
        self._water_prev = self._water(h0)
        self.records: list[dict] = []
        self.writer = self.probes = self.directory = None
        self.outdir = Path(outdir) if outdir is not None else None
        self.run_info = dict(run_info or {})
        if resume is not None:
            rs = resume.state["recorder"]
            self.balance = dict(rs["balance"])
            self.boundary_through = float(rs.get("boundary_through", 0.0))
            self.redistributed = float(rs.get("redistributed", 0.0))
            self.scheme_source = rs["scheme_source"]
            self.storage0 = rs["storage0"]
            self.records = list(rs["records"])
        if outdir is None:
            return
        self.directory = OutputDirectory(pb.comm, outdir, overwrite=overwrite,
                                         resume=resume is not None)
        try:
            from ..app import options

            static = dict(gid=p.gid, points=p.x, volumes=p.volume, region=p.region,
                          time_unit=sc.time_unit, attributes=self.run_info,
                          hdf5_driver=options.get("hdf5"),
                          extra_static={"free_surface": pb.free_surface.astype(np.int8),
                                        "prescribed": ((pb.fixed & ~pb.mirror) | pb.reflect).astype(np.int8)},
                          region_names={int(k): str(v) for k, v in sc.region_names.items()})
            if resume is None:
                self.writer = RunWriter(pb.comm, outdir, **static)
            else:
                last = self._last_step_at_or_before(resume)
                self.writer = RunWriter.resume(pb.comm, outdir, step=last, **static)
            if sc.probes:
                self.probes = ProbeWriter(
                    pb.comm, Path(outdir) / PROBES_NAME, list(sc.probes),
                    np.array(list(sc.probes.values())), points=p.x, gid=p.gid, quantity="h",
                    unit="m", time_unit=sc.time_unit,
                    resume_after=None if resume is None else resume.time)
        except BaseException:
            self.directory.release(completed=False)
            raise

    @staticmethod
    def _last_step_at_or_before(resume: RestartPoint) -> int:
        if resume.step is not None:
            return resume.step
        return int(resume.state["recorder"]["last_step"])

    # ------------------------------------------------------------------------------------
    def units(self) -> dict:
        """Units of the output fields (T: the case's time unit)."""
        T = self.pb.scene.time_unit
        return {"h": "m", "H": "m", "Sr": "1", "k": f"m/{T}", "q": f"m/{T}",
                "free_surface": "1"}

    def _state(self, t: float, h: np.ndarray, solver: tuple[dict, dict]) -> tuple[dict, dict]:
        state = {"time": t, "recorder": {
            "balance": dict(self.balance), "scheme_source": self.scheme_source,
            "boundary_through": self.boundary_through,
            "redistributed": self.redistributed,
            "storage0": self.storage0, "records": list(self.records),
            "last_step": len(self.writer._steps) - 1 if self.writer is not None else -1},
            "solver": solver[0]}
        arrays = {"h": h.copy(), **solver[1]}
        return state, arrays

    def output(self, t: float, h: np.ndarray, solver: tuple[dict, dict] | None = None):
        """Record the balance at t and write the fields, probes and restart data (collective)."""
        pb = self.pb
        st = self._balance_record(t, h)
        if self.writer is not None:
            with _EV_OUTPUT:
                restart = None
                if solver is not None:
                    # the step about to be written is the last complete one at restart
                    state, arrays = self._state(t, h, solver)
                    state["recorder"]["last_step"] = len(self.writer._steps)
                    restart = (state, arrays)
                self.writer.write(t, {"h": h.copy(), "H": st.H, "Sr": st.Sr,
                                      "k": st.kr * pb.kmax_sat, "q": pb.discharge(st)},
                                  units=self.units(), restart=restart)
                if self.probes is not None:
                    self.probes.write(t, h.copy())

    def _water(self, h: np.ndarray) -> np.ndarray:
        """V_i theta_i of the counted particles (owned)."""
        pb = self.pb
        return (pb.p.volume * pb.state(h.copy()).water)[pb.counted]

    def _balance_record(self, t: float, h: np.ndarray):
        """Append the water-balance record at t; returns the state (collective)."""
        pb = self.pb
        st = pb.state(h.copy())
        pb._mirror(st, pb._H)
        storage = pb.storage(h)
        w = self._water(h)
        self.redistributed += pb.comm.allreduce(float(np.abs(w - self._water_prev).sum()))
        self._water_prev = w
        b = dict(self.balance)
        net = b["boundary_in"] + b["flux_in"] - b["runoff"] - b["seepage_out"] - b["spring_out"]
        dS = storage - self.storage0
        if getattr(self, "_volume", None) is None:  # collective, once
            self._volume = pb.comm.allreduce(float(pb.p.volume.sum()))
        # floor: 1e-9 of the particles' total volume, so that a run in which no water
        # moves at all compares round-off with the water it can hold, not with 0; a closed
        # domain in which water moves compares with the water it moved (redistributed)
        scale = max(abs(dS), abs(b["flux_in"]), abs(b["boundary_in"]), b["seepage_out"],
                    b["runoff"], b["spring_out"], self.boundary_through, self.redistributed,
                    1e-9 * self._volume, 1e-300)
        rec = {"time": t, "storage_change": dS, **b, "net_inflow": net,
               "boundary_through": self.boundary_through,
               "redistributed": self.redistributed,
               "balance_error_rel": abs(dS - net) / scale}
        if self.scheme_source is not None:
            # the spatial scheme's own source (sum over moving particles of V_i div_i minus
            # the booked boundary pair fluxes): nonzero for a non-conservative operator.
            # Without it, the balance of the discrete system the time integrator solves.
            rec["scheme_source"] = self.scheme_source
            rec["balance_error_discrete_rel"] = abs(dS - net - self.scheme_source) / scale
        self.records.append(rec)
        return st

    def interrupt(self, t: float, h: np.ndarray, solver: tuple[dict, dict]):
        """Write a checkpoint at t (not an output time) to continue from (collective)."""
        state, arrays = self._state(t, h, solver)
        if self.writer is not None:
            self.writer.write_interrupt(t, state, arrays)
        self._balance_record(t, h)  # for the summary (not part of the restart state)
        self.records[-1]["interrupt"] = True

    # ------------------------------------------------------------------------------------
    def close(self, summary: dict, *, status: str = "completed", error: str | None = None
              ) -> dict:
        """Finish the run (collective): balance check, ``summary.json``, release the directory.

        ``status`` is ``completed``, ``failed`` (``error`` says why) or ``interrupted``. A run
        whose water-balance error exceeds ``-seepage_balance_tol`` says so on stderr and in
        ``summary["warnings"]``; ``summary["water_balance_ok"]`` records the verdict.
        """
        from ..app import options

        summary["status"] = status
        if error:
            summary["error"] = error
        summary["water_balance"] = self.records
        summary["storage_rate_rel"] = storage_rate(self.records)
        summary["water_balance_error"] = (self.records[-1]["balance_error_rel"]
                                          if self.records else None)
        if self.records and "balance_error_discrete_rel" in self.records[-1]:
            summary["water_balance_error_discrete"] = \
                self.records[-1]["balance_error_discrete_rel"]
            summary["scheme_source"] = self.records[-1]["scheme_source"]
        tol = options.get("balance_tol")
        summary["water_balance_tol"] = tol
        err = summary["water_balance_error"]
        warnings = summary.setdefault("warnings", [])
        warnings[:0] = [w for w in getattr(self.pb, "warnings", []) if w not in warnings]
        summary["discretisation"] = getattr(self.pb, "discretisation", None)
        if err is not None:
            summary["water_balance_ok"] = bool(err <= tol)
            if err > tol:
                last = self.records[-1]
                msg = (f"water balance error {err:.2e} exceeds -seepage_balance_tol {tol:g}: "
                       f"storage change {last['storage_change']:.6g} against net inflow "
                       f"{last['net_inflow']:.6g} ("
                       f"{ {1: 'm per unit area', 2: 'm^2 per unit width'}.get(self.pb.p.dim, 'm^3')})")
                disc = summary.get("water_balance_error_discrete")
                if disc is not None and disc <= tol and \
                        getattr(self.pb, "averaging", "arithmetic") == "harmonic":
                    msg += (f"; the discrete system's own balance is {disc:.1e}: with "
                            f"-seepage_averaging harmonic (kept for comparison) the booked "
                            f"exchanges do not match the solved system (they create "
                            f"{last['scheme_source']:.3g}); its results are not balanced")
                elif disc is not None and disc <= tol:
                    msg += (f"; the discrete system's own balance is {disc:.1e}: the operator "
                            f"scheme '{self.pb.scheme}' is not conservative on these particles "
                            f"(it creates {last['scheme_source']:.3g}; -seepage_scheme "
                            f"conservative or espanol-revenga are)")
                elif summary.get("integrator") in ("python", "euler", "rk", "ssp"):
                    msg += ("; the explicit h-form update (eq. 62) conserves water only to "
                            "O(dt) (a smaller -seepage_cfl shrinks it), the implicit mixed form "
                            "(-seepage_integrator implicit) to the solver tolerance")
                warnings.append(msg)
                if self.pb.comm.rank == 0:
                    print(f"WARNING sphpetsc: {msg}", file=sys.stderr, flush=True)
        if self.outdir is not None:
            summary["output_directory"] = str(self.outdir)
        try:
            if self.writer is not None:
                self.writer.close(summary)
        finally:
            if self.directory is not None:
                self.directory.release(completed=status == "completed")
        return summary

    def abandon(self):
        """Release the directory without a summary (an error before the run started)."""
        if self.directory is not None:
            self.directory.release(completed=False)


def storage_rate(records: list[dict]) -> float | None:
    """How far from steady the run ended: the storage change over the last output interval
    relative to the water that passed through the boundaries in it (inflow and outflow, the
    larger); None with fewer than two records or no through-flow. Below ~1e-4 the flow is
    steady for engineering purposes (inflow = outflow)."""
    if len(records) < 2:
        return None
    a, b = records[-2], records[-1]
    out = ("seepage_out", "runoff", "spring_out")
    through = max(abs((b["boundary_in"] + b["flux_in"]) - (a["boundary_in"] + a["flux_in"])),
                  abs(sum(b[k] - a[k] for k in out)))
    if through <= 0.0:
        return None
    return abs(b["storage_change"] - a["storage_change"]) / through
