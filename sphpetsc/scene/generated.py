"""A scene described by its geometry, built on every rank for the particles that rank owns.

:class:`DomainScene` is the form for large problems: nothing in it is per particle. It holds
the domain (polygons, regions, named boundary segments, interfaces), a particle generator
(:class:`Lattice`, :class:`Voronoi`, :class:`MultiRes`), boundary-particle layers, boundaries
named by selectors (:mod:`sphpetsc.scene.selectors`), materials per region, conditions, the
initial state, probes and output times. When the problem is set up, every rank generates its
share of the particles (:mod:`sphpetsc.sph.generators.parallel`) and evaluates the selectors on
it: no rank ever allocates an array of all N particles. The same case file runs unchanged from
10^3 to 10^6 and more particles; :class:`~sphpetsc.scene.scene.Scene` (explicit arrays) stays
for small scenes and tests.

Example (the paper's Example 2)::

    domain = Domain.rectangle(0.0, 0.0, 1.62, 3.22)
    scene = DomainScene(
        domain=domain, particles=Lattice(spacing=0.06),
        boundaries={"upstream": on("left"),
                    "pool": on("right") & below(0.48) & ~on("left"),
                    "face": (on("right") & above(0.48)) | (on("top") & ~on("left"))},
        initial=hydrostatic_below(trial_line), output_times=[...])
    scene.set_material("domain", material)
    scene.add_condition("upstream", PrescribedHead(H=3.22))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import InputError
from .conditions import make_condition
from .geometry import Domain
from .materials import Material
from .selectors import ParticleView, Selector, as_selector

__all__ = ["DomainScene", "Lattice", "Voronoi", "MultiRes", "LocalParticles"]

#: particles within this many sqrt(V) of a boundary segment lie on it (the generators' rule)
TAG_WIDTH = 0.75


@dataclass(frozen=True)
class Lattice:
    """A square lattice of cell centres, spacing ``spacing`` (optionally jittered by
    ±``jitter``·spacing, seeded per particle), h = ``h_factor``·spacing."""

    spacing: float
    jitter: float = 0.0
    seed: int = 0
    h_factor: float = 1.3

    def check(self):
        if not (self.spacing > 0 and math.isfinite(self.spacing)):
            raise InputError(f"Lattice(spacing={self.spacing!r}): must be > 0 and finite")
        if not 0 <= self.jitter < 0.5:
            raise InputError(f"Lattice(jitter={self.jitter!r}): must be in [0, 0.5)")


@dataclass(frozen=True)
class Voronoi:
    """``n`` Lloyd-relaxed Voronoi particles (Table 2), ``iterations`` relaxations;
    h = 1.3 sqrt(V_max) (``h_rule`` "global")."""

    n: int
    seed: int = 0
    iterations: int = 15
    tol: float = 1e-3
    h_rule: str = "global"
    h_factor: float = 1.3

    def check(self):
        if int(self.n) != self.n or self.n < 3:
            raise InputError(f"Voronoi(n={self.n!r}): need an integer >= 3")


@dataclass(frozen=True)
class MultiRes:
    """Multi-resolution weighted Voronoi particles (Fig. 8, Example 5): ``counts`` start
    points per region, free to cross region borders during the relaxation, density smoothed
    over ``transition`` (default four times the coarsest spacing); h per region."""

    counts: dict
    seed: int = 0
    iterations: int = 15
    tol: float = 1e-3
    transition: float | None = None
    h_rule: str = "region"
    h_factor: float = 1.3

    def check(self):
        for r, c in self.counts.items():
            if int(c) != c or c < 1:
                raise InputError(f"MultiRes: count of region {r!r} must be a positive integer")


@dataclass
class LocalParticles:
    """The particles one rank holds before partitioning, as the problem consumes them.

    ``mirror``: -1 for an ordinary particle, the global id of the soil particle a mirror
    particle copies (eq. 74), or -2 for "the nearest soil particle" (resolved after the
    partition, from the halo).
    """

    x: np.ndarray
    volume: np.ndarray
    h: np.ndarray
    region: np.ndarray
    gid: np.ndarray
    masks: dict
    mirror: np.ndarray | None
    n_global: int


@dataclass
class DomainScene:
    """What exists, described by geometry; particles are generated where they are owned.

    Parameters
    ----------
    domain : the :class:`~sphpetsc.scene.geometry.Domain` (2D).
    particles : :class:`Lattice`, :class:`Voronoi` or :class:`MultiRes`.
    boundaries : name -> selector (``on("left") & below(0.48)``, a segment name, or a
        predicate of the coordinates). Default: every boundary segment of the domain.
    layers : segment name -> ``"prescribed"`` (three layers of boundary particles outside the
        segment, joining the boundary ``<segment>_layers``), ``"mirror"`` (an impervious
        boundary, eq. 74: each layer particle copies its nearest soil particle) or
        ``"reflected"``: the mirror images across the segment of the soil particles within
        their kernel support of it, joining ``<segment>_layers``; a
        :class:`~sphpetsc.scene.conditions.PrescribedHead` on that boundary then acts at the
        segment itself (each image holds 2 H_b − H of its soil particle), and the soil
        particles next to it keep their full volumes, which tile the domain.
    interfaces : cut the pairs crossing the domain's interfaces (eq. 73).
    initial, output_times, probes, gravity, name, precedence : as for
        :class:`~sphpetsc.scene.scene.Scene`.
    """

    domain: Domain
    particles: object
    boundaries: dict | None = None
    layers: dict = field(default_factory=dict)
    interfaces: bool = True
    initial: Callable | None = None
    output_times: np.ndarray | None = None
    probes: dict = field(default_factory=dict)
    gravity: bool = True
    name: str = "scene"
    precedence: tuple = ()
    materials: dict = field(default_factory=dict)
    conditions: list = field(default_factory=list)
    layer_count: int = 3

    def __post_init__(self):
        if not isinstance(self.domain, Domain):
            raise InputError("DomainScene needs a sphpetsc.scene.geometry.Domain")
        if not hasattr(self.particles, "check"):
            raise InputError("DomainScene(particles=...) takes Lattice(...), Voronoi(...) or "
                             "MultiRes(...)")
        self.particles.check()
        if self.boundaries is None:
            self.boundaries = {name: name for name in self.domain.boundary_names}
        self.boundaries = {name: as_selector(s) for name, s in self.boundaries.items()}
        for seg, role in self.layers.items():
            if role not in ("prescribed", "mirror", "reflected"):
                raise InputError(f"layers[{seg!r}] must be 'prescribed', 'mirror' or "
                                 f"'reflected', got {role!r}")
            self.domain.boundary(seg)  # raises for an unknown segment
            if role in ("prescribed", "reflected"):
                self.boundaries[f"{seg}_layers"] = _LayerSelector(seg)
        self.precedence = tuple(self.precedence)
        self.region_names = dict(enumerate(self.domain.region_names))

    # ---- declaring ------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return 2

    @property
    def time_unit(self) -> str:
        return next(iter(self.materials.values())).time_unit

    @property
    def mirror(self):
        """Mirror particles exist iff some layer is a mirror or reflected layer (a global
        fact)."""
        return "mirror" in self.layers.values() or "reflected" in self.layers.values()

    def set_material(self, region: int | str, material: Material):
        """Assign a material to a region of the domain (name or index)."""
        if isinstance(region, str):
            if region not in self.domain.region_names:
                raise InputError(f"unknown region {region!r}; regions: "
                                 f"{', '.join(self.domain.region_names)}")
            region = self.domain.region_names.index(region)
        self.materials[int(region)] = material

    def add_condition(self, boundary: str, condition, **params):
        """Add a boundary condition: an object, or a registered name with its parameters."""
        self.conditions.append((boundary, make_condition(condition, **params)))

    @property
    def interface_cut(self):
        if self.interfaces and self.domain.interfaces:
            return self.domain.pair_crosses_interface
        return None

    def validate(self):
        """Checks that need no particles (the rest is collective, in the problem set-up)."""
        from .scene import check_common

        check_common(self, n_regions=len(self.domain.region_names))
        for name, sel in self.boundaries.items():
            for kind, ref in sel.names():
                if kind == "segment" and ref not in self.domain.boundary_names:
                    raise InputError(f"boundary {name!r}: on({ref!r}) names no boundary segment; "
                                     f"segments: {', '.join(self.domain.boundary_names)}")
                if kind == "region" and ref not in self.domain.region_names:
                    raise InputError(f"boundary {name!r}: region({ref!r}) names no region")
                if kind == "images" and self.layers.get(ref) != "reflected":
                    raise InputError(f"boundary {name!r}: images({ref!r}) needs "
                                     f"layers={{{ref!r}: 'reflected'}}")

    # ---- building (collective) ---------------------------------------------------------------
    def local_particles(self, comm) -> LocalParticles:
        """Generate this rank's particles and evaluate the boundary selectors on them."""
        from ..sph.generators import parallel

        spec, dom = self.particles, self.domain
        layer_dx = None
        if isinstance(spec, Lattice):
            x, vol, h, gid = parallel.lattice_local(comm, dom, spec.spacing, jitter=spec.jitter,
                                                    seed=spec.seed, h_factor=spec.h_factor)
            layer_dx = spec.spacing
        elif isinstance(spec, Voronoi):
            counts = ({dom.region_names[0]: int(spec.n)} if len(dom.region_names) == 1
                      else _split_counts(dom, int(spec.n)))
            x, vol, h, gid, _ = parallel.voronoi_local(
                comm, dom, counts=counts, seed=spec.seed, max_iter=spec.iterations,
                tol=spec.tol, h_rule=spec.h_rule, h_factor=spec.h_factor)
        elif isinstance(spec, MultiRes):
            x, vol, h, gid = _multires_local(comm, dom, spec)
        else:
            raise InputError(f"unknown particle generator {spec!r}")
        n_real = comm.allreduce(len(x))
        region = dom.region_ids(x) if len(x) else np.zeros(0, np.int32)
        region = np.where(region < 0, 0, region).astype(np.int32)
        tags = dom.boundary_tags(x, TAG_WIDTH * np.sqrt(vol)) if len(x) else np.zeros(0, np.int64)
        layer_of = np.full(len(x), -1, np.int32)
        mirror = None
        link = np.full(len(x), -1, np.int64)
        if any(r in ("prescribed", "mirror") for r in self.layers.values()):
            lx, lvol, lh, lseg, lgid = self._layers(comm, x, vol, n_real, layer_dx)
            lregion = (dom.region_ids(_nearest_on_boundary(dom, lx)) if len(lx)
                       else np.zeros(0, np.int32))
            lregion = np.where(lregion < 0, 0, lregion).astype(np.int32)
            x = np.concatenate([x, lx])
            vol = np.concatenate([vol, lvol])
            h = np.concatenate([h, lh])
            gid = np.concatenate([gid, lgid])
            region = np.concatenate([region, lregion])
            tags = np.concatenate([tags, np.zeros(len(lx), np.int64)])
            layer_of = np.concatenate([layer_of, lseg])
            is_mirror_seg = np.array([self.layers.get(s) == "mirror"
                                      for s in dom.boundary_names], bool)
            is_m = (layer_of >= 0) & is_mirror_seg[np.maximum(layer_of, 0)]
            link = np.concatenate([link, np.full(len(lx), -1, np.int64)])
            link[is_m] = -2
        if "reflected" in self.layers.values():
            from ..sph.generators.parallel import _exscan

            rx, rsrc, rseg = self._reflections(x, h, layer_of < 0)
            n_before = comm.allreduce(len(x))  # ids follow every particle made so far
            rgid = n_before + _exscan(comm, len(rx)) + np.arange(len(rx), dtype=np.int64)
            x = np.concatenate([x, rx])
            vol = np.concatenate([vol, vol[rsrc]])
            h = np.concatenate([h, h[rsrc]])
            link = np.concatenate([link, gid[rsrc]])
            gid = np.concatenate([gid, rgid])
            region = np.concatenate([region, region[rsrc]])
            tags = np.concatenate([tags, np.zeros(len(rx), np.int64)])
            layer_of = np.concatenate([layer_of, rseg])
        if self.mirror:
            mirror = link
        view = ParticleView(x=x, tags=tags, region=region,
                            boundary_names=tuple(dom.boundary_names),
                            region_names=tuple(dom.region_names), layer=layer_of)
        masks = {}
        real = layer_of < 0
        for name, sel in self.boundaries.items():
            if isinstance(sel, _LayerSelector):
                masks[name] = layer_of == dom.boundary_names.index(sel.segment)
            elif any(kind == "images" for kind, _ in sel.names()):
                masks[name] = sel.mask(view) & ~real  # images(seg) & ...: images only
            else:
                masks[name] = sel.mask(view) & real
        masks = _apply_precedence(masks, self.conditions, self.precedence)
        return LocalParticles(x=x, volume=vol, h=h, region=region, gid=gid, masks=masks,
                              mirror=mirror, n_global=comm.allreduce(len(x)))

    def _reflections(self, x, h, real):
        """Images of this rank's real particles across the ``"reflected"`` segments (within
        their kernel support 2h of it): points, source index into ``x``, segment index.

        At a convex right-angle corner between two reflected segments the images of one
        across the first are reflected again across the second (a point reflection through
        the corner), so that the particles near the corner keep a full support. They join the
        layer of the segment whose condition is a prescribed head (its value is then
        2 H_b - H of the soil particle, the continuation that is odd across that segment and
        even across the other); at a corner of two prescribed heads there are none (the
        continuation is not a reflection of one particle), and between two other segments
        they join the first one's layer (copies)."""
        from ..sph.generators.layers import reflect_across

        dom = self.domain
        src = np.flatnonzero(real)
        pts, source, seg = [], [], []
        refl = [name for name, role in self.layers.items() if role == "reflected"]
        head = {name: any(b == f"{name}_layers" and c.kind == "prescribed_head"
                          for b, c in self.conditions) for name in refl}
        for name in refl:
            img, k = reflect_across(x[src], 2.0 * h[src], dom.boundary(name).edges(),
                                    inside=dom.contains)
            pts.append(img)
            source.append(src[k])
            seg.append(np.full(len(k), dom.boundary_names.index(name), np.int32))
        for ia, a in enumerate(refl):
            for b in refl:
                if b == a or (head[a] and head[b]) or (not head[a] and (head[b] or
                                                                          refl.index(b) < ia)):
                    continue  # each corner once, from the prescribed-head segment
                img, k = pts[ia], source[ia]
                for c, tb in _right_corners(dom.boundary(a).edges(), dom.boundary(b).edges()):
                    nb = np.array([tb[1], -tb[0]])  # B's outward normal
                    rel = img - c
                    depth = -(rel @ nb)
                    beyond = (rel @ tb) * np.sign((c - _far_end(dom.boundary(b), c)) @ tb) > 0
                    ok = (depth > 0.0) & (depth < 2.0 * h[k]) & beyond
                    if ok.any():
                        pts.append(2.0 * c - x[k[ok]])
                        source.append(k[ok])
                        seg.append(np.full(int(ok.sum()), dom.boundary_names.index(a),
                                           np.int32))
        if not pts:
            return np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0, np.int32)
        pts, source, seg = np.concatenate(pts), np.concatenate(source), np.concatenate(seg)
        keep = ~np.asarray(dom.contains(pts), bool) if len(pts) else np.zeros(0, bool)
        return pts[keep], source[keep], seg[keep]

    def _layers(self, comm, x, vol, n_real, dx):
        """The boundary-particle layers: generated on every rank (O(perimeter)), each rank
        keeps a contiguous slice; ids follow the real particles."""
        from mpi4py import MPI

        from ..sph.generators.layers import layer_points

        dom = self.domain
        if dx is None:  # the median particle size near the segments (collective)
            local = float(np.median(np.sqrt(vol))) if len(vol) else 0.0
            dx = comm.allreduce(local, op=MPI.MAX)
        pts, lvol, seg = [], [], []
        for name in dom.boundary_names:
            if name not in self.layers:
                continue
            p, v = layer_points(dom, name, dx, self.layer_count)
            pts.append(p)
            lvol.append(v)
            seg.append(np.full(len(p), dom.boundary_names.index(name), np.int32))
        P = np.concatenate(pts) if pts else np.zeros((0, 2))
        V = np.concatenate(lvol) if lvol else np.zeros(0)
        S = np.concatenate(seg) if seg else np.zeros(0, np.int32)
        m = len(P)
        a, b = comm.rank * m // comm.size, (comm.rank + 1) * m // comm.size
        h_factor = getattr(self.particles, "h_factor", 1.3)
        return (P[a:b], V[a:b], np.full(b - a, h_factor * dx), S[a:b],
                n_real + np.arange(a, b, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class _LayerSelector(Selector):
    segment: str

    def mask(self, view):  # resolved by DomainScene.local_particles
        raise RuntimeError("layer selector evaluated directly")


def _nearest_on_boundary(dom: Domain, pts: np.ndarray) -> np.ndarray:
    """The nearest point of the domain's boundary to each point (layer particles take the
    region of the soil they border)."""
    from shapely.geometry import Point

    ring = dom.shape.boundary
    return np.array([ring.interpolate(ring.project(Point(p))).coords[0] for p in pts])


def _split_counts(dom: Domain, n: int) -> dict:
    areas = np.array([dom.region_area(r) for r in dom.region_names])
    from ..sph.generators.parallel import _allocate

    return dict(zip(dom.region_names, _allocate(areas, n).tolist()))


def _apply_precedence(masks: dict, conditions: list, precedence: tuple) -> dict:
    """Remove from each condition boundary the particles a boundary listed earlier in
    ``precedence`` already holds (overlaps otherwise are refused, collectively, later)."""
    with_cond = [b for b, _ in conditions]
    order = [b for b in precedence if b in with_cond]
    taken = None
    out = dict(masks)
    for b in order:
        m = out[b].copy()
        if taken is not None:
            m &= ~taken
        taken = m if taken is None else taken | m
        out[b] = m
    return out


def _multires_local(comm, dom: Domain, spec: MultiRes):
    from ..sph.generators.multires import _area_field
    from ..sph.generators.parallel import voronoi_local

    counts = {k: int(v) for k, v in spec.counts.items()}
    missing = [r for r in dom.region_names if r not in counts]
    if missing:
        raise InputError(f"MultiRes: no point count for region(s) {', '.join(missing)}")
    names = dom.region_names
    band_area = np.array([dom.region_area(r) / counts[r] for r in names])

    def target_area(p):
        ids = dom.region_ids(p)
        return band_area[np.where(ids < 0, 0, ids)]

    sigma = 4.0 * np.sqrt(band_area.max()) if spec.transition is None else float(spec.transition)
    area = _area_field(dom, target_area, sigma, 0.25 * np.sqrt(band_area.min()))
    x, vol, h, gid, _ = voronoi_local(comm, dom, counts=counts, seed=spec.seed,
                                      max_iter=spec.iterations, tol=spec.tol,
                                      density=lambda p: area(p) ** -2.0, h_rule=spec.h_rule,
                                      h_factor=spec.h_factor)
    return x, vol, h, gid


def _right_corners(edges_a, edges_b):
    """(corner point, unit direction of the B edge) for every vertex shared by an edge of A
    and an edge of B at which the two are perpendicular."""
    out = []
    for pa, pb in zip(*edges_a):
        for qa, qb in zip(*edges_b):
            ta, tb = pb - pa, qb - qa
            la, lb = float(np.hypot(*ta)), float(np.hypot(*tb))
            if la == 0.0 or lb == 0.0 or abs(ta @ tb) > 1e-9 * la * lb:
                continue
            for c in (pa, pb):
                for d in (qa, qb):
                    if np.hypot(*(c - d)) <= 1e-12 * max(la, lb):
                        out.append((np.asarray(c, float), tb / lb))
    return out


def _far_end(segment, corner):
    """The end of the segment's edges farthest from ``corner`` (which side of the corner the
    segment lies on)."""
    a, b = segment.edges()
    ends = np.concatenate([a, b])
    return ends[int(np.argmax(np.hypot(*(ends - corner).T)))]
