"""Outputs and the water balance of a run, shared by the solvers (collective)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from petsc4py import PETSc

if TYPE_CHECKING:
    from ..problem.problem import SeepageProblem

__all__ = ["RunRecorder"]

_EV_OUTPUT = PETSc.Log.Event("seepage_output")


class RunRecorder:
    """Outputs (HDF5/XDMF, probes) and the water balance at every output time."""

    KEYS = ("boundary_in", "flux_in", "runoff", "seepage_out", "spring_out")

    def __init__(self, pb: SeepageProblem, outdir, h0: np.ndarray):
        from .probes import ProbeWriter
        from .writer import RunWriter

        self.pb = pb
        sc, p = pb.scene, pb.p
        self.balance = {k: 0.0 for k in self.KEYS}
        #: booked by the implicit solver (None: not measured)
        self.scheme_source = None
        self.storage0 = pb.storage(h0)
        self.records = []
        self.writer = self.probes = None
        if outdir is not None:
            self.writer = RunWriter(pb.comm, outdir, gid=p.gid, points=p.x, volumes=p.volume,
                                    region=p.region, time_unit=sc.time_unit,
                                    region_names={int(k): str(v)
                                                  for k, v in sc.region_names.items()})
            if sc.probes:
                self.probes = ProbeWriter(pb.comm, Path(outdir) / "probes.csv",
                                          list(sc.probes), np.array(list(sc.probes.values())),
                                          points=p.x, gid=p.gid)

    def output(self, t: float, h: np.ndarray):
        pb = self.pb
        st = pb.state(h.copy())
        pb._mirror(st, pb._H)
        storage = pb.storage(h)
        b = dict(self.balance)
        net = b["boundary_in"] + b["flux_in"] - b["runoff"] - b["seepage_out"] - b["spring_out"]
        dS = storage - self.storage0
        scale = max(abs(dS), abs(b["flux_in"]), abs(b["boundary_in"]), b["seepage_out"],
                    b["runoff"], b["spring_out"], 1e-300)
        rec = {"time": t, "storage_change": dS, **b, "net_inflow": net,
               "balance_error_rel": abs(dS - net) / scale}
        if self.scheme_source is not None:
            # the spatial scheme's own source (sum over moving particles of V_i div_i minus
            # the booked boundary pair fluxes): nonzero for a non-conservative operator.
            # Without it, the balance of the discrete system the time integrator solves.
            rec["scheme_source"] = self.scheme_source
            rec["balance_error_discrete_rel"] = abs(dS - net - self.scheme_source) / scale
        self.records.append(rec)
        if self.writer is not None:
            with _EV_OUTPUT:
                self.writer.write(t, {"h": h.copy(), "H": st.H, "Sr": st.Sr,
                                      "k": st.kr * pb.kmax_sat, "q": pb.discharge(st),
                                      "free_surface": pb.free_surface.astype(np.int8)})
                if self.probes is not None:
                    self.probes.write(t, h.copy())

    def close(self, summary: dict) -> dict:
        summary["water_balance"] = self.records
        summary["water_balance_error"] = (self.records[-1]["balance_error_rel"]
                                          if self.records else None)
        if self.records and "balance_error_discrete_rel" in self.records[-1]:
            summary["water_balance_error_discrete"] = \
                self.records[-1]["balance_error_discrete_rel"]
            summary["scheme_source"] = self.records[-1]["scheme_source"]
        if self.writer is not None:
            self.writer.close(summary)
        return summary

