"""SPH smoothing kernels with support radius 2h, chosen by name.

Each kernel gives the value :math:`W(r, h)` and the radial derivative :math:`\\partial W/\\partial r`
for a pair distance ``r`` and (pair) smoothing length ``h`` in ``dim`` = 1, 2 or 3 dimensions.
The gradient with respect to particle *i* is
:math:`\\nabla_i W_{ij} = \\frac{\\partial W}{\\partial r} \\frac{\\mathbf{x}_i - \\mathbf{x}_j}{r}`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..errors import InputError

__all__ = ["Kernel", "CubicSpline", "WendlandC2", "get_kernel", "KERNELS"]

KERNELS: dict[str, type["Kernel"]] = {}


class Kernel:
    """Base class: radial kernel with compact support ``support * h``.

    Subclasses register themselves under ``name`` and implement :meth:`shape` and
    :meth:`dshape` in the normalised distance :math:`q = r/h`, plus the normalisation
    factors :attr:`alpha` (per dimension, to be divided by :math:`h^d`).
    """

    name: ClassVar[str] = ""
    support: ClassVar[float] = 2.0
    alpha: ClassVar[dict[int, float]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.name:
            KERNELS[cls.name] = cls

    def __init__(self, dim: int):
        if dim not in self.alpha:
            raise InputError(f"kernel {self.name!r} has no normalisation for dim={dim}")
        self.dim = dim

    def _norm(self, h):
        return self.alpha[self.dim] / np.asarray(h, dtype=float) ** self.dim

    @staticmethod
    def shape(q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def dshape(q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def value(self, r, h) -> np.ndarray:
        """Kernel value :math:`W(r, h)`."""
        q = np.asarray(r, dtype=float) / h
        return self._norm(h) * self.shape(q)

    def dwdr(self, r, h) -> np.ndarray:
        """Radial derivative :math:`\\partial W / \\partial r` (non-positive)."""
        q = np.asarray(r, dtype=float) / h
        return self._norm(h) / np.asarray(h, dtype=float) * self.dshape(q)

    def gradient(self, dx: np.ndarray, h) -> np.ndarray:
        """:math:`\\nabla_i W_{ij}` for ``dx = x_i - x_j`` of shape (P, dim)."""
        r = np.linalg.norm(dx, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(r > 0, self.dwdr(r, h) / np.where(r > 0, r, 1.0), 0.0)
        return dx * f[:, None]


class CubicSpline(Kernel):
    """Cubic B-spline kernel, paper eq. (34).

    .. math::
        W(q) = \\alpha_d \\begin{cases} \\tfrac23 - q^2 + \\tfrac12 q^3, & 0 \\le q < 1\\\\
        \\tfrac16 (2-q)^3, & 1 \\le q < 2 \\\\ 0, & q \\ge 2 \\end{cases}

    with :math:`\\alpha_1 = 1/h`, :math:`\\alpha_2 = 15/(7\\pi h^2)`, :math:`\\alpha_3 = 3/(2\\pi h^3)`.
    """

    name = "cubic"
    alpha = {1: 1.0, 2: 15.0 / (7.0 * math.pi), 3: 3.0 / (2.0 * math.pi)}

    @staticmethod
    def shape(q):
        q = np.asarray(q, dtype=float)
        return np.where(
            q < 1.0,
            2.0 / 3.0 - q * q + 0.5 * q**3,
            np.where(q < 2.0, (2.0 - q) ** 3 / 6.0, 0.0),
        )

    @staticmethod
    def dshape(q):
        q = np.asarray(q, dtype=float)
        return np.where(
            q < 1.0, -2.0 * q + 1.5 * q * q, np.where(q < 2.0, -0.5 * (2.0 - q) ** 2, 0.0)
        )


class WendlandC2(Kernel):
    """Wendland C2 kernel with support 2h (Wendland 1995; Dehnen & Aly 2012).

    In 2D and 3D :math:`W(q) = \\alpha_d (1 - q/2)^4 (2q + 1)`, with
    :math:`\\alpha_2 = 7/(4\\pi h^2)`, :math:`\\alpha_3 = 21/(16\\pi h^3)`; in 1D the C2 function
    :math:`W(q) = \\alpha_1 (1 - q/2)^3 (1.5 q + 1)` with :math:`\\alpha_1 = 5/(8h)`.
    """

    name = "wendland"
    alpha = {1: 5.0 / 8.0, 2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}

    def shape(self, q):  # type: ignore[override]
        q = np.asarray(q, dtype=float)
        t = np.clip(1.0 - 0.5 * q, 0.0, None)
        if self.dim == 1:
            return t**3 * (1.5 * q + 1.0)
        return t**4 * (2.0 * q + 1.0)

    def dshape(self, q):  # type: ignore[override]
        q = np.asarray(q, dtype=float)
        t = np.clip(1.0 - 0.5 * q, 0.0, None)
        if self.dim == 1:
            # d/dq [t^3 (1.5 q + 1)] = -1.5 t^2 (1.5q+1) + 1.5 t^3 = -3 q t^2
            return -3.0 * q * t**2
        # d/dq [t^4 (2q+1)] = -2 t^3 (2q+1) + 2 t^4 = -5 q t^3
        return -5.0 * q * t**3


def get_kernel(name: str, dim: int) -> Kernel:
    """Return the kernel registered as ``name`` for ``dim`` dimensions.

    Raises
    ------
    InputError
        If the name is unknown; the message lists the valid names.
    """
    try:
        cls = KERNELS[name]
    except KeyError:
        raise InputError(
            f"unknown kernel {name!r}; valid kernels: {', '.join(sorted(KERNELS))}"
        ) from None
    return cls(dim)
