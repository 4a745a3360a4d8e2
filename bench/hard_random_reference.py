"""The independent reference of the random-particle hard case (cases/hard_random_particles.py).

The case's flow is 1D: a 1 m column of Table 1 Examples 2/3 soil (van Genuchten-Mualem,
g_a = 3.383 1/m, g_n = 1.3774, l = 1.25, K_s = 1 m/day, porosity 0.36, storage
C_l = 0.0209 1/m as eq. 29), H = 0 at z = 0, h = 0 at z = 1, from h = -z. This script solves
it with the cell-centred finite volumes of ``bench/richards_fv.py`` (BDF; Radau needs 100x
more evaluations here: with g_n < 2 dK/dh is unbounded at saturation) at two resolutions and
writes the finer profile and infiltrated volumes to
``tests/data/reference/hard_random_column_fv.csv``.

Run::

    python bench/hard_random_reference.py [--cells 400]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "cases"))
import richards_fv  # noqa: E402
from hard_common import C_TABLE1, POROSITY, TABLE1  # noqa: E402  (the case's own soil)

OUT = HERE.parent / "tests" / "data" / "reference" / "hard_random_column_fv.csv"
_EX23 = TABLE1["ex23"]
SOIL = {"model": "vgm", "alpha": _EX23["g_a"], "n": _EX23["g_n"], "l": _EX23["g_l"], "Ks": 1.0,
        "theta_s": POROSITY * _EX23["S_sat"], "theta_r": POROSITY * _EX23["S_res"]}
STORAGE = C_TABLE1
TIMES = [0.0, 0.1, 0.2]


def solve(cells: int) -> dict:
    return richards_fv.solve(1.0, cells, SOIL, top={"type": "head", "h": 0.0},
                             bottom={"type": "head", "h": 0.0}, h0=lambda z: -z, times=TIMES,
                             Ss=STORAGE, storage="constant", method="BDF", rtol=1e-7,
                             atol=1e-10)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=400)
    a = ap.parse_args()
    rows = {}
    for n in (a.cells // 2, a.cells):
        t0 = time.perf_counter()
        r = solve(n)
        rows[n] = (r, time.perf_counter() - t0)
        dv = [float(r["storage"][k] - r["storage"][0]) for k in (1, 2)]
        print(f"{n} cells: infiltrated {dv[0]:.9f} m at 0.1 day, {dv[1]:.9f} m at 0.2 day, "
              f"balance {float(np.max(r['balance_error'])):.1e}, {rows[n][1]:.1f} s", flush=True)
    fine, _ = rows[a.cells]
    coarse, _ = rows[a.cells // 2]
    zc = fine["z"]
    dh = max(float(np.abs(np.interp(zc, coarse["z"], coarse["h"][k]) - fine["h"][k]).max())
             for k in (1, 2))
    head = [f"finite volumes (bench/richards_fv.py), {a.cells} cells, BDF rtol 1e-7",
            "infiltrated_0.1=" + repr(float(fine["storage"][1] - fine["storage"][0])),
            "infiltrated_0.2=" + repr(float(fine["storage"][2] - fine["storage"][0])),
            f"halving the cells changes the volumes by "
            f"{abs((coarse['storage'][2] - coarse['storage'][0]) / (fine['storage'][2] - fine['storage'][0]) - 1):.1e} "
            f"(relative) and h by at most {dh:.1e} m"]
    data = np.column_stack([zc, fine["h"][1], fine["h"][2]])
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(OUT, data, delimiter=",", header="\n".join(head) + "\nz,h_0.1,h_0.2",
               fmt="%.10g")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
