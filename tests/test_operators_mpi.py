"""The same operator application on 1, 2 and 3 ranks agrees to round-off."""

import json
from pathlib import Path

import numpy as np
import pytest

from mpiutil import mpirun

SCRIPT = str(Path(__file__).parent / "mpi_scripts" / "operators_apply.py")


def _collect(prefix: Path, n: int) -> dict:
    parts = [dict(np.load(f"{prefix}.rank{r}.npz")) for r in range(n)]
    gid = np.concatenate([p["gid"] for p in parts])
    order = np.argsort(gid)
    assert np.array_equal(gid[order], np.arange(len(gid)))  # every particle exactly once
    return {k: np.concatenate([p[k] for p in parts])[order] for k in parts[0] if k != "gid"}


@pytest.mark.mpi
def test_operators_equal_on_1_2_3_ranks(tmp_path):
    results, summaries = {}, {}
    for n in (1, 2, 3):
        prefix = tmp_path / f"run{n}"
        mpirun(n, [SCRIPT, str(prefix)])
        results[n] = _collect(prefix, n)
        summaries[n] = json.loads(Path(f"{prefix}.json").read_text())
    assert summaries[3]["ranks"] == 3 and summaries[3]["load_balance_max_over_mean"] < 1.05
    assert all(g > 0 for g in summaries[2]["ghosts_per_rank"])
    for key, ref in results[1].items():
        scale = np.abs(ref).max()
        # the local schemes are bitwise-stable sums (1e-12); "conservative" weights come from
        # one global sparse-direct solve whose ordering depends on the partition: measured
        # differences 2-3e-12 of the largest value on 2 and 3 ranks, hence 1e-11 for it
        tol = 1e-11 if key.startswith("conservative") else 1e-12
        for n in (2, 3):
            np.testing.assert_allclose(results[n][key], ref, rtol=0, atol=tol * scale,
                                       err_msg=f"{key} on {n} ranks")
