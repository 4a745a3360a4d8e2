"""Select particles by geometry: named boundary segments, regions and predicates.

A :class:`~sphpetsc.scene.generated.DomainScene` names its boundaries with selectors instead of
particle masks, so every rank can evaluate them on the particles it owns::

    boundaries = {
        "upstream": on("left"),
        "pool": on("right") & below(0.48),
        "seepage_face": (on("right") & above(0.48)) | on("top"),
        "spring": where(lambda x: (x[:, 0] > 90) & (x[:, 1] < 142.5)),
    }

``on(name)`` is a boundary segment of the domain (the particles the generator tags as lying
on it, within 0.75 sqrt(V)); ``region(name)`` a region; ``below(z)``/``above(z)`` compare the
elevation (the last coordinate; ``below`` includes z itself); ``where(f)`` any predicate of the
(m, d) coordinates. Selectors combine with ``&``, ``|`` and ``~``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError

__all__ = ["Selector", "on", "images", "region", "below", "above", "where", "everywhere",
           "as_selector"]


@dataclass(frozen=True)
class ParticleView:
    """What a selector sees of the particles a rank holds."""

    x: np.ndarray
    tags: np.ndarray  # int64 bit k: on boundary segment boundary_names[k]
    region: np.ndarray
    boundary_names: tuple
    region_names: tuple
    #: per particle, the index of the segment a reflected image belongs to (-1: a soil
    #: particle); None where a scene has no images
    layer: np.ndarray | None = None


class Selector:
    """A set of particles defined by geometry (combine with &, |, ~)."""

    def mask(self, view: ParticleView) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __and__(self, other):
        return _Op("&", self, as_selector(other))

    def __or__(self, other):
        return _Op("|", self, as_selector(other))

    def __invert__(self):
        return _Not(self)

    def names(self) -> set:
        """The boundary segments and regions the selector refers to (checked up front)."""
        return set()


def _segment_index(view: ParticleView, what: str, segment: str) -> int:
    """The index of boundary segment ``segment``, refused by name if the domain has none."""
    if segment not in view.boundary_names:
        raise InputError(f"{what}({segment!r}): the domain has no boundary segment of that "
                         f"name; segments: {', '.join(view.boundary_names) or 'none'}")
    return view.boundary_names.index(segment)


@dataclass(frozen=True, eq=False)
class _On(Selector):
    segment: str

    def mask(self, view):
        bit = np.int64(1) << _segment_index(view, "on", self.segment)
        return (view.tags & bit) != 0

    def names(self):
        return {("segment", self.segment)}

    def __repr__(self):
        return f"on({self.segment!r})"


@dataclass(frozen=True, eq=False)
class _Images(Selector):
    segment: str

    def mask(self, view):
        k = _segment_index(view, "images", self.segment)
        if view.layer is None:
            return np.zeros(len(view.x), bool)
        return view.layer == k

    def names(self):
        return {("images", self.segment)}

    def __repr__(self):
        return f"images({self.segment!r})"


@dataclass(frozen=True, eq=False)
class _Region(Selector):
    name: str

    def mask(self, view):
        if self.name not in view.region_names:
            raise InputError(f"region({self.name!r}): no such region; regions: "
                             f"{', '.join(view.region_names)}")
        return view.region == view.region_names.index(self.name)

    def names(self):
        return {("region", self.name)}

    def __repr__(self):
        return f"region({self.name!r})"


@dataclass(frozen=True, eq=False)
class _Compare(Selector):
    z: float
    side: str

    def mask(self, view):
        zz = view.x[:, -1]
        return zz <= self.z if self.side == "below" else zz > self.z

    def __repr__(self):
        return f"{self.side}({self.z:g})"


@dataclass(frozen=True, eq=False)
class _Where(Selector):
    predicate: Callable

    def mask(self, view):
        m = np.asarray(self.predicate(view.x), bool)
        if m.shape != (len(view.x),):
            raise InputError(f"where(): the predicate must return one bool per particle, got "
                             f"shape {m.shape}")
        return m

    def __repr__(self):
        return f"where({getattr(self.predicate, '__name__', 'predicate')})"


@dataclass(frozen=True, eq=False)
class _Op(Selector):
    op: str
    a: Selector
    b: Selector

    def mask(self, view):
        ma, mb = self.a.mask(view), self.b.mask(view)
        return ma & mb if self.op == "&" else ma | mb

    def names(self):
        return self.a.names() | self.b.names()

    def __repr__(self):
        return f"({self.a!r} {self.op} {self.b!r})"


@dataclass(frozen=True, eq=False)
class _Not(Selector):
    a: Selector

    def mask(self, view):
        return ~self.a.mask(view)

    def names(self):
        return self.a.names()

    def __repr__(self):
        return f"~{self.a!r}"


class _All(Selector):
    def mask(self, view):
        return np.ones(len(view.x), bool)

    def __repr__(self):
        return "everywhere()"


def on(segment: str) -> Selector:
    """The particles on the domain's boundary segment ``segment``."""
    return _On(segment)


def images(segment: str) -> Selector:
    """The reflected images across segment ``segment`` (``layers={segment: "reflected"}``):
    combine them with geometry to give parts of a face different conditions, e.g.
    ``images("right") & below(0.48)`` (an image of a vertical face has its soil particle's
    elevation). Every other selector selects soil particles only."""
    return _Images(segment)


def region(name: str) -> Selector:
    """The particles of region ``name``."""
    return _Region(name)


def below(z: float) -> Selector:
    """Particles with elevation <= z."""
    return _Compare(float(z), "below")


def above(z: float) -> Selector:
    """Particles with elevation > z."""
    return _Compare(float(z), "above")


def where(predicate: Callable[[np.ndarray], np.ndarray]) -> Selector:
    """Particles for which ``predicate((m, d) coordinates)`` is true."""
    if not callable(predicate):
        raise InputError("where() needs a callable predicate of the coordinates")
    return _Where(predicate)


def everywhere() -> Selector:
    """Every particle."""
    return _All()


def as_selector(spec) -> Selector:
    """A selector from a selector, a segment name (str) or a predicate (callable)."""
    if isinstance(spec, Selector):
        return spec
    if isinstance(spec, str):
        return on(spec)
    if callable(spec):
        return where(spec)
    raise InputError(f"cannot select particles with {spec!r}: give on('segment'), region(), "
                     f"below(), above(), where(predicate) or a segment name")
