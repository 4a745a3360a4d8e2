"""Quality of the parallel Lloyd set against the serial generator at the same N (docs/particles.md
metrics); run by bench/large_scale.py, prints ``JSON {...}``.

    python bench/quality_compare.py PARALLEL_SET.npz N SEED
"""

import json
import sys
import time

import numpy as np

from sphpetsc.scene.geometry import Domain
from sphpetsc.sph.generators import generate, quality
from sphpetsc.sph.generators.particleset import ParticleSet


def main():
    path, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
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
    print("JSON " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
