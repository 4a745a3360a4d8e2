"""Transient seepage: Scene (what exists) → SeepageProblem (the discretised terms) → solvers.

The pressure-head equation (29)/(53) of Lian et al. (2021),

.. math::
    \\tilde C(h) \\frac{dh}{dt} = \\nabla\\cdot[\\mathbf{k}(h)\\nabla(h + z)] + \\text{sources},
    \\qquad \\tilde C = C_l + n \\frac{dS_r}{dh},

is discretised on one particle set with eq. (57) (eq. 72 on free-surface particles, eq. 68)
through the constant operator Mats of :mod:`sphpetsc.assembly`.

:class:`SeepageProblem` builds only the terms a scene calls for, each a small object:

=====================  =========================================================================
term                   when it is built
=====================  =========================================================================
``storage``            some material has C_l > 0 (eq. 30)
``retention``          some material has an unsaturated soil model (S_r(h), k_r(h))
``gravity``            ``Scene.gravity`` (H = h + z; off for a horizontal plane)
``isotropic_flux``     all permeability tensors are multiples of I (one Laplacian-type Mat)
``anisotropic_flux``   some k_xx ≠ k_yy; off-diagonal Mats only where some k_xy ≠ 0
``harmonic_mean``      ``averaging="harmonic"`` (pairwise, slower; eq. 57 uses the arithmetic)
``free_surface``       particles with D_surf < 0.95 (eq. 68) get eq. (72)
``interface_cut:NAME``  pairs crossing an impermeable interface are removed (eq. 73)
``mirror:NAME``        boundary particles copying their nearest soil particle (eq. 74)
one per condition      prescribed head, flux (with ponding), seepage face, spring (Section 4)
=====================  =========================================================================

Solvers advance it: :class:`ExplicitSolver` (eqs. 62–66) here, implicit ones in
:mod:`sphpetsc.implicit`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from . import operators as ops
from .assembly import SPHOperators
from .errors import InputError, SolverError
from .materials import Material
from .particles import DistributedParticles

__all__ = [
    "Scene", "PrescribedHead", "Flux", "SeepageFace", "Spring", "SeepageProblem",
    "ExplicitSolver", "BOUNDARY_CONDITIONS", "equilibrium", "hydrostatic_below", "constant",
]

log = logging.getLogger(__name__)

_EV_RATE = PETSc.Log.Event("seepage_rate")
_EV_OUTPUT = PETSc.Log.Event("seepage_output")
_EV_SETUP = PETSc.Log.Event("seepage_setup")

BOUNDARY_CONDITIONS: dict[str, type] = {}


def _register(cls):
    BOUNDARY_CONDITIONS[cls.kind] = cls
    return cls


def _as_function(value) -> Callable[[float], float]:
    return value if callable(value) else (lambda t, v=float(value): v)


def _n_args(fn) -> int:
    import inspect

    try:
        return len([p for p in inspect.signature(fn).parameters.values()
                    if p.default is inspect.Parameter.empty])
    except (TypeError, ValueError):
        return 1


# ----------------------------------------------------------------------------------------------
# initial conditions (Section 4c)
# ----------------------------------------------------------------------------------------------
def equilibrium(water_table: float = 0.0) -> Callable:
    """h = z_wt − z: hydrostatic equilibrium with a horizontal water table (h = −z for 0)."""
    return lambda x: water_table - x[:, -1]


def hydrostatic_below(line: Callable[[np.ndarray], np.ndarray]) -> Callable:
    """h = z_line(x) − z: hydrostatic below (and suction above) a trial phreatic line."""
    return lambda x: line(x[:, 0]) - x[:, -1]


def constant(h0: float) -> Callable:
    """A uniform pressure head."""
    return lambda x: np.full(len(x), float(h0))


# ----------------------------------------------------------------------------------------------
# boundary conditions (Section 4)
# ----------------------------------------------------------------------------------------------
@_register
@dataclass
class PrescribedHead:
    """(a) Prescribed head on the selected particles (eq. 67).

    Give either the total head ``H`` (a number or a function of time) or the pressure head
    ``pressure_head``. The particles (real ones on the boundary, or boundary-particle layers)
    keep that value; the water that flows in or out through them is booked in the balance.
    """

    H: float | Callable | None = None
    pressure_head: float | Callable | None = None
    kind = "prescribed_head"

    def __post_init__(self):
        if (self.H is None) == (self.pressure_head is None):
            raise InputError("prescribed_head needs exactly one of H= or pressure_head=")

    def value(self, t: float, z: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """Pressure head at the particles (elevations ``z``, points ``x``) at time t.

        ``H`` / ``pressure_head`` may be a number, a function of t, or a function of
        (t, points) returning one value per particle (e.g. an exact solution).
        """
        spec = self.H if self.H is not None else self.pressure_head
        if callable(spec) and _n_args(spec) >= 2:
            val = np.broadcast_to(np.asarray(spec(t, x), float), (len(z),))
        else:
            val = np.full(len(z), _as_function(spec)(t))
        return val - z if self.H is not None else val.copy()


@_register
@dataclass
class Flux:
    """(b) Prescribed normal flux q(t) into the soil (eq. 69): rainfall > 0, evaporation < 0.

    Applied to the selected surface particles as a source q A_i / V_i, with A_i the boundary
    measure of particle i (1 in 1D, V_i^{(d-1)/d} otherwise). With ``ponding=True`` a particle
    whose pressure head would exceed ``h_max`` (0) is held there — the switch to a prescribed
    head when the infiltration capacity is exceeded — and released as soon as the soil takes
    the water again; the excess is booked as runoff. ``h_min`` likewise bounds drying.
    """

    q: float | Callable
    ponding: bool = True
    h_max: float = 0.0
    h_min: float | None = None
    kind = "flux"


@_register
@dataclass
class SeepageFace:
    """(c) Seepage face / open boundary: h ≤ ``h_max`` (0) after every step (eq. 71).

    Water removed by the limit leaves the domain and is booked as seepage outflow.
    """

    h_max: float = 0.0
    kind = "seepage_face"


@_register
@dataclass
class Spring:
    """(e) Spring boundary: total head H ≤ ``H_max`` on the selected particles."""

    H_max: float
    kind = "spring"


# ----------------------------------------------------------------------------------------------
# the scene
# ----------------------------------------------------------------------------------------------
@dataclass
class Scene:
    """What exists: particles, materials, initial state, boundary conditions, probes, outputs.

    Parameters
    ----------
    points, volumes, h : the particle set (N, d), (N,), scalar or (N,).
    region : (N,) int region id per particle (default 0).
    region_names : mapping id -> name.
    boundaries : mapping boundary name -> (N,) bool mask of the particles on it.
    mirror : optional (N,) int array: for a boundary particle of an impervious boundary the
        index of the soil particle it mirrors (eq. 74), −1 for every other particle.
    interfaces : optional callable ``cut(x_i, x_j) -> bool mask`` of pairs crossing an
        impermeable interface (e.g. ``Domain.pair_crosses_interface``).
    gravity : H = h + z if true, H = h otherwise (horizontal plane problems).
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray | float
    region: np.ndarray | None = None
    region_names: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)
    materials: dict = field(default_factory=dict)
    conditions: list = field(default_factory=list)
    initial: Callable | None = None
    output_times: np.ndarray | None = None
    probes: dict = field(default_factory=dict)
    gravity: bool = True
    mirror: np.ndarray | None = None
    interfaces: Callable | None = None
    name: str = "scene"

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float)
        if self.points.ndim == 1:
            self.points = self.points[:, None]
        n = len(self.points)
        self.volumes = np.broadcast_to(np.asarray(self.volumes, float), (n,)).copy()
        self.h = np.broadcast_to(np.asarray(self.h, float), (n,)).copy()
        self.region = np.zeros(n, np.int32) if self.region is None else np.asarray(
            self.region, np.int32)
        if self.mirror is not None:
            self.mirror = np.asarray(self.mirror, np.int64)
        ops.validate_particles(self.points, self.volumes, self.h)

    @classmethod
    def from_particles(cls, pset, *, layers: dict | None = None, interfaces=None, **kw):
        """A scene from a :class:`sphpetsc.generators.ParticleSet`.

        Boundary masks come from the set's named segments. Its boundary-particle layers
        (``pset.ghosts``) are appended as particles: ``layers`` maps a segment name to
        ``"mirror"`` (impervious boundary, eq. 74) or ``"prescribed"`` (they join the boundary
        mask ``<name>_layers`` for a prescribed-head condition). ``interfaces`` (a
        :class:`sphpetsc.geometry.Domain`) cuts the pairs crossing its interfaces.
        """
        pts, vol, h = pset.points, pset.volumes, pset.h
        region = np.where(pset.region_ids < 0, 0, pset.region_ids)
        n = len(pts)
        boundaries = {}
        for name in pset.boundary_names:
            mask = np.zeros(n, bool)
            mask[pset.tagged(name)] = True
            boundaries[name] = mask
        mirror = None
        g = pset.ghosts
        if layers and g is not None and len(g):
            keep = np.zeros(len(g), bool)
            roles = {}
            for seg, role in layers.items():
                if role not in ("mirror", "prescribed"):
                    raise InputError(f"layer role for {seg!r} must be 'mirror' or 'prescribed'")
                sel = g.tag == pset.boundary_names.index(seg)
                if not sel.any():
                    raise InputError(f"the particle set has no boundary layers on {seg!r}")
                keep |= sel
                roles[seg] = sel
            gi = np.flatnonzero(keep)
            pts = np.concatenate([pts, g.points[gi]])
            vol = np.concatenate([vol, g.volumes[gi]])
            h = np.concatenate([h, g.h[gi]])
            region = np.concatenate([region, region[g.link[gi]]])
            for name in boundaries:
                boundaries[name] = np.concatenate([boundaries[name], np.zeros(len(gi), bool)])
            mirror = np.full(len(pts), -1, np.int64)
            for seg, sel in roles.items():
                in_new = np.isin(gi, np.flatnonzero(sel))
                if layers[seg] == "mirror":
                    mirror[n + np.flatnonzero(in_new)] = g.link[gi[in_new]]
                else:
                    mask = np.zeros(len(pts), bool)
                    mask[n + np.flatnonzero(in_new)] = True
                    boundaries[f"{seg}_layers"] = mask
        cut = None
        if interfaces is not None and getattr(interfaces, "interfaces", None):
            cut = interfaces.pair_crosses_interface
        return cls(points=pts, volumes=vol, h=h, region=region, boundaries=boundaries,
                   mirror=mirror, interfaces=cut,
                   region_names=dict(enumerate(pset.region_names)), **kw)

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    @property
    def z(self) -> np.ndarray:
        """Elevation: the last coordinate."""
        return self.points[:, -1]

    def set_material(self, region: int | str, material: Material):
        """Assign a material to a region id, or to a region name of ``region_names``."""
        if isinstance(region, str):
            ids = [k for k, v in self.region_names.items() if v == region]
            if not ids:
                raise InputError(f"unknown region {region!r}; regions: "
                                 f"{', '.join(map(str, self.region_names.values())) or 'none'}")
            region = ids[0]
        self.materials[int(region)] = material

    def add_condition(self, boundary: str, condition, **params):
        """Add a boundary condition: an object, or a registered name with its parameters."""
        if isinstance(condition, str):
            if condition not in BOUNDARY_CONDITIONS:
                raise InputError(f"unknown boundary condition {condition!r}; valid: "
                                 f"{', '.join(BOUNDARY_CONDITIONS)}")
            condition = BOUNDARY_CONDITIONS[condition](**params)
        self.conditions.append((boundary, condition))

    def validate(self):
        """Check everything before any stepping starts; raise :class:`InputError`."""
        n = len(self.points)
        for rid in np.unique(self.region):
            if int(rid) not in self.materials:
                raise InputError(f"region {int(rid)} "
                                 f"({self.region_names.get(int(rid), 'unnamed')}) has no material")
        if not self.materials:
            raise InputError("the scene has no material")
        units = {m.time_unit for m in self.materials.values()}
        if len(units) != 1:
            raise InputError(f"materials use different permeability units: {sorted(units)}")
        for m in self.materials.values():
            if m.dim != self.dim:
                raise InputError(f"material {m.name!r} is {m.dim}D but the scene is {self.dim}D")
        for name, mask in self.boundaries.items():
            mask = np.asarray(mask, bool)
            if mask.shape != (n,):
                raise InputError(f"boundary {name!r}: mask must have shape ({n},)")
            if not mask.any():
                raise InputError(f"boundary {name!r} selects no particles")
        if len(self.boundaries) > 31:
            raise InputError("at most 31 named boundaries")
        for bname, cond in self.conditions:
            if bname not in self.boundaries:
                raise InputError(f"condition {cond.kind!r} on unknown boundary {bname!r}; "
                                 f"boundaries: {', '.join(sorted(self.boundaries)) or 'none'}")
            if getattr(type(cond), "kind", None) not in BOUNDARY_CONDITIONS:
                raise InputError(f"unknown boundary condition {cond!r}; valid: "
                                 f"{', '.join(BOUNDARY_CONDITIONS)}")
        if self.mirror is not None:
            if self.mirror.shape != (n,) or self.mirror.max() >= n:
                raise InputError("mirror must be an (N,) array of particle indices or -1")
            linked = self.mirror[self.mirror >= 0]
            if np.any(self.mirror[linked] >= 0):
                raise InputError("a mirror particle must link to a soil particle, not another "
                                 "mirror particle")
        if self.initial is None:
            raise InputError("the scene has no initial condition (initial=...)")
        if self.output_times is None or len(self.output_times) == 0:
            raise InputError("the scene has no output times")
        t = np.asarray(self.output_times, float)
        if np.any(np.diff(t) <= 0) or t[0] < 0:
            raise InputError(f"output times must be non-negative and increasing, got {t}")
        for pname, pt in self.probes.items():
            pt = np.asarray(pt, float)
            if pt.shape != (self.dim,):
                raise InputError(f"probe {pname!r} must be a point of dimension {self.dim}")
            d = np.linalg.norm(self.points - pt, axis=1).min()
            if d > 2 * self.h.max():
                raise InputError(f"probe {pname!r} at {pt.tolist()} selects no particle "
                                 f"(nearest is {d:.3g} away)")

    @property
    def time_unit(self) -> str:
        return next(iter(self.materials.values())).time_unit


# ----------------------------------------------------------------------------------------------
# constitutive state and terms
# ----------------------------------------------------------------------------------------------
@dataclass
class State:
    """Constitutive state of the owned particles for a pressure head h."""

    h: np.ndarray
    H: np.ndarray
    kr: np.ndarray  # relative permeability
    C: np.ndarray  # capacity C~ = C_l + n dS_r/dh (eq. 30)
    water: np.ndarray  # water per unit volume s(h) = n S_r + C_l h
    Sr: np.ndarray
    dkr: np.ndarray | None = None  # dk_r/dh (for Newton)
    dC: np.ndarray | None = None


class Retention:
    """Unsaturated soil curves per region: S_r(h), k_r(h), dS_r/dh (eqs. 31–32, 75)."""

    name = "retention"

    def __init__(self, materials: dict, region_index: dict):
        self.parts = [(materials[r].soil, materials[r].porosity, idx)
                      for r, idx in region_index.items() if materials[r].soil is not None]
        self.evaluations = 0

    def apply(self, st: State, *, derivatives: bool):
        self.evaluations += 1
        for soil, n, idx in self.parts:
            s = soil.state(st.h[idx])
            st.kr[idx] = s.relative_permeability
            st.Sr[idx] = s.saturation
            st.C[idx] += n * s.dsaturation_dh
            st.water[idx] += n * s.saturation - n  # relative to the saturated content
            if derivatives:
                st.dkr[idx] = s.drelative_permeability_dh
                eps = 1e-7 * np.maximum(1.0, np.abs(st.h[idx]))
                dS2 = (soil.dsaturation_dh(st.h[idx] + eps)
                       - soil.dsaturation_dh(st.h[idx] - eps)) / (2 * eps)
                st.dC[idx] = n * dS2


class FluxTerm:
    """∇·(k∇H) of eq. (57) with arithmetic-mean k (isotropic or anisotropic), eq. (72) on
    free-surface particles. The anisotropic form uses one Mat per built component."""

    def __init__(self, problem: "SeepageProblem"):
        self.pb = problem
        self.name = "anisotropic_flux" if problem.anisotropic else "isotropic_flux"
        p = problem.p
        self.kvec = {c: p.global_vector() for c in problem.ops.components}

    def k_components(self, kr: np.ndarray) -> dict:
        for c, kv in self.kvec.items():
            kv.getArray()[:] = kr * self.pb.ksat[:, c[0], c[1]]
        return self.kvec

    def apply(self, st: State, Hvec: PETSc.Vec, out: PETSc.Vec):
        self.pb.ops.div_k_grad(self.k_components(st.kr), Hvec, out, correct=self.pb.correct)


class HarmonicFluxTerm(FluxTerm):
    """Eq. (57) with the harmonic mean :math:`2k_ik_j/(k_i+k_j)` (pairwise; Section 3.3 notes
    it misbehaves for unsaturated flow — kept for comparison)."""

    def __init__(self, problem):
        super().__init__(problem)
        self.name = "harmonic_mean"
        ops_ = problem.ops
        if ops_.geom is None:
            raise InputError("harmonic averaging needs the pair geometry (keep_geometry=True)")

    def apply(self, st, Hvec, out):
        pb = self.pb
        p = pb.p
        g = pb.ops.geom
        H = Hvec.getArray(readonly=True)
        H_all = np.concatenate([H, p.ghost_values(H)])
        res = np.zeros(p.n_local)
        for c in pb.ops.components:
            kc = st.kr * pb.ksat[:, c[0], c[1]]
            k_all = np.concatenate([kc, p.ghost_values(kc)])
            ki, kj = k_all[g.row], k_all[g.col]
            with np.errstate(invalid="ignore", divide="ignore"):
                kbar = np.where(ki + kj > 0, 2 * ki * kj / (ki + kj), 0.0)
            W = pb.ops.W[c]
            indptr, indices, data = W.getValuesCSR()
            # W's local CSR rows follow the pair order of g (same pattern, sorted columns):
            # rebuild the per-pair weight by matching (row, global column)
            wmap = _csr_pair_values(indptr, indices, data, g, p.row_all)
            fac = 1.0 if c[0] == c[1] else 2.0
            res += fac * np.bincount(g.row, weights=wmap * kbar * (H_all[g.col] - H_all[g.row]),
                                     minlength=p.n_local)
            if pb.ops.corr[c] is not None:
                grad = [pb.gradient(Hvec, m) for m in range(p.dim)]
                b = sum(pb.ops.corr[c][m].getArray(readonly=True) * grad[m]
                        for m in range(p.dim))
                res -= fac * kc * b * pb.correct.getArray(readonly=True)
        out.getArray()[:] = res


def _csr_pair_values(indptr, indices, data, g, row_all):
    """Values of a local CSR (global columns) at the pairs (g.row, row_all[g.col])."""
    n = len(indptr) - 1
    rows = np.repeat(np.arange(n), np.diff(indptr))
    key_csr = rows.astype(np.int64) * (row_all.max() + 1) + indices
    key_pair = g.row.astype(np.int64) * (row_all.max() + 1) + row_all[g.col]
    order = np.argsort(key_csr)
    pos = np.searchsorted(key_csr[order], key_pair)
    return data[order][pos]


# ----------------------------------------------------------------------------------------------
# the discretised problem
# ----------------------------------------------------------------------------------------------
class SeepageProblem:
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
        opts = PETSc.Options("seepage_")
        self.scheme = opts.getString("scheme", scheme)
        self.kernel = opts.getString("kernel", kernel)
        self.averaging = opts.getString("averaging", averaging)
        if self.averaging not in ("arithmetic", "harmonic"):
            raise InputError(f"unknown averaging {self.averaging!r}; valid: arithmetic, harmonic")
        self.surface_weights = opts.getString("surface_weights", surface_weights)
        self.surface_threshold = opts.getReal("surface_threshold", 0.95)
        with _EV_SETUP:
            self._build()

    def _build(self):
        sc, comm = self.scene, self.comm
        n = len(sc.points)
        a, b = comm.rank * n // comm.size, (comm.rank + 1) * n // comm.size
        names = list(sc.boundaries)
        self.boundary_names = names
        tag = np.zeros(n, np.int32)
        for bit, name in enumerate(names):
            tag |= np.asarray(sc.boundaries[name], bool).astype(np.int32) << bit
        self.p = p = DistributedParticles(
            comm, sc.points[a:b], sc.volumes[a:b], sc.h[a:b], region=sc.region[a:b],
            tag=tag[a:b], gid=np.arange(a, b))
        mats = sc.materials
        self.needs_off = any(m.needs_off_diagonal for m in mats.values())
        self.anisotropic = any(m.is_anisotropic for m in mats.values())
        cut = None
        if sc.interfaces is not None:
            cut = lambda geom, x_all: sc.interfaces(x_all[geom.row], x_all[geom.col])  # noqa
        # prescribed-head particles are boundary data, not a free surface of the flow: the
        # conservative surface band is built only from free-surface particles that move
        fixed_bits = 0
        for bname, cond in sc.conditions:
            if isinstance(cond, PrescribedHead):
                fixed_bits |= 1 << names.index(bname)
        movable = (p.tag & fixed_bits) == 0
        if sc.mirror is not None:
            movable &= sc.mirror[p.gid] < 0
        kw = {"keep_geometry": True} if self.averaging == "harmonic" else {}
        kw["surface_candidates"] = movable
        self.ops = SPHOperators(p, scheme=self.scheme, kernel=self.kernel,
                                anisotropic=self.needs_off, cut=cut,
                                surface_weights=self.surface_weights,
                                surface_threshold=self.surface_threshold, **kw)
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
        self.retention = Retention(mats, self.region_index) if any(
            m.soil is not None for m in mats.values()) else None
        self.free_surface = self.ops.free_surface
        self.correct = p.global_vector(np.where(self.free_surface, 0.0, 1.0))
        self.flux = HarmonicFluxTerm(self) if self.averaging == "harmonic" else FluxTerm(self)
        # mirror particles (eq. 74): copy H and k of the linked soil particle each evaluation
        self.mirror = np.zeros(p.n_local, bool)
        self._mirror_scatter = None
        if sc.mirror is not None:
            link = sc.mirror[p.gid]
            self.mirror = link >= 0
            ao = PETSc.AO().createBasic(p.gid.astype(PETSc.IntType), p.rows.astype(
                PETSc.IntType), comm=comm)
            src_rows = ao.app2petsc(link[self.mirror].astype(PETSc.IntType))
            self.mirror_link_rows = np.asarray(src_rows, dtype=np.int64)
            self._mirror_buf = PETSc.Vec().createSeq(int(self.mirror.sum()))
            is_from = PETSc.IS().createGeneral(src_rows, comm=PETSc.COMM_SELF)
            self._mirror_scatter = PETSc.Scatter().create(
                p.global_vector(), is_from, self._mirror_buf, None)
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
        self.effects = self._effects()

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
        if sc.interfaces is not None:
            eff.append("interface_cut")
        if self.comm.allreduce(int(self.mirror.sum())):
            eff.append("mirror_boundary")
        eff += [f"{c.kind}:{b}" for b, c in sc.conditions]
        return eff

    def option_values(self) -> dict:
        return {"-seepage_scheme": self.scheme, "-seepage_kernel": self.kernel,
                "-seepage_averaging": self.averaging,
                "-seepage_surface_weights": self.surface_weights,
                "-seepage_surface_threshold": self.surface_threshold}

    # ---- evaluation -----------------------------------------------------------------------
    def state(self, h: np.ndarray, *, derivatives: bool = False) -> State:
        """Constitutive state (k_r, C̃, water content) of the owned particles."""
        n = len(h)
        st = State(h=h, H=h + self.gravity_z, kr=np.ones(n), C=self.Cl.copy(),
                   water=self.Cl * h + self.porosity, Sr=np.ones(n),
                   dkr=np.zeros(n) if derivatives else None,
                   dC=np.zeros(n) if derivatives else None)
        if self.retention is not None:
            self.retention.apply(st, derivatives=derivatives)
        return st

    def _mirror(self, st: State, Hvec: PETSc.Vec):
        """Eq. (74): mirror particles take H and k of their soil particle."""
        if self._mirror_scatter is None:
            return
        Hvec.getArray()[:] = st.H
        self._mirror_scatter.scatter(Hvec, self._mirror_buf)
        Hm = self._mirror_buf.getArray(readonly=True).copy()
        tmp = self._g
        tmp.getArray()[:] = st.kr
        self._mirror_scatter.scatter(tmp, self._mirror_buf)
        st.H[self.mirror] = Hm
        st.kr[self.mirror] = self._mirror_buf.getArray(readonly=True)

    def divergence(self, st: State, out: PETSc.Vec) -> PETSc.Vec:
        """∇·(k∇H) (eq. 57/72) of a state, per owned particle (water per volume per time)."""
        self._mirror(st, self._H)
        self._H.getArray()[:] = st.H
        self.flux.apply(st, self._H, out)
        return out

    def sources(self, t: float) -> np.ndarray:
        """Boundary flux sources q A_i / V_i (water per volume per time)."""
        src = np.zeros(self.p.n_local)
        for _, cond, idx in self.bc:
            if isinstance(cond, Flux):
                src[idx] += _as_function(cond.q)(t) * self.flux_area[idx] / self.p.volume[idx]
        return src

    def boundary_inflow_rate(self, t: float) -> float:
        """Total prescribed-flux inflow (volume per time per unit width)."""
        local = 0.0
        for _, cond, idx in self.bc:
            if isinstance(cond, Flux):
                local += float((_as_function(cond.q)(t) * self.flux_area[idx]).sum())
        return self.comm.allreduce(local)

    def fixed_exchange_rate(self, st: State) -> float:
        """Water entering the domain through prescribed-head particles per unit time.

        The pair fluxes of eq. (57) from prescribed-head particles j into free particles i,
        as the receiving particles see them,

        .. math:: Q_{in} = \sum_{i\,\text{free}} V_i \sum_{j\,\text{fixed}} w_{ij}\,
                  \bar k_{ij} (H_j - H_i),

        evaluated with the column-restricted Mats :math:`W_f = W\,\mathrm{diag}(\chi_{fixed})`
        in the arithmetic-mean split. Whatever else changes the storage (the first-derivative
        correction of eq. 57 and any pair asymmetry of disordered sets) is not booked here and
        shows up as the balance error.
        """
        if not self.comm.allreduce(int((self.fixed & ~self.mirror).any())):
            return 0.0
        p = self.p
        if getattr(self, "_W_fixed", None) is None:
            chi = p.global_vector((self.fixed & ~self.mirror).astype(float))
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
        return self.comm.allreduce(float((p.volume * total)[free].sum()))

    def fixed_values(self, t: float, h: np.ndarray):
        """Set prescribed heads (in place)."""
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                h[idx] = cond.value(t, self.z[idx], self.p.x[idx])

    def limits(self) -> list:
        """The (index, upper bound function, balance key) of every switching boundary."""
        out = []
        for _, cond, idx in self.bc:
            if isinstance(cond, SeepageFace):
                out.append((idx, lambda t, i=idx, c=cond: np.full(len(i), c.h_max),
                            "seepage_out"))
            elif isinstance(cond, Spring):
                out.append((idx, lambda t, i=idx, c=cond: c.H_max - self.z[i], "spring_out"))
            elif isinstance(cond, Flux) and cond.ponding:
                out.append((idx, lambda t, i=idx, c=cond: np.full(len(i), c.h_max), "runoff"))
        return out

    def apply_limits(self, t: float, h: np.ndarray, balance: dict):
        """Seepage face, ponding and spring limits after a step; book the removed water."""
        V = self.p.volume
        for idx, upper, key in self.limits():
            lim = upper(t)
            over = h[idx] > lim
            if over.any():
                j = idx[over]
                w_before = self._water_at(j, h[j])
                h[j] = lim[over]
                balance[key] += float((V[j] * (w_before - self._water_at(j, h[j]))).sum())
        for _, cond, idx in self.bc:
            if isinstance(cond, Flux) and cond.h_min is not None:
                h[idx] = np.maximum(h[idx], cond.h_min)

    def _water_at(self, idx: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Water per volume s(h) at the particles ``idx`` only."""
        w = self.Cl[idx] * h + self.porosity[idx]
        if self.retention is not None:
            for soil, n, ridx in self.retention.parts:
                sel = np.isin(idx, ridx)
                if sel.any():
                    w[sel] += n * soil.saturation(h[sel]) - n
        return w

    def storage(self, h: np.ndarray) -> float:
        """Water in the domain (counted particles), per unit width."""
        st = self.state(h)
        return self.comm.allreduce(float((self.p.volume * st.water)[self.counted].sum()))

    def gradient(self, f: PETSc.Vec, m: int) -> np.ndarray:
        self.ops.gradient(f, m, self._g)
        return self._g.getArray(readonly=True).copy()

    def discharge(self, st: State) -> np.ndarray:
        """Specific discharge q = −k∇H by eq. (60): the pair-averaged permeability,

        .. math:: \\mathbf{q}_i = -\\sum_j V_j \\bar{\\mathbf{k}}_{ij} (H_j - H_i)
                  \\tilde\\nabla_i W_{ij}
                  = -\\tfrac12[\\mathbf{k}_i G H + G(\\mathbf{k} H) - H\\, G\\mathbf{k}]_i ,

        which balances the flux between i and j (Darcy sign: q points down the head gradient).
        """
        p = self.p
        d = p.dim
        H = p.global_vector(st.H)
        q = np.zeros((p.n_local, d))
        for m in range(d):
            for n in range(d):
                kc = st.kr * self.ksat[:, m, n]
                if not np.any(kc):
                    continue
                kv = p.global_vector(kc)
                kh = p.global_vector(kc * st.H)
                gH = self.gradient(H, n)
                gkH = self.gradient(kh, n)
                gk = self.gradient(kv, n)
                q[:, m] -= 0.5 * (kc * gH + gkH - st.H * gk)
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
        bound. Global minimum over free particles.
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
        bad = ~np.isfinite(h)
        if self.comm.allreduce(int(bad.sum())):
            i = int(self.p.gid[np.argmax(bad)]) if bad.any() else -1
            i = self.comm.allreduce(i, op=MPI.MAX)
            raise SolverError(f"non-finite pressure head at step {step}, t = {t:g} "
                              f"{self.scene.time_unit}, particle {i}; last good output kept")


def _describe(comm, title: str, values: dict):
    if comm.rank == 0:
        print(f"sphpetsc {title} options (current values):")
        for k, v in values.items():
            print(f"  {k} <{v}>")


# ----------------------------------------------------------------------------------------------
# output and water balance shared by the solvers
# ----------------------------------------------------------------------------------------------
class RunRecorder:
    """Outputs (HDF5/XDMF, probes) and the water balance at every output time."""

    KEYS = ("boundary_in", "flux_in", "runoff", "seepage_out", "spring_out")

    def __init__(self, pb: SeepageProblem, outdir, h0: np.ndarray):
        from .io import ProbeWriter, RunWriter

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


# ----------------------------------------------------------------------------------------------
# the explicit solver
# ----------------------------------------------------------------------------------------------
class ExplicitSolver:
    """Explicit time stepping of eq. (57) (eq. 72 on free-surface particles) as a PETSc TS.

    The default TS type is the paper's eqs. (62)-(65), a python TS: for this first-order
    system the staggered update :math:`h_{n+1/2} = h_{n-1/2} + \\Delta t\\,(dh/dt)_n` with the
    rate from the latest state is a forward step whose stability limit is eq. (66),

    .. math:: \\Delta t \\le C_{CFL} \\min_i \\tilde C_i \\hbar_i^2 / k_i ,

    recomputed every step as C̃ and k change (k_i the largest eigenvalue of the current
    permeability; the paper writes k_sat, the bound for the saturated state). ``-ts_type
    euler|rk|ssp`` select PETSc's own explicit integrators with the same right-hand side; dt is
    still capped by eq. (66) and the switching boundaries are applied after each step (the
    balance books boundary exchange at the step's start rate, exact for the leap-frog only).

    Options: ``-seepage_cfl`` (0.1), ``-seepage_progress`` (seconds between progress lines),
    plus those of :class:`SeepageProblem`.
    """

    def __init__(self, scene: Scene | SeepageProblem, *, comm=None, cfl: float = 0.1, **kw):
        self.pb = scene if isinstance(scene, SeepageProblem) else SeepageProblem(
            scene, comm=comm, **kw)
        opts = PETSc.Options("seepage_")
        self.cfl = opts.getReal("cfl", cfl)
        self.progress_every = opts.getReal("progress", 5.0)
        self.scene, self.p, self.comm = self.pb.scene, self.pb.p, self.pb.comm
        self.effects = self.pb.effects
        self.ops = self.pb.ops
        self.scheme = self.pb.scheme

    def describe(self):
        """Print the solver's own options (``-help``) on rank 0."""
        _describe(self.comm, "explicit solver", {
            "-seepage_integrator": "explicit", "-seepage_cfl": self.cfl,
            "-seepage_progress": self.progress_every, **self.pb.option_values()})

    def rate(self, t: float, hvec: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """dh/dt = (∇·(k∇H) + sources) / C̃; zero on fixed and mirror particles."""
        with _EV_RATE:
            pb = self.pb
            h = hvec.getArray(readonly=True)
            st = pb.state(h)
            div = pb.divergence(st, out)
            d = div.getArray()
            self._last_div = d.copy()
            self._last_state = st
            r = (d + pb.sources(t)) / st.C
            r[pb.fixed] = 0.0
            d[:] = r
        return out

    def run(self, outdir=None, *, t_end: float | None = None) -> dict:
        pb, sc, comm = self.pb, self.scene, self.comm
        times = np.asarray(sc.output_times, float)
        t_end = times[-1] if t_end is None else t_end
        hvec = self.p.global_vector(sc.initial(self.p.x))
        h = hvec.getArray()
        h[pb.mirror] = 0.0
        pb.fixed_values(0.0, h)
        rec = RunRecorder(pb, outdir, h)
        pb.apply_limits(0.0, h, rec.balance)
        rec.storage0 = pb.storage(h)
        ts = PETSc.TS().create(comm=comm)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setRHSFunction(lambda ts_, t, u, f: self.rate(t, u, f), self.p.global_vector())
        ts.setType("python")
        ts.setPythonContext(_LeapFrog(self))
        ts.setTime(0.0)
        ts.setMaxTime(t_end)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(pb.stable_dt(h, self.cfl))
        ts.setSolution(hvec)
        ts.setFromOptions()
        self.ts = ts
        state = {"steps": 0, "next_out": 0, "t_wall0": time.perf_counter(), "last": 0.0,
                 "t_prev": 0.0}
        self._step_exchange = None

        def monitor(ts_, step, t, u):
            hh = u.getArray()
            if step > 0:
                dt = t - state["t_prev"]
                if self._step_exchange is None:  # a PETSc TS type: book at the end rate
                    self.rate(t, u, self._tmp)
                    self._step_exchange = (pb.boundary_inflow_rate(t),
                                           pb.fixed_exchange_rate(self._last_state))
                fin, bin_ = self._step_exchange
                rec.balance["flux_in"] += fin * dt
                rec.balance["boundary_in"] += bin_ * dt
                self._step_exchange = None
                pb.fixed_values(t, hh)
                pb.apply_limits(t, hh, rec.balance)
            state["t_prev"] = t
            pb.check_finite(hh, step, t)
            state["steps"] = step
            while state["next_out"] < len(times) and t >= times[state["next_out"]] * (1 - 1e-12):
                rec.output(float(times[state["next_out"]]), hh)
                state["next_out"] += 1
            dt = pb.stable_dt(hh, self.cfl)
            if state["next_out"] < len(times):
                dt = min(dt, times[state["next_out"]] - t)
            ts_.setTimeStep(max(dt, 1e-300))
            wall = time.perf_counter() - state["t_wall0"]
            if comm.rank == 0 and wall - state["last"] >= self.progress_every:
                state["last"] = wall
                print(f"[sphpetsc] t = {t:.6g} {sc.time_unit}  dt = {dt:.3g}  steps = {step}  "
                      f"wall = {wall:.1f} s", flush=True)

        self._tmp = self.p.global_vector()
        ts.setMonitor(monitor)
        t0 = time.perf_counter()
        ts.solve(hvec)
        wall = time.perf_counter() - t0
        summary = {
            "case": sc.name, "time_unit": sc.time_unit, "integrator": ts.getType(),
            "scheme": pb.scheme, "kernel": pb.kernel, "averaging": pb.averaging,
            "surface_weights": pb.surface_weights, "cfl": self.cfl, "wall_time": wall,
            "steps": state["steps"], "rejected_steps": 0, "active_effects": pb.effects,
            "retention_evaluations": pb.retention.evaluations if pb.retention else 0,
            "partition": self.p.summary(),
        }
        rec.close(summary)
        self.h_final = hvec.getArray(readonly=True).copy()
        self.summary = summary
        return summary

    def book_step(self, t: float):
        """Boundary exchange rates of the step starting at t (leap-frog: from its rate)."""
        self._step_exchange = (self.pb.boundary_inflow_rate(t),
                               self.pb.fixed_exchange_rate(self._last_state))


class _LeapFrog:
    """The paper's explicit update, eq. (62), as a python TS: h += dt * dh/dt."""

    def __init__(self, solver: ExplicitSolver):
        self.solver = solver
        self.f = None

    def step(self, ts):
        t, dt = ts.getTime(), ts.getTimeStep()
        u = ts.getSolution()
        if self.f is None:
            self.f = u.duplicate()
        self.solver.rate(t, u, self.f)
        self.solver.book_step(t)
        u.axpy(dt, self.f)
        ts.setTime(t + dt)
