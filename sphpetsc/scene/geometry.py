"""Problem geometry: domain polygons, material regions, boundary segments and interfaces.

A :class:`Domain` is the *what* of the spatial discretisation (Section 3.4 of Lian et al. 2021):
the 2D continuum to be filled with SPH particles, the named material regions that carry soil
properties, the named boundary segments on which hydraulic boundary conditions are imposed
(Section 4) and the internal interface polylines (sheet piles, Fig. 9) across which particle
pairs are cut. The generators in :mod:`sphpetsc.sph.generators` decide *how* the domain is filled.

Polygon algebra (validity, union, clipping, distances) is delegated to shapely; the hot loops
(point-in-region, distance to the boundary, pair/interface crossing) are vectorised numpy over
the few polygon edges, so they cost O(N · edges) without per-point Python calls.

Notes
-----
All polygons are normalised with shapely's ``orient(..., sign=1)``: exterior rings run
counter-clockwise, holes clockwise. The outward normal of a boundary edge ``a → b`` is then
``(b - a)`` rotated clockwise, i.e. :math:`(t_y, -t_x)`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np
import shapely.vectorized
from shapely.geometry import LineString, MultiLineString, MultiPolygon, Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import linemerge, unary_union
from shapely.validation import explain_validity

from ..errors import InputError

__all__ = [
    "Domain",
    "Interval",
    "Region",
    "BoundarySegment",
    "Interface",
    "GeometryError",
    "PolygonLike",
    "segment_distances",
]

logger = logging.getLogger(__name__)

#: Something that describes a polygon: a shapely (Multi)Polygon or an (M, 2) vertex list.
PolygonLike = Union[BaseGeometry, Sequence[Sequence[float]], np.ndarray]
#: A vectorised point predicate ``pred(x, y) -> bool array``.
Predicate = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: Relative tolerance (of the domain diameter) for "lies on the boundary" checks.
_ON_BOUNDARY_RTOL = 1e-9


class GeometryError(InputError):
    """Invalid geometry input; the message names the offending polygon, region or segment."""


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _as_polygon(spec: PolygonLike, what: str) -> Polygon | MultiPolygon:
    """A valid, oriented shapely (Multi)Polygon from ``spec`` or a :class:`GeometryError`."""
    if isinstance(spec, BaseGeometry):
        geom = spec
    else:
        verts = np.asarray(spec, dtype=float)
        if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
            raise GeometryError(f"{what}: need an (M >= 3, 2) vertex array, got shape {verts.shape}")
        geom = Polygon(verts)
    if not isinstance(geom, (Polygon, MultiPolygon)):
        raise GeometryError(f"{what}: expected a polygon, got a {geom.geom_type}")
    if geom.is_empty or geom.convex_hull.area <= 0.0:
        raise GeometryError(f"{what}: polygon is empty (zero area)")
    if not geom.is_valid:
        raise GeometryError(f"{what}: invalid polygon ({explain_validity(geom)})")
    if geom.area <= 0.0:
        raise GeometryError(f"{what}: polygon is empty (zero area)")
    if isinstance(geom, Polygon):
        return orient(geom, sign=1.0)
    return MultiPolygon([orient(p, sign=1.0) for p in geom.geoms])


def _polygons(geom: BaseGeometry) -> list[Polygon]:
    """The polygon parts of a (Multi)Polygon or GeometryCollection."""
    if isinstance(geom, Polygon):
        return [] if geom.is_empty else [geom]
    return [p for g in getattr(geom, "geoms", []) for p in _polygons(g)]


def _lines(geom: BaseGeometry) -> list[LineString]:
    """The LineString parts of any (multi)line geometry."""
    if isinstance(geom, LineString):
        return [] if geom.is_empty else [geom]
    return [ln for g in getattr(geom, "geoms", []) for ln in _lines(g)]


def _edges_of_lines(lines: Sequence[LineString]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points, (E, 2) each, of all straight pieces of ``lines``."""
    a, b = [], []
    for ln in lines:
        c = np.asarray(ln.coords)[:, :2]
        a.append(c[:-1])
        b.append(c[1:])
    if not a:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(a), np.concatenate(b)


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point to the nearest of the segments ``a[e] → b[e]``.

    Vectorised over points, looped over segments (a domain has few edges).

    Parameters
    ----------
    points : (N, 2) array
    a, b : (E, 2) arrays of segment end points

    Returns
    -------
    (N,) array; ``inf`` when there are no segments.
    """
    points = np.asarray(points, dtype=float)
    best = np.full(len(points), np.inf)
    for pa, pb in zip(a, b):
        t = pb - pa
        tt = float(t @ t)
        s = np.clip(((points - pa) @ t) / tt, 0.0, 1.0) if tt > 0 else np.zeros(len(points))
        d = np.hypot(*(points - pa - s[:, None] * t).T)
        np.minimum(best, d, out=best)
    return best


# --------------------------------------------------------------------------------------------
# named parts
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Region:
    """A named material region: a sub-polygon of the domain or a point predicate.

    Attributes
    ----------
    name : str
    polygon : shapely (Multi)Polygon or None
        Already clipped to the domain. ``None`` for predicate regions.
    predicate : callable or None
        ``predicate(x, y) -> bool array``; used when ``polygon`` is None.
    """

    name: str
    polygon: Polygon | MultiPolygon | None = None
    predicate: Predicate | None = None

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points inside the region (boundary points count as inside)."""
        x, y = np.asarray(points, dtype=float).T
        if self.polygon is not None:
            inside = shapely.vectorized.contains(self.polygon, x, y)
            rest = np.flatnonzero(~inside)
            if rest.size:
                lines = [ring for p in _polygons(self.polygon) for ring in (p.exterior, *p.interiors)]
                a, b = _edges_of_lines([LineString(r.coords) for r in lines])
                diameter = np.hypot(*np.subtract(self.polygon.bounds[2:], self.polygon.bounds[:2]))
                dist = segment_distances(np.column_stack([x[rest], y[rest]]), a, b)
                inside[rest[dist <= _ON_BOUNDARY_RTOL * diameter]] = True
            return inside
        return np.asarray(self.predicate(x, y), dtype=bool)


@dataclass(frozen=True)
class BoundarySegment:
    """A named part of the domain boundary, as oriented polylines (domain on the left).

    Attributes
    ----------
    name : str
    lines : tuple of shapely LineString
        Pieces of the domain boundary, each running in the boundary's orientation
        (counter-clockwise on exteriors), so the outward normal points to the right.
    """

    name: str
    lines: tuple[LineString, ...]

    @property
    def length(self) -> float:
        """Total length of the segment."""
        return float(sum(ln.length for ln in self.lines))

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points, (E, 2) each, of the straight edges of the segment."""
        return _edges_of_lines(self.lines)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point to the segment."""
        return segment_distances(points, *self.edges())


@dataclass(frozen=True)
class Interface:
    """A named internal interface polyline (e.g. a sheet pile, Fig. 9) that cuts pairs."""

    name: str
    line: LineString

    def crosses(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """Mask of the pairs whose connecting segment ``xi → xj`` crosses the polyline.

        Proper crossings and touching both count (a particle sitting on the pile is cut off
        from the other side), parallel overlaps count as crossing.
        """
        xi = np.asarray(xi, dtype=float)
        xj = np.asarray(xj, dtype=float)
        cut = np.zeros(len(xi), dtype=bool)
        c = np.asarray(self.line.coords)[:, :2]
        d = xj - xi
        for qa, qb in zip(c[:-1], c[1:]):
            e = qb - qa
            denom = d[:, 0] * e[1] - d[:, 1] * e[0]
            w = qa - xi
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (w[:, 0] * e[1] - w[:, 1] * e[0]) / denom
                t = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / denom
            hit = (denom != 0) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
            cut |= hit
        return cut


# --------------------------------------------------------------------------------------------
# the domain
# --------------------------------------------------------------------------------------------
class Domain:
    """A 2D problem domain with named regions, boundary segments and interfaces.

    Parameters
    ----------
    polygons : polygon-like or sequence of polygon-like
        One or more polygons (non-convex and with holes allowed; shapely geometries or
        vertex arrays). Overlapping polygons are merged.
    regions : mapping name → polygon-like or predicate, optional
        Material regions. Polygons are clipped to the domain (a region with no area inside
        the domain is an error); predicates ``pred(x, y) -> bool array`` are used as given.
        A point belongs to the *first* region (in mapping order) that contains it. Without
        regions the whole domain is one region named ``"domain"``.
    boundaries : mapping name → polyline or predicate, optional
        Named boundary segments. A polyline ((M, 2) vertices or a shapely line) must lie on
        the domain boundary; a predicate ``pred(x, y)`` selects the boundary edges whose
        midpoints satisfy it. Selecting nothing is an error.
    interfaces : mapping name → polyline, optional
        Internal interfaces (sheet piles) that cut particle pairs; each must intersect the
        domain.

    Raises
    ------
    GeometryError
        Empty or self-intersecting polygons, regions outside the domain, boundary specs
        that select nothing, interfaces outside the domain.
    """

    def __init__(
        self,
        polygons: PolygonLike | Sequence[PolygonLike],
        *,
        regions: Mapping[str, PolygonLike | Predicate] | None = None,
        boundaries: Mapping[str, PolygonLike | Predicate] | None = None,
        interfaces: Mapping[str, PolygonLike] | None = None,
    ) -> None:
        if isinstance(polygons, BaseGeometry) or (
            not isinstance(polygons, BaseGeometry)
            and len(polygons) > 0
            and np.ndim(polygons[0]) == 1
            and not isinstance(polygons[0], BaseGeometry)
        ):
            polygons = [polygons]
        if len(polygons) == 0:
            raise GeometryError("domain: no polygons given")
        parts = [_as_polygon(p, f"domain polygon {k}") for k, p in enumerate(polygons)]
        merged = unary_union(parts)
        self.shape: Polygon | MultiPolygon = _as_polygon(merged, "domain (union of polygons)")
        self.area: float = float(self.shape.area)
        xmin, ymin, xmax, ymax = self.shape.bounds
        self.bounds: tuple[float, float, float, float] = (xmin, ymin, xmax, ymax)
        self.diameter: float = float(np.hypot(xmax - xmin, ymax - ymin))
        self._tol = _ON_BOUNDARY_RTOL * self.diameter
        self.boundary_lines: tuple[LineString, ...] = tuple(
            LineString(ring.coords)
            for poly in _polygons(self.shape)
            for ring in (poly.exterior, *poly.interiors)
        )
        self.edge_start, self.edge_end = _edges_of_lines(self.boundary_lines)
        self.hull: Polygon = self.shape.convex_hull
        self.is_convex: bool = bool(
            isinstance(self.shape, Polygon) and abs(self.hull.area - self.area) <= 1e-12 * self.area
        )
        self.regions: dict[str, Region] = {}
        for name, spec in (regions or {"domain": self.shape}).items():
            self.regions[name] = self._make_region(name, spec)
        self.boundaries: dict[str, BoundarySegment] = {
            name: self._make_boundary(name, spec) for name, spec in (boundaries or {}).items()
        }
        self.interfaces: dict[str, Interface] = {
            name: self._make_interface(name, spec) for name, spec in (interfaces or {}).items()
        }
        logger.debug(
            "domain: area %.6g, %d boundary edges, regions %s, boundaries %s, interfaces %s",
            self.area, len(self.edge_start), list(self.regions), list(self.boundaries),
            list(self.interfaces),
        )

    # ----- constructors -----------------------------------------------------------------
    @classmethod
    def rectangle(
        cls, x0: float, y0: float, x1: float, y1: float, **named: Mapping
    ) -> "Domain":
        """An axis-aligned rectangle with boundary segments ``bottom``, ``right``, ``top``, ``left``.

        Extra ``regions=``/``interfaces=`` are passed through; ``boundaries=`` adds to (and may
        override) the four sides.
        """
        if not (x1 > x0 and y1 > y0):
            raise GeometryError(f"rectangle: need x1 > x0 and y1 > y0, got {(x0, y0, x1, y1)}")
        sides = {
            "bottom": [(x0, y0), (x1, y0)],
            "right": [(x1, y0), (x1, y1)],
            "top": [(x1, y1), (x0, y1)],
            "left": [(x0, y1), (x0, y0)],
        }
        sides.update(named.pop("boundaries", {}) or {})
        return cls(box(x0, y0, x1, y1), boundaries=sides, **named)

    # ----- validation of the named parts ------------------------------------------------
    def _make_region(self, name: str, spec: PolygonLike | Predicate) -> Region:
        if callable(spec) and not isinstance(spec, BaseGeometry):
            return Region(name=name, predicate=spec)
        poly = _as_polygon(spec, f"region {name!r}")
        clipped = poly.intersection(self.shape)
        parts = _polygons(clipped)
        if not parts or sum(p.area for p in parts) <= 1e-12 * self.area:
            raise GeometryError(f"region {name!r} lies outside the domain (no overlap)")
        outside = poly.area - clipped.area
        if outside > 1e-9 * poly.area:
            logger.info("region %r: %.3g of its area lies outside the domain and is clipped",
                        name, outside)
        geom = parts[0] if len(parts) == 1 else MultiPolygon(parts)
        return Region(name=name, polygon=_as_polygon(geom, f"region {name!r} (clipped)"))

    def _make_boundary(self, name: str, spec: PolygonLike | Predicate) -> BoundarySegment:
        if callable(spec) and not isinstance(spec, BaseGeometry):
            mid = 0.5 * (self.edge_start + self.edge_end)
            sel = np.asarray(spec(mid[:, 0], mid[:, 1]), dtype=bool)
            if not sel.any():
                raise GeometryError(f"boundary {name!r}: the predicate selects no boundary edge")
            pieces = [LineString([a, b]) for a, b in zip(self.edge_start[sel], self.edge_end[sel])]
        else:
            line = spec if isinstance(spec, BaseGeometry) else LineString(np.asarray(spec, float))
            if line.is_empty or line.length <= 0:
                raise GeometryError(f"boundary {name!r}: empty polyline")
            if line.distance(self.shape.boundary) > self._tol or not self.shape.boundary.buffer(
                self._tol * 10
            ).contains(line):
                raise GeometryError(
                    f"boundary {name!r}: the polyline does not lie on the domain boundary"
                )
            # the pieces of the oriented boundary that the polyline covers (domain on the left)
            cover = line.buffer(self._tol * 10, cap_style=2)
            pieces = [
                LineString([a, b])
                for a, b in zip(self.edge_start, self.edge_end)
                if LineString([a, b]).length > 0
            ]
            pieces = [ln for p in pieces for ln in _lines(_oriented_clip(p, cover))]
            pieces = [p for p in pieces if p.length > self._tol * 100]
            if not pieces:
                raise GeometryError(f"boundary {name!r}: the polyline selects no boundary piece")
        merged = _lines(linemerge(MultiLineString(pieces))) if len(pieces) > 1 else pieces
        return BoundarySegment(name=name, lines=tuple(self._orient_outward(ln) for ln in merged))

    def _orient_outward(self, line: LineString) -> LineString:
        """``line`` running with the domain on its left (outward normal to the right)."""
        c = np.asarray(line.coords)[:, :2]
        seg = int(np.argmax(np.hypot(*np.diff(c, axis=0).T)))
        a, b = c[seg], c[seg + 1]
        t = (b - a) / np.hypot(*(b - a))
        probe = 0.5 * (a + b) + np.array([t[1], -t[0]]) * max(self._tol * 1e3, 1e-6 * np.hypot(*(b - a)))
        inside_right = bool(self.shape.contains(Point(probe)))
        return LineString(c[::-1]) if inside_right else line

    def _make_interface(self, name: str, spec: PolygonLike) -> Interface:
        line = spec if isinstance(spec, BaseGeometry) else LineString(np.asarray(spec, float))
        if not isinstance(line, LineString) or line.is_empty or line.length <= 0:
            raise GeometryError(f"interface {name!r}: need a polyline with positive length")
        if not line.intersects(self.shape) or line.intersection(self.shape).length <= 0:
            raise GeometryError(f"interface {name!r} lies outside the domain")
        return Interface(name=name, line=line)

    # ----- queries ----------------------------------------------------------------------
    @property
    def region_names(self) -> tuple[str, ...]:
        """Region names in id order."""
        return tuple(self.regions)

    @property
    def boundary_names(self) -> tuple[str, ...]:
        """Boundary segment names in bit order (bit k of a tag ↔ ``boundary_names[k]``)."""
        return tuple(self.boundaries)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Mask of the points inside the domain or on its boundary."""
        x, y = np.asarray(points, dtype=float).T
        return shapely.vectorized.contains(self.shape, x, y) | (
            self.distance_to_boundary(points) <= self._tol
        )

    def distance_to_boundary(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance of each point to the domain boundary (all rings)."""
        return segment_distances(points, self.edge_start, self.edge_end)

    def region_ids(self, points: np.ndarray) -> np.ndarray:
        """Index (into :attr:`region_names`) of the first region containing each point, else -1."""
        ids = np.full(len(points), -1, dtype=np.int32)
        for k, region in enumerate(self.regions.values()):
            free = ids < 0
            if not free.any():
                break
            ids[np.flatnonzero(free)[region.contains(np.asarray(points)[free])]] = k
        return ids

    def region(self, name: str) -> Region:
        """The region called ``name`` (the error lists the valid names)."""
        try:
            return self.regions[name]
        except KeyError:
            raise GeometryError(
                f"unknown region {name!r}; regions of this domain: {', '.join(self.regions)}"
            ) from None

    def boundary(self, name: str) -> BoundarySegment:
        """The boundary segment called ``name`` (the error lists the valid names)."""
        try:
            return self.boundaries[name]
        except KeyError:
            raise GeometryError(
                f"unknown boundary segment {name!r}; segments of this domain: "
                f"{', '.join(self.boundaries) or '(none)'}"
            ) from None

    def boundary_tags(self, points: np.ndarray, width: np.ndarray | float) -> np.ndarray:
        """Bit mask of the boundary segments within ``width`` of each point.

        Bit k is set when the point is closer than ``width`` (scalar or per point) to
        ``boundary_names[k]``; this selects the particles "located right on the hydraulic
        boundaries" on which the paper imposes boundary conditions directly (Section 5).
        """
        tags = np.zeros(len(points), dtype=np.int64)
        for k, seg in enumerate(self.boundaries.values()):
            tags[seg.distance(points) <= width] |= np.int64(1) << k
        return tags

    def pair_crosses_interface(
        self, xi: np.ndarray, xj: np.ndarray, names: Sequence[str] | None = None
    ) -> np.ndarray:
        """Mask of pairs ``xi → xj`` cut by any of the named interfaces (all by default)."""
        cut = np.zeros(len(xi), dtype=bool)
        for name in names if names is not None else self.interfaces:
            if name not in self.interfaces:
                raise GeometryError(
                    f"unknown interface {name!r}; interfaces: {', '.join(self.interfaces) or '(none)'}"
                )
            cut |= self.interfaces[name].crosses(xi, xj)
        return cut

    def region_area(self, name: str) -> float:
        """Area of a polygon region (predicate regions: a 1000×1000 raster estimate)."""
        region = self.region(name)
        if region.polygon is not None:
            return float(region.polygon.area)
        xmin, ymin, xmax, ymax = self.bounds
        n = 1000
        gx = xmin + (np.arange(n) + 0.5) * (xmax - xmin) / n
        gy = ymin + (np.arange(n) + 0.5) * (ymax - ymin) / n
        pts = np.stack([a.ravel() for a in np.meshgrid(gx, gy)], axis=1)
        ids = self.region_ids(pts[self.contains(pts)])
        k = self.region_names.index(name)
        return float(np.count_nonzero(ids == k) * (xmax - xmin) * (ymax - ymin) / n**2)

    @property
    def measure(self) -> float:
        """The domain's area (m^2): what particle volumes should sum to."""
        return self.area

    def distance_outside(self, points: np.ndarray) -> np.ndarray:
        """How far each point lies outside the domain (0 inside or on the boundary), m."""
        inside = self.contains(points)
        d = self.distance_to_boundary(points)
        return np.where(inside, 0.0, d)

    def __repr__(self) -> str:
        return (
            f"Domain(area={self.area:.6g}, bounds={self.bounds}, regions={list(self.regions)}, "
            f"boundaries={list(self.boundaries)}, interfaces={list(self.interfaces)})"
        )


def _oriented_clip(edge: LineString, cover: BaseGeometry) -> LineString | MultiLineString:
    """The part of ``edge`` inside ``cover``, keeping the edge's direction."""
    part = edge.intersection(cover)
    a, b = np.asarray(edge.coords)
    t = b - a
    out = []
    for ln in _lines(part):
        c = np.asarray(ln.coords)[:, :2]
        if (c[-1] - c[0]) @ t < 0:
            c = c[::-1]
        out.append(LineString(c))
    return MultiLineString(out) if len(out) != 1 else out[0]


@dataclass(frozen=True)
class Interval:
    """A 1D domain ``lower <= z <= upper`` (a soil column), for scenes of dimension 1.

    Attributes
    ----------
    lower, upper : float
        The ends, m.
    """

    lower: float
    upper: float

    def __post_init__(self):
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.upper > self.lower):
            raise GeometryError(f"Interval needs finite lower < upper, got [{self.lower}, "
                                f"{self.upper}]")

    @property
    def measure(self) -> float:
        """Length, m."""
        return float(self.upper - self.lower)

    @property
    def bounds(self) -> tuple[float, float]:
        return (float(self.lower), float(self.upper))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Mask of the points in the interval (the ends included, to 1e-9 of its length)."""
        z = np.asarray(points, dtype=float).reshape(len(points), -1)[:, -1]
        tol = 1e-9 * self.measure
        return (z >= self.lower - tol) & (z <= self.upper + tol)

    def distance_outside(self, points: np.ndarray) -> np.ndarray:
        """How far each point lies outside the interval (0 inside), m."""
        z = np.asarray(points, dtype=float).reshape(len(points), -1)[:, -1]
        return np.maximum(np.maximum(self.lower - z, z - self.upper), 0.0)

    def __repr__(self) -> str:
        return f"Interval({self.lower:g}, {self.upper:g})"
