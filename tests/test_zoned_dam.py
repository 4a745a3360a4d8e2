"""cases/zoned_dam.py, the large heterogeneous dam of issue 10, at its coarsest spacing.

dx = 0.5 m (918 particles) to 400 days: the first filling reaches a steady state (storage
no longer changes, inflow = seepage outflow) with a closed water balance, and 2 ranks give
the 1-rank heads. The large runs (10^5 ... 4*10^6 particles) are in bench/large_scale.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sphpetsc import io

from mpiutil import mpirun

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / "cases" / "zoned_dam.py")
ARGS = ["--dx", "0.5", "-seepage_progress", "1e9"]


@pytest.fixture(scope="module")
def one_rank(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zoned1")
    mpirun(1, ["-m", "sphpetsc", CASE, "-o", str(out), "--overwrite", *ARGS])
    return out


def test_first_filling_reaches_a_steady_state_with_a_closed_balance(one_rank):
    s = json.loads((one_rank / "summary.json").read_text())
    assert s["status"] == "completed" and s["n_particles"] == 918
    assert s["water_balance_error"] < 1e-8
    mem = s["peak_memory_mib"]  # ru_maxrss: Python + PETSc alone are > 50 MiB
    assert 50 < mem["max_rank"] == mem["total"] < 2000
    # steady: over the last output interval (20 days) the storage moves by < 1e-4 of the
    # through-flow, and the reservoir inflow equals the seepage-face outflow
    assert s["storage_rate_rel"] is not None and s["storage_rate_rel"] < 1e-4
    a, b = s["water_balance"][-2], s["water_balance"][-1]
    q_in = (b["boundary_in"] - a["boundary_in"]) / (b["time"] - a["time"])
    q_out = (b["seepage_out"] - a["seepage_out"]) / (b["time"] - a["time"])
    assert q_in > 0 and abs(q_in - q_out) < 1e-4 * q_in
    # the core (k 100x lower) carries the head drop: downstream of it the shell is drained
    out = io.load(one_rank)
    H = out.field("H", out.times[-1])
    pts = out.points
    up = (pts[:, 0] < 15.0) & (pts[:, 1] < 4.0)
    down = (pts[:, 0] > 26.0) & (pts[:, 1] < 4.0)
    assert np.min(H[up]) > 8.0 and np.max(H[down]) < 3.0


@pytest.mark.mpi
def test_two_ranks_give_the_one_rank_heads(tmp_path, one_rank):
    mpirun(2, ["-m", "sphpetsc", CASE, "-o", str(tmp_path), *ARGS])
    a, b = io.load(one_rank), io.load(tmp_path)
    assert np.array_equal(a.points, b.points)
    mem = b.summary["peak_memory_mib"]
    assert 50 < mem["max_rank"] < mem["total"] <= 2 * mem["max_rank"]
    ha, hb = a.field("h", a.times[-1]), b.field("h", b.times[-1])
    assert np.max(np.abs(ha - hb)) < 1e-8 * np.max(np.abs(ha))
