"""One large-scale measurement, run under mpiexec by bench/large_scale.py; prints ``JSON {...}``.

    python -m mpi4py bench/scale_worker.py KIND N [options]

KIND ``explicit``: the ponded box as a DomainScene lattice of about N particles, problem set-up
and ``--steps`` explicit steps; peak RSS per rank after each phase and where the bytes go.
KIND ``newton``: the same box, ``--steps`` implicit Newton steps of dt = 1e-3 day with the
PETSc options given after ``--``; SNES/KSP iterations per step and a breakdown of one Newton
iteration in units of one MatMult of W.
KIND ``generate``: the parallel Lloyd generator (Voronoi, 15 iterations) for N particles;
particles per second per core.
KIND ``output``: write the fields of N particles to HDF5 (``--driver mpio|serial``).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def current_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kind")
    ap.add_argument("n", type=float)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--driver", default="auto", choices=("auto", "serial", "mpio"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--seed", type=int, default=7)
    args, petsc_args = ap.parse_known_args()
    petsc_args = [a for a in petsc_args if a != "--"]
    import petsc4py

    petsc4py.init([sys.argv[0], *petsc_args])
    import numpy as np
    from mpi4py import MPI
    from petsc4py import PETSc

    comm = MPI.COMM_WORLD
    n = int(args.n)
    res = {"kind": args.kind, "n_requested": n, "ranks": comm.size}
    phases = {"start": rss_mib()}

    held = {"start": current_mib()}  # the resident set at the end of each phase

    def mark(name):
        comm.Barrier()
        phases[name] = rss_mib()
        held[name] = current_mib()

    if args.kind == "generate":
        from sphpetsc.scene.geometry import Domain
        from sphpetsc.sph.generators.parallel import voronoi_local

        dom = Domain.rectangle(0.0, 0.0, 2.0, 1.0)
        comm.Barrier()
        t0 = time.perf_counter()
        x, vol, h, gid, hist = voronoi_local(comm, dom, counts={"domain": n}, seed=args.seed,
                                             max_iter=15, tol=0.0)
        comm.Barrier()
        wall = time.perf_counter() - t0
        mark("generated")
        res.update(wall=wall, particles=comm.allreduce(len(x)), history=hist.tolist(),
                   per_s_per_core=comm.allreduce(len(x)) / wall / comm.size)
        if args.out:  # gathered for the quality comparison of the bench (not a run path)
            from sphpetsc.sph.generators.parallel import random_start

            st, sg = random_start(comm, dom, {"domain": n}, seed=args.seed)  # the same start
            xs, vs, gs = comm.gather(x), comm.gather(vol), comm.gather(gid)
            sts, sgs = comm.gather(st), comm.gather(sg)
            if comm.rank == 0:
                g = np.concatenate(gs)
                o = np.argsort(g)
                so = np.argsort(np.concatenate(sgs))
                np.savez(args.out, x=np.concatenate(xs)[o], v=np.concatenate(vs)[o],
                         h=np.full(len(g), float(h[0]) if len(h) else 0.0),
                         start=np.concatenate(sts)[so])
    elif args.kind == "comm":  # MPI latency, bandwidth and allreduce on this machine
        peer = 1 - comm.rank if comm.rank < 2 else None
        pingpong = {}
        for nbytes in (8, 1024, 65536, 1 << 20):
            buf = np.zeros(nbytes // 8)
            reps = 2000 if nbytes <= 1024 else 200
            comm.Barrier()
            t0 = time.perf_counter()
            for _ in range(reps):
                if comm.rank == 0:
                    comm.Send(buf, dest=peer)
                    comm.Recv(buf, source=peer)
                elif comm.rank == 1:
                    comm.Recv(buf, source=peer)
                    comm.Send(buf, dest=peer)
            comm.Barrier()
            pingpong[nbytes] = (time.perf_counter() - t0) / reps / 2  # one way
        one = np.zeros(1)
        res_ = np.zeros(1)
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(5000):
            comm.Allreduce(one, res_)
        allreduce = (time.perf_counter() - t0) / 5000
        res.update(latency=pingpong[8], bandwidth=(1 << 20) / pingpong[1 << 20],
                   pingpong=pingpong, allreduce=allreduce)
    elif args.kind in ("explicit", "newton", "output"):
        import ponded_box

        from sphpetsc.problem import SeepageProblem
        from sphpetsc.time import ExplicitSolver, ImplicitSolver

        dx = 10.0 / round(np.sqrt(n))
        sc = ponded_box.scene(dx=dx, t_end=1.0, n_out=1)
        comm.Barrier()
        t0 = time.perf_counter()
        pb = SeepageProblem(sc, comm=comm)
        comm.Barrier()
        res["setup_wall"] = time.perf_counter() - t0
        res["setup_timings"] = {k: comm.allreduce(v, op=MPI.MAX)
                                for k, v in pb.ops.timings.items()}
        mark("problem")
        res["particles"] = pb.p.n_global
        res["pairs_per_particle"] = pb.ops.n_pairs / pb.p.n_global
        # where the bytes go (this rank; MAX over ranks)
        # the operator Mats held after the set-up: G_x, G_y, W; or, with the gradient
        # streamed (-seepage_gradient_storage, auto from 5e5 particles), W and W_H
        streamed = not pb.ops.gradients_held
        mats = list(pb.ops.W.values()) + ([pb.ops._WH] if streamed else list(pb.ops.G))
        res["gradient_storage"] = "stream" if streamed else "mats"
        res["mat_label"] = "W, W_H; G streamed" if streamed else "G_x, G_y, W"
        local = PETSc.Mat.InfoType.LOCAL
        mat_bytes = sum(A.getInfo(local)["memory"] for A in mats)
        nz = sum(A.getInfo(local)["nz_allocated"] for A in mats)
        if mat_bytes == 0:  # PETSc's log of memory is off in optimised builds: 12 B per nonzero
            mat_bytes = nz * 12.0
        halo = len(pb.p.halo.gid) * (8 * pb.p.dim + 8 * 5)
        geometry = pb.p.n_local * (8 * pb.p.dim + 8 * 2 + 4 * 2 + 8)
        res["bytes"] = {k: comm.allreduce(float(v), op=MPI.MAX) for k, v in {
            "mats": mat_bytes, "mat_nonzeros": nz, "halo": halo, "particle_arrays": geometry,
            "rows": pb.p.n_local}.items()}
        if args.kind == "explicit":
            sim = ExplicitSolver(pb)
            h = pb.p.global_vector(pb.initial_head())
            out = pb.p.global_vector()
            sim.rate(0.0, h, out)  # the first rate builds the fused dense blocks
            mark("solver")
            def timed(fn):
                """Median over args.steps calls, each timed between barriers (the slowest
                rank's time): robust against the other work of a shared machine."""
                walls = []
                for _ in range(args.steps):
                    comm.Barrier()
                    t0 = time.perf_counter()
                    fn()
                    comm.Barrier()
                    walls.append(time.perf_counter() - t0)
                return float(np.median(walls))

            def rate():
                sim.rate(0.0, h, out)
                h.axpy(1e-12, out)

            res["rate_wall"] = timed(rate)
            W = next(iter(pb.ops.W.values()))
            y = pb.p.global_vector()
            res["matmult_wall"] = timed(lambda: W.mult(h, y))
            res["rate_in_matmults"] = res["rate_wall"] / res["matmult_wall"]
            st = pb.state(h.getArray(readonly=True).copy())
            Hv = pb.p.global_vector(st.H)
            res["div_wall"] = timed(lambda: pb.flux.apply(st, Hv, out))
            res["div_in_matmults"] = res["div_wall"] / res["matmult_wall"]
            comm.Barrier()
            t0 = time.perf_counter()
            pb.discharge(st)  # one output's q (eq. 60)
            comm.Barrier()
            res["discharge_wall"] = time.perf_counter() - t0
            mark("steps")
        elif args.kind == "newton":
            sim = ImplicitSolver(pb, dt0=1e-3, dt_max=1e-3, rtol=0.0)
            sim.grow = 1.0
            mark("solver")
            # the implicit solver's own Mats: J and (isotropic) the constant W_H of the residual
            own = [sim.J] + ([pb.ops._WH] if getattr(pb.ops, "_WH", None) is not None
                             and not streamed else [])
            res["bytes"]["solver_mats"] = comm.allreduce(
                float(sum(A.getInfo(local)["nz_allocated"] for A in own) * 12.0), op=MPI.MAX)
            PETSc.Log.begin()
            t0 = time.perf_counter()
            s = sim.run(None, t_end=args.steps * 1e-3)
            res["run_wall"] = time.perf_counter() - t0
            res.update({k: s[k] for k in ("steps", "rejected_steps", "nonlinear_iterations",
                                          "linear_iterations", "ksp_type", "pc_type")})
            res["ksp_per_newton"] = s["linear_iterations"] / max(s["nonlinear_iterations"], 1)
            W = next(iter(pb.ops.W.values()))
            h = pb.p.global_vector(sim.h_final)
            y = pb.p.global_vector()
            comm.Barrier()
            t0 = time.perf_counter()
            for _ in range(20):
                W.mult(h, y)
            comm.Barrier()
            res["matmult_wall"] = (time.perf_counter() - t0) / 20
            # one output's discharge q (eq. 60): MatMults of G, or the streamed pair pass
            st = pb.state(sim.h_final)
            comm.Barrier()
            t0 = time.perf_counter()
            pb.discharge(st)
            comm.Barrier()
            res["discharge_wall"] = time.perf_counter() - t0
            ev = {}
            for name in ("implicit_residual", "implicit_jacobian", "PCSetUp", "KSPSolve",
                         "SNESSolve", "MatMult"):
                try:
                    info = PETSc.Log.Event(name).getPerfInfo()
                    ev[name] = {"time": comm.allreduce(info["time"], op=MPI.MAX),
                                "count": info["count"],
                                "messages": comm.allreduce(info["numMessages"]),
                                "message_bytes": comm.allreduce(info["messageLength"]),
                                "reductions": info["numReductions"]}
                except Exception:  # noqa: BLE001 - an event that never ran
                    pass
            res["events"] = ev
            mark("steps")
        else:  # output
            from sphpetsc.io.writer import RunWriter

            p = pb.p
            w = RunWriter(comm, args.out, gid=p.gid, points=p.x, volumes=p.volume,
                          region=p.region, time_unit="day", hdf5_driver=args.driver)
            f = {"h": np.zeros(p.n_local), "H": np.zeros(p.n_local), "Sr": np.zeros(p.n_local),
                 "k": np.zeros(p.n_local), "q": np.zeros((p.n_local, 2))}
            comm.Barrier()
            t0 = time.perf_counter()
            for k in range(args.steps):
                w.write(float(k), f)
            comm.Barrier()
            res["write_wall"] = (time.perf_counter() - t0) / args.steps
            res["mpio"] = w._mpio
            w.close({})
            mark("steps")
    res["rss_mib"] = {k: comm.allreduce(v, op=MPI.MAX) for k, v in phases.items()}
    res["rss_mib_per_rank"] = comm.allgather(phases)
    res["held_mib"] = {k: comm.allreduce(v, op=MPI.MAX) for k, v in held.items()}
    res["current_mib"] = comm.allreduce(current_mib(), op=MPI.MAX)
    if comm.rank == 0:
        print("JSON " + json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
