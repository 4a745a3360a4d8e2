"""Quality of the parallel Lloyd set against the serial generator at the same N (docs/particles.md
metrics); run by bench/large_scale.py, prints ``JSON {...}``.

    python bench/quality_compare.py PARALLEL_SET.npz N SEED [--same-start]

``--same-start``: also relax the parallel run's start with the serial ``lloyd`` and report the
largest difference in positions and volumes (the two iterations are the same algorithm).
"""

import json
import sys
import time

import numpy as np

from sphpetsc.scene.geometry import Domain
from sphpetsc.sph.generators import generate, quality
from sphpetsc.sph.generators.particleset import ParticleSet
from sphpetsc.sph.generators.voronoi import lloyd


def main():
    path, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    same = "--same-start" in sys.argv[4:]
    dom = Domain.rectangle(0.0, 0.0, 2.0, 1.0)  # as bench/scale_worker.py ``generate``
    d = np.load(path)
    m = len(d["x"])
    par = ParticleSet(points=d["x"], volumes=d["v"], h=d["h"],
                      region_ids=np.zeros(m, np.int32), boundary_tags=np.zeros(m, np.int64),
                      region_names=("domain",), boundary_names=tuple(dom.boundary_names),
                      generator="voronoi-parallel", params={})
    t0 = time.perf_counter()
    ser = generate("voronoi", dom, n=n, seed=seed, max_iter=15, tol=0.0)
    wall = time.perf_counter() - t0
    out = {"n": n, "seed": seed, "serial_wall": wall, "serial": quality(ser, dom).as_dict(),
           "parallel": quality(par, dom).as_dict()}
    if same and "start" in d.files:  # the serial iteration from the parallel run's own start
        pts, cells, _ = lloyd(d["start"], dom, max_iter=15, tol=0.0)
        out["same_start"] = {"max_dx": float(np.abs(pts - d["x"]).max()),
                             "max_dv_rel": float(np.abs(cells.areas - d["v"]).max()
                                                 / cells.areas.mean())}
    print("JSON " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
