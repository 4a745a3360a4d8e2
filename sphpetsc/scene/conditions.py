"""Boundary conditions of Section 4: what a scene can prescribe on a named boundary.

(a) :class:`PrescribedHead` (eq. 67), (b) :class:`Flux` with the ponding switch (eq. 69),
(c) :class:`SeepageFace` (eq. 71), (e) :class:`Spring`; (d) impervious boundaries need no
condition (no particles beyond them, or mirror layers, eq. 74). Each is a small dataclass the
problem turns into a term; they are registered by ``kind`` so a scene can add them by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import math

import numpy as np

from ..errors import InputError

__all__ = ["PrescribedHead", "Flux", "SeepageFace", "Spring", "FreeDrainage",
           "BOUNDARY_CONDITIONS"]

BOUNDARY_CONDITIONS: dict[str, type] = {}


def _register(cls):
    BOUNDARY_CONDITIONS[cls.kind] = cls
    return cls


def _as_function(value) -> Callable[[float], float]:
    return value if callable(value) else (lambda t, v=float(value): v)


def _finite_number(boundary: str, kind: str, name: str, value, *, allow_none=False):
    """Refuse a non-finite (or non-numeric) parameter of a condition; callables pass."""
    if value is None and allow_none:
        return
    if callable(value):
        return
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{kind} on {boundary!r}: {name} = {value!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{kind} on {boundary!r}: {name} = {value!r} must be finite")


def checked_value(boundary: str, kind: str, name: str, value: float, t: float) -> float:
    """A time-dependent parameter's value at t, refused if not finite (same on every rank)."""
    if not math.isfinite(value):
        raise InputError(f"{kind} on {boundary!r}: {name}({t:g}) = {value!r} is not finite")
    return value


_N_ARGS: dict = {}


def _n_args(fn) -> int:
    """Required positional arguments of a condition's callable (inspected once per callable:
    ``inspect.signature`` on every step was 6 % of a small explicit run)."""
    import inspect

    try:
        return _N_ARGS[fn]
    except (KeyError, TypeError):  # TypeError: an unhashable callable, inspected every time
        pass
    try:
        n = len([p for p in inspect.signature(fn).parameters.values()
                 if p.default is inspect.Parameter.empty])
    except (TypeError, ValueError):
        n = 1
    try:
        _N_ARGS[fn] = n
    except TypeError:
        pass
    return n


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

    def check(self, boundary: str):
        _finite_number(boundary, self.kind, "H", self.H, allow_none=True)
        _finite_number(boundary, self.kind, "pressure_head", self.pressure_head, allow_none=True)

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

    def check(self, boundary: str):
        _finite_number(boundary, self.kind, "q", self.q)
        _finite_number(boundary, self.kind, "h_max", self.h_max)
        _finite_number(boundary, self.kind, "h_min", self.h_min, allow_none=True)
        if self.h_min is not None and not self.h_min < self.h_max:
            raise InputError(f"flux on {boundary!r}: h_min = {self.h_min} must be below "
                             f"h_max = {self.h_max}")


@_register
@dataclass
class SeepageFace:
    """(c) Seepage face / open boundary: h ≤ ``h_max`` (0) after every step (eq. 71).

    Water removed by the limit leaves the domain and is booked as seepage outflow.
    """

    h_max: float = 0.0
    kind = "seepage_face"

    def check(self, boundary: str):
        _finite_number(boundary, self.kind, "h_max", self.h_max)


@_register
@dataclass
class Spring:
    """(e) Spring boundary: total head H ≤ ``H_max`` on the selected particles."""

    H_max: float
    kind = "spring"

    def check(self, boundary: str):
        _finite_number(boundary, self.kind, "H_max", self.H_max)


@_register
@dataclass
class FreeDrainage:
    """Free drainage (unit gradient): ∂h/∂n = 0 across the boundary, so that water leaves a
    column's base at the rate k(h) under gravity alone (a water table far below; HYDRUS's
    "free drainage"). Acts on reflected copies (``layers={seg: "reflected"}`` or the image
    particles of a column): each image takes the pressure head and k of its soil particle
    (the continuation that is even in h), so the pairs across the face carry the gravity
    flow; that water is booked like a prescribed head's exchange.
    """

    kind = "free_drainage"

    def check(self, boundary: str):
        pass


def make_condition(condition, **params):
    """A boundary condition object: ``condition`` itself, or the registered condition of that
    name built with ``params`` (``Scene.add_condition``, ``DomainScene.add_condition``)."""
    if isinstance(condition, str):
        if condition not in BOUNDARY_CONDITIONS:
            raise InputError(f"unknown boundary condition {condition!r}; valid: "
                             f"{', '.join(BOUNDARY_CONDITIONS)}")
        condition = BOUNDARY_CONDITIONS[condition](**params)
    return condition
