"""The Scene: what exists (particles, regions, materials, conditions, initial state, outputs).

A scene only declares; :class:`sphpetsc.problem.SeepageProblem` discretises it and a solver of
:mod:`sphpetsc.time` advances it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..errors import InputError
from ..sph import operators as ops
from .conditions import BOUNDARY_CONDITIONS, make_condition
from .materials import Material

if TYPE_CHECKING:
    from .generated import LocalParticles

__all__ = ["Scene", "check_common"]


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
        index of the soil particle it mirrors (eq. 74), −1 for every other particle. A mirror
        particle on a boundary with a :class:`~sphpetsc.scene.conditions.PrescribedHead` is a
        *reflected head* instead: the mirror image of its soil particle across the boundary,
        holding 2 H_b − H of it, so that the head acts at the boundary (docs/boundaries.md).
    interfaces : optional callable ``cut(x_i, x_j) -> bool mask`` of pairs crossing an
        impermeable interface (e.g. ``Domain.pair_crosses_interface``).
    gravity : H = h + z if true, H = h otherwise (horizontal plane problems).
    domain : optional :class:`~sphpetsc.scene.geometry.Domain` (2D) or
        :class:`~sphpetsc.scene.geometry.Interval` (1D) the particles fill. With it the set-up
        reports how well the particle volumes tile it and refuses particles outside it that
        carry no boundary condition (boundary layers carry one).
    precedence : boundary names in order of precedence. Boundaries with conditions may not
        share particles, unless both are listed here: a shared particle then keeps only the
        condition of the boundary listed first (for example ``("upstream", "crest")``: the
        corner particle holds the upstream head, not the crest's seepage-face limit).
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
    domain: object | None = None
    precedence: tuple = ()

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
        self.precedence = tuple(self.precedence)
        ops.validate_particles(self.points, self.volumes, self.h)

    @classmethod
    def from_particles(cls, pset, *, layers: dict | None = None, interfaces=None, **kw):
        """A scene from a :class:`sphpetsc.sph.generators.ParticleSet`.

        Boundary masks come from the set's named segments. Its boundary-particle layers
        (``pset.ghosts``) are appended as particles: ``layers`` maps a segment name to
        ``"mirror"`` (impervious boundary, eq. 74) or ``"prescribed"`` (they join the boundary
        mask ``<name>_layers`` for a prescribed-head condition). ``interfaces`` (a
        :class:`sphpetsc.scene.geometry.Domain`) cuts the pairs crossing its interfaces.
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
        self.conditions.append((boundary, make_condition(condition, **params)))

    def validate(self):
        """Check everything before any stepping starts; raise :class:`InputError`."""
        n = len(self.points)
        for rid in np.unique(self.region):
            if int(rid) not in self.materials:
                raise InputError(f"region {int(rid)} "
                                 f"({self.region_names.get(int(rid), 'unnamed')}) has no material")
        check_common(self)
        for name, mask in self.boundaries.items():
            mask = np.asarray(mask, bool)
            if mask.shape != (n,):
                raise InputError(f"boundary {name!r}: mask must have shape ({n},)")
            if not mask.any():
                raise InputError(f"boundary {name!r} selects no particles")
        if self.mirror is not None:
            if self.mirror.shape != (n,) or self.mirror.max() >= n:
                raise InputError("mirror must be an (N,) array of particle indices or -1")
            linked = self.mirror[self.mirror >= 0]
            if np.any(self.mirror[linked] >= 0):
                raise InputError("a mirror particle must link to a soil particle, not another "
                                 "mirror particle")
        self._check_overlaps()
        for pname, pt in self.probes.items():
            pt = np.asarray(pt, float)
            d = np.linalg.norm(self.points - pt, axis=1).min()
            if d > 2 * self.h.max():
                raise InputError(f"probe {pname!r} at {pt.tolist()} selects no particle "
                                 f"(nearest is {d:.3g} away)")

    def local_particles(self, comm) -> "LocalParticles":
        """This rank's contiguous slice of the particles (the problem then partitions them)."""
        from .generated import LocalParticles

        n = len(self.points)
        a, b = comm.rank * n // comm.size, (comm.rank + 1) * n // comm.size
        masks = {**self.boundaries, **self.condition_masks()}  # precedence applied
        return LocalParticles(
            x=self.points[a:b], volume=self.volumes[a:b], h=self.h[a:b],
            region=self.region[a:b], gid=np.arange(a, b, dtype=np.int64),
            masks={k: np.asarray(m, bool)[a:b] for k, m in masks.items()},
            mirror=None if self.mirror is None else self.mirror[a:b], n_global=n)

    @property
    def interface_cut(self):
        return self.interfaces

    def _check_overlaps(self):
        """Boundaries with conditions may not share particles (unless :attr:`precedence`).
        One condition per boundary and the precedence names are checked by
        :func:`check_common` before this runs."""
        with_cond: dict[str, list[str]] = {}
        for bname, cond in self.conditions:
            with_cond.setdefault(bname, []).append(cond.kind)
        names = list(with_cond)
        masks = {b: np.asarray(self.boundaries[b], bool) for b in names}
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                both = np.flatnonzero(masks[a] & masks[b])
                if both.size and not (a in self.precedence and b in self.precedence):
                    ids = ", ".join(map(str, both[:8])) + (", ..." if both.size > 8 else "")
                    raise InputError(
                        f"boundaries {a!r} ({with_cond[a][0]}) and {b!r} ({with_cond[b][0]}) "
                        f"share {both.size} particle(s) (ids {ids}); make the masks disjoint, "
                        f"or say which wins with Scene(precedence=({a!r}, {b!r}))")
        if self.mirror is not None:
            for b in names:
                if with_cond[b][0] in ("prescribed_head", "flux", "free_drainage",
                                       "seepage_face"):
                    continue  # reflected heads; a flux through reflected copies
                bad = np.flatnonzero(masks[b] & (self.mirror >= 0))
                if bad.size:
                    raise InputError(f"boundary {b!r} ({with_cond[b][0]}) includes mirror "
                                     f"particles (ids {', '.join(map(str, bad[:8]))}): eq. (74) "
                                     f"particles copy their soil particle and carry no condition other than a "
                                     f"prescribed head, a flux or free drainage")

    def condition_masks(self) -> dict[str, np.ndarray]:
        """The particles each condition acts on, after :attr:`precedence` (disjoint)."""
        order = sorted({b for b, _ in self.conditions},
                       key=lambda b: (self.precedence.index(b) if b in self.precedence
                                      else len(self.precedence)))
        taken = np.zeros(len(self.points), bool)
        out = {}
        for b in order:
            m = np.asarray(self.boundaries[b], bool) & ~taken
            taken |= m
            out[b] = m
        return out

    @property
    def time_unit(self) -> str:
        return next(iter(self.materials.values())).time_unit


def check_common(scene, n_regions: int | None = None) -> None:
    """The checks every kind of scene shares (materials, conditions, initial state, times)."""
    if not scene.materials:
        raise InputError("the scene has no material")
    if n_regions is not None:
        for rid in range(n_regions):
            if rid not in scene.materials:
                raise InputError(f"region {rid} ({scene.region_names.get(rid, 'unnamed')}) has "
                                 f"no material")
    units = {m.time_unit for m in scene.materials.values()}
    if len(units) != 1:
        raise InputError(f"materials use different permeability units: {sorted(units)}")
    for m in scene.materials.values():
        if m.dim != scene.dim:
            raise InputError(f"material {m.name!r} is {m.dim}D but the scene is {scene.dim}D")
    if len(scene.boundaries) > 31:
        raise InputError("at most 31 named boundaries")
    kinds: dict[str, list[str]] = {}
    for bname, cond in scene.conditions:
        if bname not in scene.boundaries:
            raise InputError(f"condition {cond.kind!r} on unknown boundary {bname!r}; "
                             f"boundaries: {', '.join(sorted(scene.boundaries)) or 'none'}")
        if getattr(type(cond), "kind", None) not in BOUNDARY_CONDITIONS:
            raise InputError(f"unknown boundary condition {cond!r}; valid: "
                             f"{', '.join(BOUNDARY_CONDITIONS)}")
        kinds.setdefault(bname, []).append(cond.kind)
    for bname, ks in kinds.items():
        if len(ks) > 1:
            raise InputError(f"boundary {bname!r} has {len(ks)} conditions ({', '.join(ks)}); "
                             f"give each its own boundary (a flux boundary limits itself with "
                             f"Flux(ponding=True))")
    for name in scene.precedence:
        if name not in scene.boundaries:
            raise InputError(f"precedence names unknown boundary {name!r}; boundaries: "
                             f"{', '.join(sorted(scene.boundaries))}")
    if scene.initial is None:
        raise InputError("the scene has no initial condition (initial=...)")
    if scene.output_times is None or len(scene.output_times) == 0:
        raise InputError("the scene has no output times")
    t = np.asarray(scene.output_times, float)
    if not np.all(np.isfinite(t)):
        raise InputError(f"output times must be finite, got {t.tolist()}")
    if np.any(np.diff(t) <= 0) or t[0] < 0:
        raise InputError(f"output times must be non-negative and increasing, got {t}")
    if t[-1] <= 0:
        raise InputError(f"the last output time (the end of the run) must be > 0, got {t[-1]}")
    for bname, cond in scene.conditions:
        check = getattr(cond, "check", None)
        if check is not None:
            check(bname)
    for pname, pt in scene.probes.items():
        pt = np.asarray(pt, float)
        if pt.shape != (scene.dim,) or not np.all(np.isfinite(pt)):
            raise InputError(f"probe {pname!r} must be a finite point of dimension {scene.dim}")
