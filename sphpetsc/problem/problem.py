"""SeepageProblem: the scene discretised on distributed particles (terms, boundary data)."""

from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..app import options
from ..errors import InputError, SolverError
from ..scene.conditions import (Flux, PrescribedHead, SeepageFace, Spring,
                                _as_function, checked_value)
from ..scene.scene import Scene
from ..sph.assembly import SPHOperators
from ..sph.kernels import KERNELS
from ..sph.operators import SECOND_DERIVATIVE_SCHEMES
from ..sph.particles import DistributedParticles
from .flux import FluxTerm, HarmonicFluxTerm
from .images import ImageBoundaries
from .state import Retention, State

__all__ = ["SeepageProblem"]

_EV_SETUP = PETSc.Log.Event("seepage_setup")

options.register("scheme", str, "lian2021", "", "second-derivative scheme of eq. (57): "
                 "lian2021 = eq. (52), espanol-revenga = eq. (39), consistent, conservative",
                 choices=SECOND_DERIVATIVE_SCHEMES)
options.register("kernel", str, "cubic", "", "SPH kernel (cubic = eq. 34)",
                 choices=tuple(sorted(KERNELS)))
options.register("averaging", str, "arithmetic", "", "pair permeability of eq. (57)",
                 choices=("arithmetic", "harmonic"))
options.register("interface_mean", str, "arithmetic", "", "k_sat of a pair across a material "
                 "interface: arithmetic (eq. 57) or harmonic (2 k_i k_j / (k_i + k_j), times "
                 "the pair's mean k_r)", choices=("arithmetic", "harmonic"))
options.register("surface_weights", str, "plain", "", "weights on pairs touching the free "
                 "surface: plain = eq. (39) both ways (conservative band), scheme = the "
                 "paper's literal eq. (72)", choices=("plain", "scheme"))
options.register("surface_threshold", float, 0.95, "1", "free-surface particle: D_surf below "
                 "this (eq. 68)", valid="0 < value <= 1", check=lambda v: 0 < v <= 1)

options.register("gradient_storage", str, "auto", "", "the gradient of eq. (36) (discharge q "
                 "of an output; the correction terms): mats = assembled Mats (2D: about 500 "
                 "B/particle), stream = recomputed from the particles at each output "
                 "(isotropic scenes), auto = stream from 500,000 particles",
                 choices=("auto", "mats", "stream"))

#: ``-seepage_gradient_storage auto`` streams the gradient from this many particles (global)
STREAM_GRADIENTS_FROM = 500_000


class SeepageProblem(ImageBoundaries):
    """The scene on distributed particles: operators, terms, boundary data (collective).

    Options (prefix ``seepage_``, command line wins): ``-seepage_scheme``
    (lian2021|consistent|espanol-revenga), ``-seepage_kernel`` (cubic|wendland),
    ``-seepage_averaging`` (arithmetic|harmonic), ``-seepage_surface_weights``
    (plain|scheme: the conservative surface band, or the paper's literal eq. 72),
    ``-seepage_surface_threshold`` (0.95, eq. 68).
    """

    def __init__(self, scene: Scene, *, comm=None, scheme: str = "lian2021",
                 kernel: str = "cubic", averaging: str = "arithmetic",
                 surface_weights: str = "plain"):
        scene.validate()
        self.scene = scene
        if comm is None:
            comm = PETSc.COMM_WORLD.tompi4py()
        self.comm = comm if isinstance(comm, MPI.Comm) else comm.tompi4py()
        self.scheme = options.get("scheme", scheme)
        self.kernel = options.get("kernel", kernel)
        self.averaging = options.get("averaging", averaging)
        self.surface_weights = options.get("surface_weights", surface_weights)
        self.surface_threshold = options.get("surface_threshold")
        with _EV_SETUP:
            self._build()

    def _build(self):
        sc, comm = self.scene, self.comm
        # this rank's particles before partitioning: a slice of a Scene's arrays, or a
        # DomainScene's share generated here (no rank holds all N)
        local = sc.local_particles(comm)
        names = list(sc.boundaries)
        self.boundary_names = names
        tag = np.zeros(len(local.x), np.int32)
        for bit, name in enumerate(names):
            tag |= np.asarray(local.masks[name], bool).astype(np.int32) << bit
        self.p = p = DistributedParticles(
            comm, local.x, local.volume, local.h, region=local.region, tag=tag,
            gid=local.gid, link=local.mirror)
        del local, tag
        mats = sc.materials
        self.needs_off = any(m.needs_off_diagonal for m in mats.values())
        self.anisotropic = any(m.is_anisotropic for m in mats.values())
        cut = None
        if sc.interface_cut is not None:
            cut = lambda geom, x_all: sc.interface_cut(x_all[geom.row], x_all[geom.col])  # noqa
        # prescribed-head particles are boundary data, not a free surface of the flow: the
        # conservative surface band is built only from free-surface particles that move
        fixed_bits = 0
        for bname, cond in sc.conditions:
            if isinstance(cond, PrescribedHead):
                fixed_bits |= 1 << names.index(bname)
        movable = (p.tag & fixed_bits) == 0
        # mirror particles (eq. 74): copy H and k of the linked soil particle each evaluation.
        # The link's global row joins the operators' pattern (the implicit Jacobian couples
        # the two; the third layer of boundary particles lies 3 dx from its soil particle,
        # beyond the 2.6 dx support).
        self.mirror = np.zeros(p.n_local, bool)
        self._mirror_scatter = None
        extra = None
        if p.has_link:
            link = _resolve_links(p)
            self.mirror = link >= 0
            movable &= ~self.mirror
            ao = PETSc.AO().createMemoryScalable(p.gid.astype(PETSc.IntType),
                                                 p.rows.astype(PETSc.IntType), comm=comm)
            src_rows = ao.app2petsc(link[self.mirror].astype(PETSc.IntType))
            ao.destroy()
            self.mirror_link_rows = np.asarray(src_rows, dtype=np.int64)
            extra = (np.flatnonzero(self.mirror), self.mirror_link_rows)
            self._mirror_buf = PETSc.Vec().createSeq(int(self.mirror.sum()))
            is_from = PETSc.IS().createGeneral(src_rows, comm=PETSc.COMM_SELF)
            self._mirror_scatter = PETSc.Scatter().create(
                p.global_vector(), is_from, self._mirror_buf, None)
        kw = {"keep_geometry": True} if self.averaging == "harmonic" else {}
        kw["surface_candidates"] = movable
        # harmonic k_sat across material interfaces: a pair factor on W, decided from the
        # materials (the same on every rank); particles of a region without a material
        # (none, normally) take no factor
        self.interface_mean = options.get("interface_mean")
        k_scalar = {rid: float(np.trace(np.asarray(m.k_sat))) / np.asarray(m.k_sat).shape[0]
                    for rid, m in mats.items()}
        if self.interface_mean == "harmonic" and len(set(k_scalar.values())) > 1:
            kw["pair_scale"] = np.array([k_scalar.get(int(r), np.nan) for r in p.region])
        # an isotropic scene (every k_sat = k I) needs one Laplacian Mat, not one per component
        self.ops = SPHOperators(p, scheme=self.scheme, kernel=self.kernel,
                                anisotropic=self.needs_off, cut=cut,
                                laplacian_only=not self.anisotropic,
                                surface_weights=self.surface_weights,
                                surface_threshold=self.surface_threshold,
                                extra_entries=extra, **kw)
        self.z = p.x[:, -1].copy()
        self.gravity_z = self.z if sc.gravity else np.zeros(p.n_local)
        # per-particle material data
        self.region_index = {rid: np.flatnonzero(p.region == rid) for rid in mats}
        d = p.dim
        self.ksat = np.zeros((p.n_local, d, d))
        self.porosity = np.zeros(p.n_local)
        self.Cl = np.zeros(p.n_local)
        for rid, idx in self.region_index.items():
            m = mats[rid]
            self.ksat[idx] = m.k_sat
            self.porosity[idx] = m.porosity
            self.Cl[idx] = m.storage
        self.kmax_sat = np.linalg.eigvalsh(self.ksat)[:, -1] if p.n_local else np.zeros(0)
        #: (d, d) bool: permeability component (m, n) is non-zero somewhere in the scene. From
        #: the materials (the same on every rank), never from the particles a rank owns, so a
        #: rank without, e.g., the anisotropic material takes the same (collective) path
        self.k_component_used = np.zeros((d, d), bool)
        for m in mats.values():
            self.k_component_used |= np.asarray(m.k_sat) != 0.0
        #: the scene has mirror particles somewhere (eq. 74): a global decision
        self.has_mirror = bool(comm.allreduce(int(self.mirror.any()), op=MPI.MAX))
        self.retention = Retention(mats, self.region_index) if any(
            m.soil is not None for m in mats.values()) else None
        self.free_surface = self.ops.free_surface
        self.correct = p.global_vector(np.where(self.free_surface, 0.0, 1.0))
        self.flux = HarmonicFluxTerm(self) if self.averaging == "harmonic" else FluxTerm(self)
        # boundary conditions
        self.bc = []
        for bname, cond in sc.conditions:
            bit = names.index(bname)
            idx = np.flatnonzero((p.tag >> bit) & 1)
            self.bc.append((bname, cond, idx))
        self.fixed = self.mirror.copy()
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                self.fixed[idx] = True
        self.counted = ~self.fixed  # particles whose water is the domain's storage
        self.counted[self.mirror] = False
        self.flux_area = np.ones(p.n_local) if d == 1 else p.volume ** ((d - 1) / d)
        self._H = p.global_vector()
        self._g = p.global_vector()
        self._setup_reflected()
        self.effects = self._effects()
        self.warnings: list[str] = []
        self._check_boundaries()
        self.discretisation = self._check_discretisation()
        self.discretisation["anisotropic_consistency"] = self._check_anisotropic_operator()
        self._choose_gradient_storage()

    def _choose_gradient_storage(self) -> None:
        """Keep or free the gradient Mats (``-seepage_gradient_storage``; collective: the
        choice depends on global facts only)."""
        self.gradient_storage = options.get("gradient_storage")
        can = self.ops._can_stream
        if self.gradient_storage == "stream" and not can:
            raise InputError(
                "-seepage_gradient_storage stream needs an isotropic scene with arithmetic "
                "averaging (its fluxes use the gradient Mats at every evaluation); use mats")
        stream = self.gradient_storage == "stream" or (
            self.gradient_storage == "auto" and can
            and self.p.n_global >= STREAM_GRADIENTS_FROM)
        if stream:
            self.ops.release_gradients(self.correct.getArray(readonly=True))

    def _check_boundaries(self) -> None:
        """Collective checks of the boundaries on the distributed particles: each selects
        some particle, condition boundaries share none (after precedence), probes lie near a
        particle. A DomainScene can only be checked here; a Scene was checked serially too."""
        sc, p, comm = self.scene, self.p, self.comm
        names = self.boundary_names
        bits = {b: ((p.tag >> names.index(b)) & 1).astype(bool) for b in names}
        counts = comm.allreduce(np.array([int(bits[b].sum()) for b in names], np.int64))
        for b, c in zip(names, counts):
            if c == 0:
                raise InputError(f"boundary {b!r} selects no particles")
        cond = list(dict.fromkeys(b for b, _ in sc.conditions))
        kinds = {b: c.kind for b, c in sc.conditions}
        for i, a in enumerate(cond):
            for b in cond[i + 1:]:
                both = bits[a] & bits[b]
                total = comm.allreduce(int(both.sum()))
                if total:
                    ids = sorted(sum(comm.allgather(p.gid[both][:8].tolist()), []))[:8]
                    raise InputError(
                        f"boundaries {a!r} ({kinds[a]}) and {b!r} ({kinds[b]}) share {total} "
                        f"particle(s) (ids {', '.join(map(str, ids))}); make the selections "
                        f"disjoint, or say which wins with precedence=({a!r}, {b!r})")
        if self.has_mirror:  # a global fact: every rank takes the reductions below
            for b in cond:
                if kinds[b] in ("prescribed_head", "flux", "free_drainage", "seepage_face"):
                    continue  # reflected heads; a flux or free drainage through copies
                bad = comm.allreduce(int((bits[b] & self.mirror).sum()))
                if bad:
                    raise InputError(f"boundary {b!r} ({kinds[b]}) includes {bad} mirror "
                                     f"particle(s): eq. (74) particles carry no condition "
                                     f"(only a prescribed head, a reflected head, or a flux)")
        if sc.probes:
            from ..io.probes import locate_probes

            loc = locate_probes(comm, p.x, p.gid, np.array(list(sc.probes.values()), float))
            hmax = comm.allreduce(float(p.h.max()) if p.n_local else 0.0, op=MPI.MAX)
            for (name, pt), dist in zip(sc.probes.items(), loc.distance):
                if dist > 2 * hmax:
                    raise InputError(f"probe {name!r} at {list(pt)} selects no particle "
                                     f"(nearest is {dist:.3g} away)")

    def _check_discretisation(self) -> dict:
        """Collective checks of the particles against the scene's domain (if it has one).

        * particles outside the domain must carry a prescribed head or mirror a soil particle
          (boundary layers); any other is refused, with its id and position;
        * the volumes of the particles in the domain against the domain's measure (the tiling
          error; reported, and a warning above 0.1 %);
        * particles much closer to a neighbour than their size (overlaps; reported).
        """
        sc, p, comm = self.scene, self.p, self.comm
        d = p.dim
        size = p.volume ** (1.0 / d)
        close = self.ops.nearest < 0.25 * size
        report = {"overlapping_particles": comm.allreduce(int(close.sum()))}
        if report["overlapping_particles"]:
            self.warnings.append(
                f"{report['overlapping_particles']} particle(s) lie closer than a quarter of "
                f"their size to a neighbour (overlapping particles)")
        dom = sc.domain
        if dom is None:
            report["tiling"] = "not checked: the scene declares no domain"
            return report
        if p.n_local:
            inside = np.asarray(dom.contains(p.x if d > 1 else p.x), bool)
            away = np.asarray(dom.distance_outside(p.x), float)
        else:
            inside, away = np.zeros(0, bool), np.zeros(0)
        allowed = self.fixed | self.mirror  # prescribed heads (layers) and eq. (74) mirrors
        stray = (~inside) & (~allowed) & (away > 1e-6 * size)
        n_stray = comm.allreduce(int(stray.sum()))
        if n_stray:
            mine = [(int(g), x.tolist(), float(a)) for g, x, a in
                    zip(p.gid[stray][:3], p.x[stray][:3], away[stray][:3])]
            first = sorted(sum(comm.allgather(mine), []))[:3]
            where = "; ".join(f"id {g} at {np.round(x, 6).tolist()} ({a:.3g} m outside)"
                              for g, x, a in first)
            raise InputError(
                f"{n_stray} particle(s) lie outside the scene's domain {dom!r} without a "
                f"prescribed head or a mirror link (e.g. {where}); is the spacing too large "
                f"for the domain, or a boundary layer missing its condition?")
        v_in = comm.allreduce(float(p.volume[inside].sum()))
        n_in = comm.allreduce(int(inside.sum()))
        measure = float(dom.measure)
        rel = v_in / measure - 1.0
        report["tiling"] = {"particles_in_domain": n_in, "volume_sum": v_in,
                            "domain_measure": measure, "relative_error": rel}
        if n_in < 3:
            raise InputError(f"only {n_in} particle(s) lie in the domain {dom!r}: the spacing "
                             f"is too large for it")
        if abs(rel) > 1e-3:
            unit = "m" if d == 1 else f"m^{d}"
            self.warnings.append(
                f"the particle volumes in the domain sum to {v_in:.6g} {unit} against its "
                f"{measure:.6g} {unit} ({100 * rel:+.2f} %): the discrete domain is "
                f"{'larger' if rel > 0 else 'smaller'} than the real one (particles on the "
                f"boundary carry full volumes: an O(dx) geometry error)")
        return report

    #: a particle's eq. (57) operator misses div(K grad H) of a quadratic head by more than
    #: this fraction of 2|K|: counted; more than half of the particles checked: warned
    ANISOTROPIC_TOL = 1e-2

    def _check_anisotropic_operator(self) -> dict | str:
        r"""How well eq. (57) with this scheme reproduces :math:`\nabla\cdot(K\nabla H)` of
        the quadratic heads :math:`H = x_m x_n` (exact: :math:`K_{mn} + K_{nm}`), saturated,
        over the free particles with a full kernel support (not on the free surface of
        eq. 72; collective; only for an anisotropic scene).

        On a lattice the fourth moments of the kernel sums are not isotropic, so the
        direction factor :math:`\mathcal D^{mn}` of eqs. (39) and (52) integrates to the
        exact second derivatives only in the isotropic combination
        :math:`\mathcal D^{xx} + \mathcal D^{zz}`: for an anisotropic K those schemes act with
        another permeability (measured on a 0.025 m lattice with h = 1.3 dx, k_x = 0.4 k_z:
        the x term 10 % low; rotated by 30 degrees, the cross term 14 % low, whatever dx).
        ``conservative`` is exact for quadratics; so is ``consistent`` on rows away from the
        eq. (72) surface band (rows with a band pair take eq. 39's weights: on a small box with
        free faces it then gives eq. 52's numbers). More than half of those particles off by
        more than :attr:`ANISOTROPIC_TOL` of :math:`2|K|`: a warning."""
        if not self.anisotropic:
            return "not checked: every material is isotropic"
        p, comm, d = self.p, self.comm, self.p.dim
        free = ~self.fixed & ~self.mirror & ~np.asarray(self.free_surface, bool)
        st = self.state(np.full(p.n_local, 1e3))  # saturated: k_r = 1
        kn = np.linalg.norm(self.ksat, axis=(1, 2))
        out = p.global_vector()
        worst = np.zeros(p.n_local)
        for m in range(d):
            for n in range(m, d):
                st.H = p.x[:, m] * p.x[:, n] + 1e3
                self.divergence(st, out)
                exact = self.ksat[:, m, n] + self.ksat[:, n, m]
                err = np.abs(out.getArray(readonly=True) - exact) / np.where(kn > 0, 2 * kn, 1.0)
                worst = np.maximum(worst, err)
        bad = comm.allreduce(int((free & (worst > self.ANISOTROPIC_TOL)).sum()))
        n_free = comm.allreduce(int(free.sum()))
        rep = {"tolerance": self.ANISOTROPIC_TOL, "particles_off": bad,
               "particles_checked": n_free, "median_error": _global_median(comm, worst[free])}
        if n_free and bad > n_free // 2:
            self.warnings.append(
                f"the second-derivative scheme {self.scheme!r} misses div(K grad H) of a "
                f"quadratic head by more than {100 * self.ANISOTROPIC_TOL:g} % of 2|K| on "
                f"{bad:,} of the {n_free:,} particles with a full support (median "
                f"{100 * rep['median_error']:.1f} %): with this anisotropic soil it acts with "
                f"another permeability (the particle layout's fourth moments); "
                f"-seepage_scheme conservative is exact for quadratics and conserves water")
        return rep

    def _effects(self) -> list[str]:
        sc = self.scene
        eff = []
        if any(m.storage > 0 for m in sc.materials.values()):
            eff.append("storage")
        if self.retention is not None:
            eff.append("retention")
        if sc.gravity:
            eff.append("gravity")
        eff.append(self.flux.name if self.averaging == "arithmetic" else "harmonic_mean")
        if self.averaging == "harmonic":
            eff.append("anisotropic_flux" if self.anisotropic else "isotropic_flux")
        if self.needs_off:
            eff.append("off_diagonal_flux")
        if self.comm.allreduce(int(self.free_surface.sum())):
            eff.append("free_surface")
        if sc.interface_cut is not None:
            eff.append("interface_cut")
        if self.comm.allreduce(int(self.mirror.sum())):
            eff.append("mirror_boundary")
        eff += [f"{c.kind}:{b}" for b, c in sc.conditions]
        return eff

    def option_values(self) -> dict:
        """Current values of the problem's options (name without prefix -> value)."""
        return {"scheme": self.scheme, "kernel": self.kernel, "averaging": self.averaging,
                "gradient_storage": self.gradient_storage,
                "interface_mean": self.interface_mean,
                "surface_weights": self.surface_weights,
                "surface_threshold": self.surface_threshold}

    def initial_head(self) -> np.ndarray:
        """The scene's initial pressure head at the owned particles, checked (collective)."""
        try:
            h = np.broadcast_to(np.asarray(self.scene.initial(self.p.x), float),
                                (self.p.n_local,)).copy()
            problem = None
        except Exception as exc:  # reported on every rank
            h, problem = np.zeros(self.p.n_local), f"{type(exc).__name__}: {exc}"
        bad = ~np.isfinite(h)
        if problem is None and bad.any():
            i = int(np.argmax(bad))
            problem = (f"the initial condition gives h = {h[i]} at particle {int(self.p.gid[i])} "
                       f"({np.round(self.p.x[i], 6).tolist()})")
        problems = [m for m in self.comm.allgather(problem) if m]
        if problems:
            raise InputError(f"initial condition: {problems[0]}")
        return h

    # ---- evaluation -----------------------------------------------------------------------
    def state(self, h: np.ndarray, *, derivatives: bool = False, second: bool = False) -> State:
        """Constitutive state (k_r, C̃, water content) of the owned particles."""
        n = len(h)
        st = State(h=h, H=h + self.gravity_z, kr=np.ones(n), C=self.Cl.copy(),
                   water=self.Cl * h + self.porosity, Sr=np.ones(n),
                   dkr=np.zeros(n) if derivatives else None,
                   dC=np.zeros(n) if derivatives else None)
        if self.retention is not None:
            self.retention.apply(st, derivatives=derivatives, second=second)
        return st

    def add_derivatives(self, st: State, *, second: bool = False) -> State:
        """Give a state of :meth:`state` (``derivatives=False``) its dk_r/dh and dC/dh, in place:
        the same numbers as ``state(h, derivatives=True, second=second)``."""
        n = len(st.h)
        st.dkr, st.dC = np.zeros(n), np.zeros(n)
        if self.retention is not None:
            self.retention.apply_derivatives(st, second=second)
        return st  # (copies get their soil particle's dk_r/dh from _mirror: collective)

    def _mirror(self, st: State, Hvec: PETSc.Vec):
        """Eq. (74): mirror particles take H and k of their soil particle (collective)."""
        if self._mirror_scatter is None:
            return
        Hvec.getArray()[:] = st.H
        self._mirror_scatter.scatter(Hvec, self._mirror_buf)
        Hm = self._mirror_buf.getArray(readonly=True) + self._shift_m  # drain: h_m = h_k
        tmp = self._g
        tmp.getArray()[:] = st.kr
        self._mirror_scatter.scatter(tmp, self._mirror_buf)
        mc = self.mirror_copy
        copy = mc[self.mirror]
        st.H[mc] = Hm[copy]
        # copies take k of their soil particle; so do seeping seepage-face images (odd in H,
        # even in k: a face at h = 0 next to saturated soil would otherwise see images
        # drier than the face itself, and Newton stalls at the first switch). The limits of
        # a flux keep their own k: at h_min = -1000 m the face is as dry as its images.
        kc = mc | (self.face_held & self._seep_images)
        st.kr[kc] = self._mirror_buf.getArray(readonly=True)[kc[self.mirror]]
        self._mirror_derivatives(st)

    def _mirror_derivatives(self, st: State):
        """A copy's k is its soil particle's, so its dk_r/dh is too (collective when mirror
        particles exist; a no-op for a state without derivatives). The Jacobian's column of
        a copy then folds exactly into its soil particle's through the copy row."""
        if self._mirror_scatter is None or st.dkr is None:
            return
        mc = self.mirror_copy | (self.face_held & self._seep_images)
        self._g.getArray()[:] = st.dkr
        self._mirror_scatter.scatter(self._g, self._mirror_buf)
        st.dkr[mc] = self._mirror_buf.getArray(readonly=True)[mc[self.mirror]]

    def divergence(self, st: State, out: PETSc.Vec) -> PETSc.Vec:
        """∇·(k∇H) (eq. 57/72) of a state, per owned particle (water per volume per time).

        Collective (MatMults and the mirror scatter).
        """
        self._mirror(st, self._H)
        self._H.getArray()[:] = st.H
        self.flux.apply(st, self._H, out)
        return out

    def _q(self, bname: str, cond: Flux, t: float) -> float:
        return checked_value(bname, "flux", "q", float(_as_function(cond.q)(t)), t)

    def sources(self, t: float) -> np.ndarray:
        """Boundary flux sources q A_i / V_i (water per volume per time)."""
        src = np.zeros(self.p.n_local)
        for bname, cond, idx in self.bc:
            if isinstance(cond, Flux):
                if bname in self._fimg:  # on reflected copies: spread by the operator
                    src += self._q(bname, cond, t) * self._fimg[bname]["src"]
                else:
                    src[idx] += self._q(bname, cond, t) * self.flux_area[idx] / self.p.volume[idx]
        return src

    def boundary_inflow_rate(self, t: float) -> float:
        """Total prescribed-flux inflow (volume per time per unit width; collective)."""
        local = 0.0
        for bname, cond, idx in self.bc:
            if isinstance(cond, Flux):
                if bname in self.flux_src:
                    local += self._q(bname, cond, t) * float(
                        (self.p.volume * self.flux_src[bname]).sum())
                else:
                    local += float((self._q(bname, cond, t) * self.flux_area[idx]).sum())
        return self.comm.allreduce(local)

    def fixed_exchange_rate(self, st: State) -> float:
        r"""Water entering the domain through prescribed-head particles per unit time (collective).

        The pair fluxes of eq. (57) from prescribed-head particles j into free particles i,
        as the receiving particles see them,

        .. math:: Q_{in} = \sum_{i\,\text{free}} V_i \sum_{j\,\text{fixed}} w_{ij}\,
                  \bar k_{ij} (H_j - H_i),

        evaluated with the column-restricted Mats :math:`W_f = W\,\mathrm{diag}(\chi_{fixed})`
        in the arithmetic-mean split. Whatever else changes the storage (the first-derivative
        correction of eq. 57 and any pair asymmetry of disordered sets) is not booked here and
        shows up as the balance error.
        """
        # prescribed heads, reflected ones and free-drainage images: water crosses there
        held = (self.fixed & ~self.mirror) | self.reflect | self.drain
        if getattr(self, "_has_fixed", None) is None:  # a global fact, decided once
            self._has_fixed = bool(self.comm.allreduce(int(held.any())))
        self.last_exchange_gross = 0.0
        if not self._has_fixed:
            return 0.0
        p = self.p
        if getattr(self, "_W_fixed", None) is None:
            chi = p.global_vector(held.astype(float))
            self._W_fixed = {}
            for c in self.ops.components:
                Wf = self.ops.W[c].duplicate(copy=True)
                Wf.diagonalScale(None, chi)
                self._W_fixed[c] = Wf
            self._ones = p.global_vector(np.ones(p.n_local))
            self._t = [p.global_vector() for _ in range(6)]
        free = ~self.fixed
        total = np.zeros(p.n_local)
        a, b, c_, kv, H, tmp = self._t
        H.getArray()[:] = st.H
        for c in self.ops.components:
            fac = 1.0 if c[0] == c[1] else 2.0
            kc = st.kr * self.ksat[:, c[0], c[1]]
            kv.getArray()[:] = kc
            Wf = self._W_fixed[c]
            Wf.mult(H, a)
            Wf.mult(self._ones, b)
            tmp.getArray()[:] = kc * st.H
            Wf.mult(tmp, c_)
            Wf.mult(kv, tmp)
            total += 0.5 * fac * (kc * a.getArray(readonly=True) - kc * st.H * b.getArray(
                readonly=True) + c_.getArray(readonly=True) - st.H * tmp.getArray(readonly=True))
        c = (p.volume * total)[free]
        # pairs where a copy meets an odd image of these heads: booked here (junctions)
        jx = self.junction_exchange(st, self.reflect | self.face_held | self.drain)
        jx = jx[self.reflect | self.drain]
        net, gross = self.comm.allreduce(np.array([c.sum() + jx.sum(),
                                                   np.abs(c).sum() + np.abs(jx).sum()]))
        #: the magnitudes of the same exchange summed (in and out do not cancel)
        self.last_exchange_gross = float(gross)
        return float(net)

    def fixed_values(self, t: float, h: np.ndarray):
        """Set prescribed heads (in place); reflected ones from the soil heads in ``h``
        (collective when the scene has reflected heads)."""
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                own = idx[~self.reflect[idx]]
                # H -> h = H - z with gravity, h = H without (gravity_z is then 0)
                h[own] = cond.value(t, self.gravity_z[own], self.p.x[own])
        if self.has_odd:
            h[self.odd] = self.odd_heads(t, h)

    def sync_mirrors(self, h: np.ndarray):
        """Give the eq. (74) mirror particles (``mirror_copy``) the total head of their soil
        particle, in place: H_m = H_k (collective when the scene has mirror particles). The
        state an implicit step starts from must satisfy the mirror rows: Newton's first
        iteration is exact only from such a state."""
        if self._mirror_scatter is None:
            return
        self._g.getArray()[:] = h + self.gravity_z
        self._mirror_scatter.scatter(self._g, self._mirror_buf)
        Hm = self._mirror_buf.getArray(readonly=True) + self._shift_m
        mc = self.mirror_copy
        h[mc] = Hm[mc[self.mirror]] - self.gravity_z[mc]

    def limits(self) -> list:
        """The (index, upper bound function, balance key) of every switching boundary."""
        out = []
        for bname, cond, idx in self.bc:
            if isinstance(cond, SeepageFace) and bname not in self._fimg:
                # (a seepage face on reflected copies switches at the face: update_surface)
                out.append((idx, lambda t, i=idx, c=cond: np.full(len(i), c.h_max),
                            "seepage_out"))
            elif isinstance(cond, Spring):
                out.append((idx, lambda t, i=idx, c=cond: c.H_max - self.z[i], "spring_out"))
            elif isinstance(cond, Flux) and cond.ponding and bname not in self._fimg:
                # (a flux on reflected copies switches at the face itself: update_surface)
                out.append((idx, lambda t, i=idx, c=cond: np.full(len(i), c.h_max), "runoff"))
        return out

    def apply_limits(self, t: float, h: np.ndarray, balance: dict):
        """Seepage face, ponding and spring limits after a step; book the removed water.

        Collective: the removed water is summed over all ranks (every rank books the same
        totals, whichever rank owns the limited particles).
        """
        V = self.p.volume
        removed = {}
        for idx, upper, key in self.limits():
            lim = upper(t)
            over = h[idx] > lim
            removed.setdefault(key, 0.0)
            if over.any():  # local work only; the reduction below is unconditional
                j = idx[over]
                w_before = self._water_at(j, h[j])
                h[j] = lim[over]
                removed[key] += float((V[j] * (w_before - self._water_at(j, h[j]))).sum())
        if removed:  # the same keys on every rank (from the scene's conditions)
            keys = sorted(removed)
            local = np.array([removed[k] for k in keys])
            totals = np.empty_like(local)
            self.comm.Allreduce(local, totals, op=MPI.SUM)  # buffer form: no pickling
            for k, v in zip(keys, totals):
                balance[k] += float(v)
        for bname, cond, idx in self.bc:
            if isinstance(cond, Flux) and cond.h_min is not None and bname not in self._fimg:
                h[idx] = np.maximum(h[idx], cond.h_min)

    def _water_at(self, idx: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Water per volume s(h) at the particles ``idx`` only."""
        w = self.Cl[idx] * h + self.porosity[idx]
        if self.retention is not None:
            for soil, n, ridx in self.retention.parts:
                if isinstance(ridx, slice):  # a contiguous region
                    sel = (idx >= ridx.start) & (idx < ridx.stop)
                else:
                    sel = np.isin(idx, ridx)
                if sel.any():
                    w[sel] += n * soil.saturation(h[sel]) - n
        return w

    def storage(self, h: np.ndarray) -> float:
        """Water in the domain (counted particles), per unit width (collective)."""
        st = self.state(h)
        return self.comm.allreduce(float((self.p.volume * st.water)[self.counted].sum()))

    def gradient(self, f: PETSc.Vec, m: int) -> np.ndarray:
        """Component m of the normalised gradient, eq. (36), at the owned particles (collective)."""
        self.ops.gradient(f, m, self._g)
        return self._g.getArray(readonly=True).copy()

    def discharge(self, st: State) -> np.ndarray:
        """Specific discharge q = −k∇H by eq. (60): the pair-averaged permeability,

        .. math:: \\mathbf{q}_i = -\\sum_j V_j \\bar{\\mathbf{k}}_{ij} (H_j - H_i)
                  \\tilde\\nabla_i W_{ij}
                  = -\\tfrac12[\\mathbf{k}_i G H + G(\\mathbf{k} H) - H\\, G\\mathbf{k}]_i ,

        which balances the flux between i and j (Darcy sign: q points down the head gradient).
        Collective; which components exist is decided from the materials, the same on every
        rank (a rank without the anisotropic material still takes part in its MatMults).
        """
        p = self.p
        d = p.dim
        if self.ops.laplacian_only:  # isotropic: k I, one k for every component
            kc = st.kr * self.ksat[:, 0, 0]
            gH, gkH, gk = self.ops.gradients([st.H, kc * st.H, kc])
            return -0.5 * (kc[:, None] * gH + gkH - st.H[:, None] * gk)
        H = p.global_vector(st.H)
        q = np.zeros((p.n_local, d))
        for m in range(d):
            for n in range(d):
                if not self.k_component_used[m, n]:  # a global decision (collectives below)
                    continue
                kc = st.kr * self.ksat[:, m, n]
                kv = p.global_vector(kc)
                kh = p.global_vector(kc * st.H)
                gH = self.gradient(H, n)
                gkH = self.gradient(kh, n)
                gk = self.gradient(kv, n)
                q[:, m] -= 0.5 * (kc * gH + gkH - st.H * gk)
                kv.destroy()  # collective; a dropped Vec would wait for garbage_cleanup
                kh.destroy()
        H.destroy()
        return q

    def stable_dt(self, h: np.ndarray, cfl: float) -> float:
        r"""Eq. (66) with the current C̃ and the permeability the particle actually sees.

        .. math:: \Delta t \le C_{CFL} \min_i \tilde C_i \hbar_i^2 / k^{eff}_i, \qquad
                  k^{eff}_i = \max\Big(k_i,\ \frac{\sum_m \tfrac12[k^{mm}_i (W^{mm}1)_i
                  + (W^{mm}k^{mm})_i]}{\sum_m (W^{mm}1)_i}\Big)

        The second term is the weighted mean of the pair permeabilities
        :math:`\bar k_{ij} = (k_i + k_j)/2` of eq. (57), i.e. the operator's diagonal per unit
        weight: a dry particle next to a wet one takes the step of the wet pair (with k_i alone
        the first step at a wetting front overshoots). The paper writes k_sat, the saturated
        bound. Global minimum over free particles (collective).
        """
        st = self.state(h)
        kk = st.kr * self.kmax_sat
        num = np.zeros(self.p.n_local)
        den = np.zeros(self.p.n_local)
        kv, out = self._H, self._g
        for c in self.ops.components:
            if c[0] != c[1]:
                continue
            kc = st.kr * self.ksat[:, c[0], c[1]]
            kv.getArray()[:] = kc
            self.ops.W[c].mult(kv, out)
            r = self.ops.rowsum[c].getArray(readonly=True)
            num += 0.5 * (kc * r + out.getArray(readonly=True))
            den += r
        with np.errstate(divide="ignore", invalid="ignore"):
            kpair = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
        kk = np.maximum(kk, kpair * self.kmax_sat / np.maximum(
            np.einsum("pmm->p", self.ksat) / self.p.dim, 1e-300))
        free = ~self.fixed
        with np.errstate(divide="ignore"):
            dt = np.where(kk > 0, cfl * st.C * self.p.h**2 / np.where(kk > 0, kk, 1.0), np.inf)
        local = float(dt[free].min()) if free.any() else np.inf
        return self.comm.allreduce(local, op=MPI.MIN)

    def check_finite(self, h: np.ndarray, step: int, t: float):
        """Raise :class:`SolverError` on every rank if any rank holds a non-finite head
        (collective: the decision is an allreduce)."""
        bad = ~np.isfinite(h)
        if self.comm.allreduce(int(bad.sum())):
            i = int(self.p.gid[np.argmax(bad)]) if bad.any() else -1
            i = self.comm.allreduce(i, op=MPI.MAX)
            raise SolverError(f"non-finite pressure head at step {step}, t = {t:g} "
                              f"{self.scene.time_unit}, particle {i}")


def _resolve_links(p: DistributedParticles) -> np.ndarray:
    """Mirror links as global ids; -2 ("the nearest soil particle") is resolved here from the
    owned and halo particles (collective)."""
    from scipy.spatial import cKDTree

    link = p.link.copy()
    pending = link == -2
    if not p.comm.allreduce(int(pending.any()), op=MPI.MAX):
        return link
    soil_all = np.concatenate([link == -1, p.ghost_values((link == -1).astype(float)) > 0.5])
    x_all = p.x_all
    cand = np.flatnonzero(soil_all)
    if pending.any():
        if not len(cand):
            raise InputError("a mirror boundary particle has no soil particle within its "
                             "kernel support (is the domain thinner than the layers?)")
        _, k = cKDTree(x_all[cand]).query(p.x[pending])
        link[pending] = p.gid_all[cand[k]]
    return link


def _global_median(comm, values: np.ndarray, iterations: int = 60) -> float:
    """The median of values spread over the ranks, by bisection on the count below a
    threshold (one scalar reduction per iteration; the same on any number of ranks to the
    bisection's resolution). 0 if there are none."""
    n = comm.allreduce(len(values))
    if n == 0:
        return 0.0
    lo = comm.allreduce(float(values.min()) if len(values) else math.inf, op=MPI.MIN)
    hi = comm.allreduce(float(values.max()) if len(values) else -math.inf, op=MPI.MAX)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if comm.allreduce(int((values <= mid).sum())) >= (n + 1) // 2:
            hi = mid
        else:
            lo = mid
    return hi
