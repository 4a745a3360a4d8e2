r"""Materials: a soil model, the saturated permeability tensor, porosity and storage.

A :class:`Material` holds what the seepage equation (28)-(30) of Lian et al., CMAME 387 (2021)
114169 needs at a particle,

.. math::

    \tilde C_{Sr}(h)\,\frac{dh}{dt} = \nabla\cdot[\mathbf{k}(h)\,\nabla(h + z)], \qquad
    \mathbf{k}(h) = k_r(h)\,\mathbf{k}^{sat}, \qquad
    \tilde C_{Sr} = C_l + n\,\frac{dS_r}{dh} \qquad (29), (30)

Units
-----
Lengths (heads, coordinates, soil parameters ``g_a``/``alpha`` in 1/length) are in metres.
The time unit of a simulation is the one of the saturated permeability: ``k_unit="m/day"`` means
times in days, ``"m/h"`` hours, ``"m/min"`` minutes, ``"m/s"`` seconds
(:attr:`Material.time_unit`). The storage :math:`C_l` has unit 1/m and does not depend on the
time unit. Bulk moduli are given in kPa by default (``pressure_unit`` selects Pa, kPa or MPa) and
:math:`\gamma_w` in kN/m³.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .soils import InvalidParameterError, SoilModel

__all__ = [
    "GAMMA_W",
    "TIME_UNITS",
    "Material",
    "permeability_tensor",
    "storage_coefficient",
    "skeleton_bulk_modulus",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Unit weight of water :math:`\gamma_w = \rho_w g` in kN/m³ (ρ_w = 1000 kg/m³, g = 9.81 m/s²).
GAMMA_W: Final[float] = 9.81

#: Permeability units accepted by :class:`Material` and the time unit each one implies.
TIME_UNITS: Final[dict[str, str]] = {"m/s": "s", "m/min": "min", "m/h": "h", "m/day": "day"}

_PRESSURE_TO_KPA: Final[dict[str, float]] = {"Pa": 1.0e-3, "kPa": 1.0, "MPa": 1.0e3}

#: Relative tolerance of the symmetry and semi-definiteness checks of a permeability tensor.
_TENSOR_RTOL: Final[float] = 1.0e-12

_COMPONENTS: Final[dict[str, tuple[int, int]]] = {
    "xx": (0, 0), "yy": (1, 1), "zz": (2, 2),
    "xy": (0, 1), "yx": (1, 0), "xz": (0, 2), "zx": (2, 0), "yz": (1, 2), "zy": (2, 1),
}  # fmt: skip


def _nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value >= 0.0):
        raise InvalidParameterError(name, value, "must be finite and >= 0")
    return value


def _check_porosity(porosity: float) -> float:
    porosity = float(porosity)
    if not (0.0 < porosity < 1.0):
        raise InvalidParameterError("porosity", porosity, "must lie in the open interval (0, 1)")
    return porosity


def permeability_tensor(kx: float, ky: float, angle_deg: float = 0.0) -> FloatArray:
    r"""2D saturated permeability tensor from principal values and the principal direction.

    .. math::

        \mathbf{k}^{sat} = R(\theta)\,\mathrm{diag}(k_x, k_y)\,R(\theta)^T, \qquad
        k_{xx} = k_x c^2 + k_y s^2,\ k_{yy} = k_x s^2 + k_y c^2,\ k_{xy} = (k_x - k_y)\,s c

    with :math:`c = \cos\theta`, :math:`s = \sin\theta`.

    Parameters
    ----------
    kx, ky
        Principal permeabilities (>= 0, not both 0), ``kx`` along the direction at ``angle_deg``.
    angle_deg
        Angle of the ``kx`` principal direction, counter-clockwise from the x axis, in degrees.

    Returns
    -------
    numpy.ndarray
        The symmetric 2x2 tensor. Multiples of 90° give exactly diagonal tensors and
        ``kx == ky`` exactly isotropic ones (the trigonometric round-off is removed).
    """
    kx = _nonnegative("kx", kx)
    ky = _nonnegative("ky", ky)
    if kx == 0.0 and ky == 0.0:
        raise InvalidParameterError("kx, ky", (kx, ky), "at least one must be > 0")
    theta = np.deg2rad(float(angle_deg))
    c, s = np.cos(theta), np.sin(theta)
    c = 0.0 if abs(c) < 1.0e-15 else c
    s = 0.0 if abs(s) < 1.0e-15 else s
    return np.array(
        [[kx * c * c + ky * s * s, (kx - ky) * s * c], [(kx - ky) * s * c, kx * s * s + ky * c * c]]
    )


def skeleton_bulk_modulus(E: float, poisson_ratio: float) -> float:
    r"""Drained bulk modulus of the soil skeleton, :math:`K = E / [3(1 - 2\nu)]`.

    Table 1 of the paper gives Young's modulus only; with :math:`\nu = 1/3`, :math:`K = E`.
    The result has the unit of ``E``.
    """
    E = float(E)
    if not (np.isfinite(E) and E > 0.0):
        raise InvalidParameterError("E", E, "must be finite and > 0")
    if not (-1.0 < poisson_ratio < 0.5):
        raise InvalidParameterError("poisson_ratio", poisson_ratio, "must lie in (-1, 0.5)")
    return E / (3.0 * (1.0 - 2.0 * poisson_ratio))


def storage_coefficient(
    K_w: float,
    K_s: float,
    porosity: float,
    *,
    gamma_w: float = GAMMA_W,
    pressure_unit: str = "kPa",
) -> float:
    r"""Specific storage :math:`C_l = \gamma_w m_v` (1/m) of eq. (28) from the bulk moduli.

    .. math::

        C_l = \gamma_w \left( \frac{n}{K_w} + \frac{1 - n}{K_s} \right)

    This is :math:`m_v = n_l\hat\beta + \hat\alpha` of eq. (16) with :math:`\hat\beta = 1/K_w`
    (eq. 15) and :math:`\hat\alpha = (1 - n)/K_s` (eq. 8), evaluated at saturation
    (:math:`n_l = n S_r \to n`) so that :math:`C_l` is a constant (the saturated value is an
    upper bound of the head-dependent one). It is the classical specific storativity
    :math:`S_0 = \rho_w g(\alpha + n\beta)` of Bear, *Dynamics of Fluids in Porous Media*
    (1972), with the paper's :math:`\hat\alpha` for Bear's skeleton compressibility
    :math:`\alpha`.

    Parameters
    ----------
    K_w
        Bulk modulus of water (Table 1 "elastic coefficient of pore fluid", Table 3
        :math:`K_w^{sat}`: 2e6 kPa). ``numpy.inf`` for incompressible water.
    K_s
        Bulk modulus of the soil (Table 3 :math:`K_s`: 2e5 kPa). Table 1 gives only Young's
        modulus E; the cases use ``skeleton_bulk_modulus(E, 1/3) == E`` (docs/soils.md).
        ``numpy.inf`` for an incompressible solid.
    porosity
        :math:`n \in (0, 1)`.
    gamma_w
        Unit weight of water in kN/m³.
    pressure_unit
        Unit of ``K_w`` and ``K_s``: ``"Pa"``, ``"kPa"`` or ``"MPa"``; they are converted to kPa.

    Returns
    -------
    float
        :math:`C_l` in 1/m (e.g. 3.1392e-5 1/m for Table 3).
    """
    if pressure_unit not in _PRESSURE_TO_KPA:
        raise InvalidParameterError(
            "pressure_unit", pressure_unit, f"valid units are {', '.join(_PRESSURE_TO_KPA)}"
        )
    porosity = _check_porosity(porosity)
    for name, value in (("K_w", K_w), ("K_s", K_s)):
        if not float(value) > 0.0:
            raise InvalidParameterError(name, value, "must be > 0 (numpy.inf for rigid)")
    if not (np.isfinite(gamma_w) and gamma_w > 0.0):
        raise InvalidParameterError("gamma_w", gamma_w, "must be finite and > 0")
    to_kpa = _PRESSURE_TO_KPA[pressure_unit]
    m_v = porosity / (K_w * to_kpa) + (1.0 - porosity) / (K_s * to_kpa)  # 1/kPa
    return gamma_w * m_v  # kN/m³ · 1/kPa = 1/m


def _as_tensor(k_sat: ArrayLike, dim: int | None) -> FloatArray:
    k = np.asarray(k_sat, dtype=float)
    if k.ndim == 0:
        if dim not in (1, 2, 3):
            raise InvalidParameterError("dim", dim, "a scalar k_sat needs dim=1, 2 or 3")
        k = float(k) * np.eye(dim)
    if k.shape not in ((1, 1), (2, 2), (3, 3)):
        raise InvalidParameterError("k_sat", k_sat, "must be a scalar, a 2x2 or a 3x3 tensor")
    if dim is not None and k.shape[0] != dim:
        raise InvalidParameterError("k_sat", k_sat, f"is {k.shape[0]}D but dim={dim}")
    scale = np.max(np.abs(k)) if np.all(np.isfinite(k)) else np.nan
    if not np.isfinite(scale) or scale == 0.0:
        raise InvalidParameterError("k_sat", k_sat, "must be finite and not all zero")
    if np.any(np.diag(k) < 0.0):
        raise InvalidParameterError("k_sat", k_sat, "diagonal permeabilities must be >= 0")
    if np.max(np.abs(k - k.T)) > _TENSOR_RTOL * scale:
        raise InvalidParameterError("k_sat", k_sat, "must be symmetric")
    k = 0.5 * (k + k.T)
    lowest = np.linalg.eigvalsh(k)[0]
    if lowest < -_TENSOR_RTOL * scale:
        raise InvalidParameterError(
            "k_sat", k_sat, f"must be positive semi-definite (smallest eigenvalue {lowest:.6g})"
        )
    k.setflags(write=False)
    return k


@dataclass(frozen=True, eq=False, init=False)
class Material:
    r"""A porous material: soil model, saturated permeability, porosity and storage.

    Parameters
    ----------
    soil
        The hydraulic model (:mod:`sphpetsc.scene.soils`), e.g. ``soils.from_name("gardner", ...)``.
    k_sat
        Saturated permeability :math:`\mathbf{k}^{sat}`: a scalar (isotropic, needs ``dim``), or a
        symmetric positive semi-definite 2x2 or 3x3 tensor (see :func:`permeability_tensor`).
    porosity
        :math:`n \in (0, 1)`.
    storage
        :math:`C_l \ge 0` in 1/m (see :func:`storage_coefficient`); 0 ignores compressibility,
        in which case :math:`\tilde C_{Sr} = 0` in saturated zones.
    k_unit
        Unit of ``k_sat``, one of :data:`TIME_UNITS` (``"m/day"`` etc.); fixes :attr:`time_unit`.
    dim
        Spatial dimension; required for a scalar ``k_sat``, checked otherwise.
    name
        Label used in logs and run summaries.

    Raises
    ------
    InvalidParameterError
        (a ``ValueError``) for a porosity outside (0, 1), a negative, non-symmetric or indefinite
        tensor, a negative storage, or an unknown unit.
    """

    soil: SoilModel
    k_sat: FloatArray
    porosity: float
    storage: float
    k_unit: str
    name: str

    def __init__(
        self,
        *,
        soil: SoilModel | None,
        k_sat: ArrayLike,
        porosity: float,
        storage: float = 0.0,
        k_unit: str = "m/day",
        dim: int | None = None,
        name: str = "",
    ) -> None:
        if soil is not None and not isinstance(soil, SoilModel):
            raise InvalidParameterError(
                "soil", soil, "must be a sphpetsc.scene.soils.SoilModel, or None (always saturated)")
        if k_unit not in TIME_UNITS:
            valid = ", ".join(TIME_UNITS)
            raise InvalidParameterError("k_unit", k_unit, f"valid units are {valid}")
        set_ = object.__setattr__
        set_(self, "soil", soil)
        set_(self, "k_sat", _as_tensor(k_sat, dim))
        set_(self, "porosity", _check_porosity(porosity))
        set_(self, "storage", _nonnegative("storage", storage))
        set_(self, "k_unit", k_unit)
        set_(self, "name", name)
        logger.debug(
            "material %r: soil %s, k_sat %s %s, n %g, C_l %g 1/m",
            name, soil.name if soil else "saturated", self.k_sat.tolist(), k_unit, self.porosity, self.storage,
        )  # fmt: skip

    @property
    def dim(self) -> int:
        """Spatial dimension of :attr:`k_sat` (1, 2 or 3)."""
        return self.k_sat.shape[0]

    @property
    def time_unit(self) -> str:
        """Time unit implied by :attr:`k_unit`: ``"s"``, ``"min"``, ``"h"`` or ``"day"``."""
        return TIME_UNITS[self.k_unit]

    @property
    def needs_off_diagonal(self) -> bool:
        r"""True iff an off-diagonal :math:`k^{sat}_{ij}` (:math:`k_{xy}` in 2D) is non-zero."""
        return bool(np.any(self.k_sat[~np.eye(self.dim, dtype=bool)] != 0.0))

    @property
    def is_anisotropic(self) -> bool:
        """True iff an off-diagonal entry is non-zero or the diagonal entries differ."""
        diagonal = np.diag(self.k_sat)
        return self.needs_off_diagonal or bool(np.any(diagonal != diagonal[0]))

    def relative_permeability(self, h: ArrayLike) -> FloatArray:
        """:math:`k_r(h)` of the soil model (same shape as ``h``)."""
        if self.soil is None:
            return np.ones_like(np.asarray(h, dtype=float))
        return self.soil.relative_permeability(h)

    def permeability(self, h: ArrayLike) -> FloatArray:
        r""":math:`\mathbf{k}(h) = k_r(h)\,\mathbf{k}^{sat}`, shape ``h.shape + (dim, dim)``."""
        return self.relative_permeability(h)[..., None, None] * self.k_sat

    def permeability_component(self, h: ArrayLike, component: str) -> FloatArray:
        r"""Component :math:`k_{ij}(h) = k_r(h)\,k^{sat}_{ij}`, e.g. ``component="xy"``."""
        index = _COMPONENTS.get(component)
        if index is None or max(index) >= self.dim:
            valid = [c for c, ij in _COMPONENTS.items() if max(ij) < self.dim]
            raise InvalidParameterError("component", component, f"valid are {', '.join(valid)}")
        return self.relative_permeability(h) * self.k_sat[index]

    def water_content(self, h: ArrayLike) -> FloatArray:
        r"""Volumetric water content :math:`\theta = n S_r(h)`."""
        if self.soil is None:
            return np.full_like(np.asarray(h, dtype=float), self.porosity)
        return self.porosity * self.soil.saturation(h)

    def moisture_capacity(self, h: ArrayLike) -> FloatArray:
        r"""Specific moisture :math:`C_s = n\,dS_r/dh` of eq. (30) (1/m)."""
        if self.soil is None:
            return np.zeros_like(np.asarray(h, dtype=float))
        return self.porosity * self.soil.dsaturation_dh(h)

    def seepage_storage(self, h: ArrayLike) -> FloatArray:
        r"""Seepage storage term of eq. (30) (1/m).

        .. math::

            \tilde C_{Sr}(h) = C_l + C_s = C_l + n\,\frac{dS_r}{dh} \qquad (30)
        """
        return self.storage + self.moisture_capacity(h)
