r"""Hydraulic constitutive models (soil-water retention and relative permeability).

Each model maps the water-pressure head :math:`h` (length, negative in the unsaturated zone) to the
degree of saturation :math:`S_r(h)` and the relative permeability :math:`k_r(h)` (so that
:math:`\mathbf{k}(h) = k_r(h)\,\mathbf{k}^{sat}`), together with their derivatives
:math:`dS_r/dh` (which gives the specific moisture :math:`C_s = n\,dS_r/dh` of eq. (30) of
Lian et al., CMAME 387 (2021) 114169) and :math:`dk_r/dh` (for Jacobians).

Models are chosen by name through a registry::

    >>> from sphpetsc.scene.soils import from_name
    >>> soil = from_name(
    ...     "van_genuchten_mualem", S_sat=1.0, S_res=0.0625, g_a=3.383, g_n=1.3774, g_l=1.25
    ... )

Registered models (and aliases):

``van_genuchten_mualem`` (``vgm``, ``van_genuchten``)
    eqs. (31)-(32), parameters ``S_sat, S_res, g_a, g_n, g_l`` (Table 1 of the paper).
``gardner`` (``exponential``)
    eq. (75), parameters ``alpha, S_sat, S_res`` (Table 3 of the paper).

All functions are vectorised over ``h`` (any array shape, or a scalar) and return float arrays.
For :math:`h \ge 0` every model is saturated: :math:`S_r = S_{sat}`, :math:`k_r = 1`, and both
derivatives are 0. Lengths are in the unit of the parameters (m in the paper: ``g_a`` and
``alpha`` in 1/m, ``h`` in m).
"""

from __future__ import annotations

import logging
from dataclasses import MISSING, dataclass, fields
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "InvalidParameterError",
    "UnknownModelError",
    "SoilState",
    "SoilModel",
    "VanGenuchtenMualem",
    "Gardner",
    "from_name",
    "available_models",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Largest scaled suction :math:`g_a |h|` evaluated; drier heads (including ``-inf``) are
#: evaluated there, which is the dry limit to double precision (:math:`S_e < 10^{-100}`).
_MAX_SCALED_SUCTION = 1.0e150
#: Smallest scaled suction evaluated (``g_a |h|`` can underflow to 0 for subnormal ``h``).
_MIN_SCALED_SUCTION = float(np.finfo(float).tiny)
#: Default width of the k_r smoothing band in scaled suction :math:`g_a|h|`, used when
#: :math:`g_n < 2` (:class:`VanGenuchtenMualem` ``h_smooth=None``).
SMOOTH_X = 3.0e-3


class InvalidParameterError(InputError):
    """A physical or model parameter is out of range (a ``ValueError``).

    Parameters
    ----------
    parameter
        Name of the offending parameter, as the user spelled it.
    value
        The value that was given.
    reason
        What is wrong, e.g. ``"must be > 1"``.
    """

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        self.parameter = parameter
        self.value = value
        super().__init__(f"invalid {parameter}={value!r}: {reason}")


class UnknownModelError(InvalidParameterError):
    """An unknown soil-model name; the message lists the valid names."""

    def __init__(self, name: str, valid: list[str]) -> None:
        super().__init__(
            "soil model", name, "unknown soil model; valid names are " + ", ".join(valid)
        )


class SoilState(NamedTuple):
    """Retention and permeability of a soil at a set of heads (arrays of the shape of ``h``)."""

    effective_saturation: FloatArray
    saturation: FloatArray
    relative_permeability: FloatArray
    dsaturation_dh: FloatArray
    drelative_permeability_dh: FloatArray


_REGISTRY: dict[str, type[SoilModel]] = {}
_ALIASES: dict[str, str] = {}


def _check_saturations(S_sat: float, S_res: float) -> None:
    if not (np.isfinite(S_sat) and 0.0 < S_sat <= 1.0):
        raise InvalidParameterError("S_sat", S_sat, "must satisfy 0 < S_sat <= 1")
    if not (np.isfinite(S_res) and 0.0 <= S_res):
        raise InvalidParameterError("S_res", S_res, "must be >= 0")
    if S_res >= S_sat:
        raise InvalidParameterError("S_res", S_res, f"must be < S_sat = {S_sat!r}")


def _positive(name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0.0):
        raise InvalidParameterError(name, value, "must be finite and > 0")


@dataclass(frozen=True, kw_only=True)
class SoilModel:
    """Base class of the soil models: the interface the seepage solver uses.

    Subclasses register themselves by name with ``class X(SoilModel, name="x", aliases=(...))``
    and implement :meth:`state`, which evaluates all four quantities from shared intermediates.

    Parameters
    ----------
    S_sat
        Degree of saturation when the pores are filled, :math:`S_{sat}` (``0 < S_sat <= 1``).
    S_res
        Residual degree of saturation, :math:`S_{res}` (``0 <= S_res < S_sat``).
    """

    name: ClassVar[str]

    S_sat: float
    S_res: float

    def __init_subclass__(cls, *, name: str, aliases: tuple[str, ...] = (), **kwargs: object):
        super().__init_subclass__(**kwargs)
        cls.name = name
        _REGISTRY[name] = cls
        for alias in aliases:
            _ALIASES[alias] = name

    def __post_init__(self) -> None:
        _check_saturations(self.S_sat, self.S_res)

    def state(self, h: ArrayLike, *, derivatives: bool = True) -> SoilState:
        """Evaluate :math:`S_e, S_r, k_r, dS_r/dh, dk_r/dh` at ``h`` in one pass
        (``derivatives=False``: dk_r/dh may be skipped)."""
        raise NotImplementedError

    def d2saturation_dh2(self, h: ArrayLike) -> FloatArray:
        r""":math:`d^2S_r/dh^2` (1/length²), for the Newton Jacobian of the h form (its
        :math:`dC/dh`). This default differentiates :meth:`dsaturation_dh` numerically;
        the built-in models override it analytically."""
        h_arr = np.asarray(h, dtype=float)
        eps = 1e-7 * np.maximum(1.0, np.abs(h_arr))
        return (self.dsaturation_dh(h_arr + eps) - self.dsaturation_dh(h_arr - eps)) / (2 * eps)

    def newton_terms(self, h: ArrayLike, *, second: bool = False
                     ) -> tuple[FloatArray, FloatArray | None]:
        r""":math:`dk_r/dh` and, with ``second``, :math:`d^2S_r/dh^2` (else None): what a Newton
        Jacobian adds to a state the residual has evaluated at the same ``h`` without
        derivatives. This default calls :meth:`state` and :meth:`d2saturation_dh2`."""
        dkr = self.state(h, derivatives=True).drelative_permeability_dh
        return dkr, (self.d2saturation_dh2(h) if second else None)

    def saturation(self, h: ArrayLike) -> FloatArray:
        r"""Degree of saturation :math:`S_r(h) = S_{res} + (S_{sat} - S_{res}) S_e(h)`."""
        return self.state(h, derivatives=False).saturation

    def effective_saturation(self, h: ArrayLike) -> FloatArray:
        r""":math:`S_e = (S_r - S_{res})/(S_{sat} - S_{res}) \in [0, 1]`."""
        return self.state(h, derivatives=False).effective_saturation

    def relative_permeability(self, h: ArrayLike) -> FloatArray:
        r""":math:`k_r(h) \in [0, 1]`, so that :math:`\mathbf{k} = k_r \mathbf{k}^{sat}`."""
        return self.state(h, derivatives=False).relative_permeability

    def dsaturation_dh(self, h: ArrayLike) -> FloatArray:
        r""":math:`dS_r/dh \ge 0` (1/length); the specific moisture is :math:`C_s = n\,dS_r/dh`."""
        return self.state(h, derivatives=False).dsaturation_dh

    def drelative_permeability_dh(self, h: ArrayLike) -> FloatArray:
        r""":math:`dk_r/dh \ge 0` (1/length)."""
        return self.state(h).drelative_permeability_dh

    def parameters(self) -> dict[str, float]:
        """The model parameters by their paper names (the keywords of :func:`from_name`)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}


def _split(h: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    h_arr = np.asarray(h, dtype=float)
    return h_arr, h_arr < 0.0


@dataclass(frozen=True, kw_only=True)
class VanGenuchtenMualem(SoilModel, name="van_genuchten_mualem", aliases=("vgm", "van_genuchten")):
    r"""van Genuchten retention curve with the Mualem conductivity model, eqs. (31)-(32).

    .. math::

        S_r = S_{res} + (S_{sat} - S_{res})\,[1 + (g_a |h|)^{g_n}]^{g_c},
        \qquad g_c = \frac{1 - g_n}{g_n} = -m, \quad m = 1 - 1/g_n \qquad (31)

        k_r = S_e^{g_l}\,\bigl[1 - (1 - S_e^{1/m})^{m}\bigr]^2 \qquad (32)

    for :math:`h < 0`, and :math:`S_r = S_{sat}`, :math:`k_r = 1` for :math:`h \ge 0`.

    Parameters
    ----------
    S_sat, S_res
        Saturated and residual degree of saturation (Table 1: ``S_sat``, ``S_res``).
    g_a
        :math:`g_a > 0`, inverse air-entry head (1/length; Table 1 in 1/m).
    g_n
        :math:`g_n > 1`, pore-size distribution index.
    g_l
        Mualem pore-connectivity exponent :math:`g_l` (Table 1; Mualem's default is 0.5).
    h_cap
        Regularisation length (> 0, default 1e-6, same unit as ``h``); see Notes.
    h_smooth
        Smoothing length of :math:`k_r` near saturation (>= 0, same unit as ``h``; 0 gives
        the unmodified curve); see Notes. A change of the model, so it applies to every
        solver. The default ``None`` resolves to :data:`SMOOTH_X` :math:`/ g_a` when
        :math:`g_n < 2` (0.89 mm for the soil of Examples 2-3) and to 0 when :math:`g_n \ge 2`.

    Notes
    -----
    With :math:`g_c = -m`, eq. (32) of the paper,
    :math:`S_e^{g_l}[1 - (1 - S_e^{-1/g_c})^{-g_c}]^2`, is the standard Mualem-van Genuchten
    form implemented here; its restatement as eq. (65),
    :math:`S^{e_{gl}}[1 - (1 - S^{e_{gl}})^{-g_c}]^2`, is garbled and is not used.

    Evaluation is in terms of :math:`x = g_a|h|` and logarithms, so that no cancellation or
    overflow occurs near saturation or at very dry heads: with
    :math:`L = \ln(1 + x^{g_n})`, :math:`S_e = e^{-mL}`,
    :math:`1 - S_e^{1/m} = x^{g_n}/(1 + x^{g_n})`, and

    .. math::

        \frac{dS_e}{dh} = g_a (g_n - 1)\,x^{g_n - 1} (1 + x^{g_n})^{-m-1}, \qquad
        \frac{dk_r}{dh} = S_e^{g_l} B \left[ g_l B \frac{1}{S_e}\frac{dS_e}{dh}
                           + \frac{2}{x} \frac{dS_e}{dh} \right],

    where :math:`B = 1 - (1 - S_e^{1/m})^m`. The derivative :math:`dS_r/dh` is continuous and
    vanishes at :math:`h = 0^-`. For :math:`g_n < 2`, :math:`dk_r/dh \sim 2 g_a (g_n - 1)
    x^{g_n - 2}` is unbounded as :math:`h \to 0^-`; it is therefore capped at its value at
    :math:`h = -h_{cap}` for :math:`-h_{cap} < h < 0` (``k_r`` itself is not modified). For
    :math:`g_n \ge 2` the derivative is bounded and is exact everywhere. Heads drier than
    :math:`g_a|h| = 10^{150}` (including ``-inf``) are evaluated there (the dry limit), and
    :math:`g_a|h|` is floored at the smallest normal double (about 2.2e-308).

    For :math:`g_n < 2` the unbounded slope makes :math:`k_r` itself hard for Newton's
    method: for the soil of Examples 2-3 (:math:`g_n` = 1.3774), :math:`k_r` = 0.96, 0.78, 0.52 at
    a suction of 1e-5, 1e-3, 1e-2 m, and a particle whose head sits near 0 can stall the
    iteration (docs/nonlinear.md). With ``h_smooth`` :math:`= s_0 > 0`, :math:`k_r` on
    :math:`-s_0 < h < 0` is the cubic Hermite interpolant between :math:`k_r = 1,
    dk_r/dh = 0` at :math:`h = 0` and the exact value and slope at :math:`h = -s_0`:
    continuously differentiable with a bounded slope, exact outside the band. This is the
    smoothing that PFLOTRAN offers for its Mualem-van Genuchten curve (its ``SMOOTH``
    keyword, on the saturation axis), and the reason for the air-entry modification of
    Vogel et al. (2001) that HYDRUS offers; :math:`S_r` is not changed.

    The default is on for :math:`g_n < 2` because without it no implicit method solves such
    a soil to tolerance once a seepage face forms: on the Muskat dam (to 20 day) Newton was
    at t = 0.63 day after 150 s with 7,506 of 13,008 steps rejected (dt 2e-8 day),
    Crank-Nicolson and the Picard variants failed earlier still, while with a 1 mm band
    Newton took 65 steps. A 1 mm band moves the
    Example 3 discharge of a converged finite-volume reference by less than 1e-5 of itself and
    its exit point by less than 2e-4 m (bench/example3_smoothing.md); the default band is
    narrower than that in :math:`g_a|h|`, which is what makes it independent of the length
    unit.
    """

    g_a: float
    g_n: float
    g_l: float = 0.5
    h_cap: float = 1.0e-6
    h_smooth: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("g_a", self.g_a)
        if not (np.isfinite(self.g_n) and self.g_n > 1.0):
            raise InvalidParameterError("g_n", self.g_n, "must be finite and > 1")
        if self.h_smooth is None:
            object.__setattr__(self, "h_smooth",
                               SMOOTH_X / self.g_a if self.g_n < 2.0 else 0.0)
        if not np.isfinite(self.g_l):
            raise InvalidParameterError("g_l", self.g_l, "must be finite")
        _positive("h_cap", self.h_cap)
        if not (isinstance(self.h_smooth, (int, float)) and np.isfinite(self.h_smooth)
                and self.h_smooth >= 0.0):
            raise InvalidParameterError("h_smooth", self.h_smooth, "must be finite and >= 0")
        if self.h_smooth > 0.0:
            # exact k_r and dk_r/dh at h = -h_smooth: the ends of the Hermite band
            raw = VanGenuchtenMualem(S_sat=self.S_sat, S_res=self.S_res, g_a=self.g_a,
                                     g_n=self.g_n, g_l=self.g_l,
                                     h_cap=min(self.h_cap, self.h_smooth), h_smooth=0.0)
            st = raw.state(np.array([-self.h_smooth]))
            object.__setattr__(self, "_band", (float(st.relative_permeability[0]),
                                               float(st.drelative_permeability_dh[0])))

    def _smooth(self, h_arr: FloatArray, k_r: FloatArray, dkr: FloatArray | None) -> None:
        """Overwrite k_r (and dk_r/dh) on the band -h_smooth < h < 0 (in place)."""
        s0 = self.h_smooth
        band = (h_arr < 0.0) & (h_arr > -s0)
        if not band.any():
            return
        k0, g0 = self._band  # g0 = dk_r/dh at -s0 (> 0: k_r rises towards saturation)
        t = -h_arr[band] / s0  # 0 at saturation, 1 at the band's dry end
        t2, t3 = t * t, t * t * t
        # Hermite basis on t: value 1, slope 0 at t = 0; value k0, slope -s0 g0 (d/dt) at t = 1
        k_r[band] = (2 * t3 - 3 * t2 + 1) + (-2 * t3 + 3 * t2) * k0 + (t3 - t2) * (-s0 * g0)
        if dkr is not None:
            dk_dt = (6 * t2 - 6 * t) + (-6 * t2 + 6 * t) * k0 + (3 * t2 - 2 * t) * (-s0 * g0)
            dkr[band] = -dk_dt / s0  # dt/dh = -1/s0

    @property
    def m(self) -> float:
        r""":math:`m = 1 - 1/g_n = -g_c`."""
        return 1.0 - 1.0 / self.g_n

    @staticmethod
    def _logs(u: FloatArray) -> tuple[FloatArray, FloatArray]:
        r""":math:`L = \ln(1 + x^{g_n})` and :math:`\ln(1 - S_e^{1/m}) = \ln[x^{g_n}/(1 +
        x^{g_n})]` from :math:`u = \ln x^{g_n}`, through one :math:`t = \ln(1 + e^{-|u|})`:
        :math:`L = \max(u, 0) + t` and :math:`\ln(1 - S_e^{1/m}) = \min(u, 0) - t` (no
        cancellation, wet or dry)."""
        t = np.abs(u)
        np.negative(t, out=t)
        np.exp(t, out=t)
        np.log1p(t, out=t)
        L = np.maximum(u, 0.0)
        L += t
        lomw = np.minimum(u, 0.0)
        lomw -= t
        return L, lomw

    def state(self, h: ArrayLike, *, derivatives: bool = True) -> SoilState:
        """All five quantities; ``derivatives=False`` skips dk_r/dh (returned as zeros): the
        explicit rate and the Picard/mixed-form residual need only S, k_r and dS/dh.

        In place (one temporary per operation), and dk_r/dh from the same logarithms: two
        exponentials more (measured in docs/newton-cost.md against two evaluations).
        """
        h_arr = np.asarray(h, dtype=float)
        if h_arr.ndim != 1:
            st = self.state(h_arr.reshape(-1), derivatives=derivatives)
            return SoilState(*(a.reshape(h_arr.shape) for a in st))
        n = len(h_arr)
        S_e, k_r, dsat = np.empty(n), np.empty(n), np.empty(n)
        dkr = np.empty(n) if derivatives else np.zeros(n)
        self._curves(h_arr, S_e, k_r, dsat, dkr if derivatives else None)
        if self.h_smooth > 0.0:
            self._smooth(h_arr, k_r, dkr if derivatives else None)
        sat = (self.S_sat - self.S_res) * S_e
        sat += self.S_res
        return SoilState(effective_saturation=S_e, saturation=sat, relative_permeability=k_r,
                         dsaturation_dh=dsat, drelative_permeability_dh=dkr)

    def _curves(self, h, S_e, k_r, dsat, dkr) -> None:
        """:meth:`state` into the given output arrays. Every head goes through the
        unsaturated formulas (a saturated one at the smallest suction) and the saturated
        ones are then set; with ``dkr`` also dk_r/dh, at the capped suction for g_n < 2."""
        m = self.m
        unsat = h < 0.0
        x = np.multiply(h, -self.g_a)
        np.clip(x, _MIN_SCALED_SUCTION, _MAX_SCALED_SUCTION, out=x)
        log_x = np.log(x, out=x)
        u = self.g_n * log_x  # ln x^n
        L, lomw = self._logs(u)
        log_Se = -m * L
        B = np.multiply(lomw, m, out=lomw)
        np.expm1(B, out=B)
        np.negative(B, out=B)  # B = 1 - (1 - S_e^(1/m))^m
        E = np.multiply(u, m, out=u)
        E += self._log_c
        E -= (m + 1.0) * L  # ln dS_e/dh
        np.exp(log_Se, out=S_e)
        Se_l = self._se_power(S_e, log_Se)
        np.multiply(B, B, out=k_r)
        if isinstance(Se_l, np.ndarray):
            k_r *= Se_l
        np.exp(E, out=dsat)
        dsat *= self.S_sat - self.S_res
        wet = ~unsat  # (NaN heads too: h < 0 is false)
        if wet.any():
            S_e[wet] = 1.0
            k_r[wet] = 1.0
            dsat[wet] = 0.0
            E[wet] = -np.inf  # dk_r/dh = 0 (and no overflow at the floored suction)
        if dkr is None:
            return
        if self.g_n < 2.0:
            # dk_r/dh is evaluated at the suction capped at g_a h_cap (see Notes): the chain
            # again on the (few) capped unsaturated heads
            log_cap = np.log(self.g_a * self.h_cap)
            cap = np.flatnonzero((log_x < log_cap) & unsat)
            if len(cap):
                lx = np.full(len(cap), log_cap)
                uc = self.g_n * lx
                Lc, lomwc = self._logs(uc)
                log_x[cap], L[cap] = lx, Lc
                B[cap] = -np.expm1(m * lomwc)
                E[cap] = self._log_c + m * uc - (m + 1.0) * Lc
                lSe = -m * Lc
                log_Se[cap] = lSe
                if isinstance(Se_l, np.ndarray):
                    Se_l[cap] = self._se_power(np.exp(lSe), lSe)
        # dk_r/dh = S_e^l B [l B (dS_e/dh)/S_e + 2 (dS_e/dh)/x]
        a = np.subtract(E, log_Se, out=log_Se)
        np.exp(a, out=a)
        a *= self.g_l
        a *= B
        b = np.subtract(E, log_x, out=E)
        np.exp(b, out=b)
        b *= 2.0
        a += b
        a *= B
        if isinstance(Se_l, np.ndarray):
            a *= Se_l
        dkr[:] = a

    @property
    def _log_c(self) -> float:
        return float(np.log(self.g_a * (self.g_n - 1.0)))

    def _se_power(self, Se: FloatArray, log_Se: FloatArray) -> FloatArray | float:
        r""":math:`S_e^{g_l}` (1 for :math:`g_l = 0`, a square root for 0.5)."""
        if self.g_l == 0.0:
            return 1.0
        return np.sqrt(Se) if self.g_l == 0.5 else np.exp(self.g_l * log_Se)

    def newton_terms(self, h: ArrayLike, *, second: bool = False
                     ) -> tuple[FloatArray, FloatArray | None]:
        """dk_r/dh and d²S_r/dh²: the same numbers as :meth:`state` and
        :meth:`d2saturation_dh2`."""
        dkr = self.state(h, derivatives=True).drelative_permeability_dh
        return dkr, (self.d2saturation_dh2(h) if second else None)

    def _capped(self, h: ArrayLike):
        """h, the unsaturated selection and the logarithms of the suction x = g_a|h|, capped
        at g_a h_cap for g_n < 2: what the derivatives are evaluated at."""
        h_arr, unsaturated = _split(h)
        sel = slice(None) if (h_arr.ndim and unsaturated.all()) else unsaturated
        x = np.clip(-self.g_a * h_arr[sel], _MIN_SCALED_SUCTION, _MAX_SCALED_SUCTION)
        log_x = np.log(x)
        if self.g_n < 2.0:
            log_x = np.maximum(log_x, np.log(self.g_a * self.h_cap))
        u = self.g_n * log_x
        L, lomw = self._logs(u)
        return h_arr, sel, log_x, u, L, lomw

    def _second(self, h_arr, sel, log_x, u, L) -> FloatArray:
        n, m = self.g_n, self.m
        out = np.zeros_like(h_arr)
        base = (n - 2.0) * log_x - (m + 2.0) * L
        c2 = (self.S_sat - self.S_res) * self.g_a * self.g_a * (n - 1.0)
        out[sel] = -c2 * ((n - 1.0) * np.exp(base) - n * np.exp(base + u))
        return out

    def d2saturation_dh2(self, h: ArrayLike) -> FloatArray:
        r"""Analytic second derivative, 0 for :math:`h \ge 0`:

        .. math::
            \frac{d^2S_r}{dh^2} = -(S_{sat} - S_{res})\, g_a^2 (g_n - 1)\,x^{g_n-2}
                (1 + x^{g_n})^{-m-2}\bigl[(g_n - 1) - g_n x^{g_n}\bigr],

        evaluated in logarithms (no overflow when dry); for :math:`g_n < 2` it is unbounded as
        :math:`h \to 0^-` and is evaluated at :math:`-h_{cap}` there, like dk_r/dh."""
        h_arr, sel, log_x, u, L, _ = self._capped(h)
        return self._second(h_arr, sel, log_x, u, L)


@dataclass(frozen=True, kw_only=True)
class Gardner(SoilModel, name="gardner", aliases=("exponential",)):
    r"""Gardner exponential soil, eq. (75) (the paper's Example 1).

    .. math::

        S_r = S_{res} + (S_{sat} - S_{res})\,e^{-\alpha |h|}, \qquad
        k_r = e^{-\alpha |h|} \qquad (75)

    for :math:`h < 0`; saturated for :math:`h \ge 0`. The derivatives are
    :math:`dS_r/dh = (S_{sat} - S_{res})\,\alpha e^{\alpha h}` and
    :math:`dk_r/dh = \alpha e^{\alpha h}` for :math:`h < 0`.

    Parameters
    ----------
    alpha
        :math:`\alpha_l > 0` (1/length; Table 3: 2 1/m).
    S_sat, S_res
        Saturated and residual degree of saturation (Table 3: 1.0 and 0.23).

    Notes
    -----
    Both derivatives jump from :math:`\alpha(S_{sat} - S_{res})` resp. :math:`\alpha` at
    :math:`h = 0^-` to 0 at :math:`h = 0`, as the model itself has a kink there.
    """

    alpha: float

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("alpha", self.alpha)

    def state(self, h: ArrayLike, *, derivatives: bool = True) -> SoilState:
        h_arr, unsat = _split(h)
        e = np.where(unsat, np.exp(self.alpha * np.where(unsat, h_arr, 0.0)), 1.0)
        de = np.where(unsat, self.alpha * e, 0.0)
        span = self.S_sat - self.S_res
        return SoilState(
            effective_saturation=e,
            saturation=self.S_res + span * e,
            relative_permeability=e,
            dsaturation_dh=span * de,
            drelative_permeability_dh=de,
        )

    def d2saturation_dh2(self, h: ArrayLike) -> FloatArray:
        r""":math:`d^2S_r/dh^2 = (S_{sat} - S_{res})\,\alpha^2 e^{\alpha h}` for h < 0, else 0."""
        h_arr, unsat = _split(h)
        return np.where(unsat, (self.S_sat - self.S_res) * self.alpha**2
                        * np.exp(self.alpha * np.where(unsat, h_arr, 0.0)), 0.0)


def available_models() -> list[str]:
    """Names of the registered soil models (without aliases), sorted."""
    return sorted(_REGISTRY)


def from_name(name: str, **params: float) -> SoilModel:
    """Build a registered soil model by name.

    Parameters
    ----------
    name
        A registered name or alias (case-insensitive; ``-`` and spaces count as ``_``), see
        :func:`available_models`.
    **params
        The model's parameters by their paper names, e.g. ``S_sat, S_res, g_a, g_n, g_l`` for
        ``van_genuchten_mualem`` and ``alpha, S_sat, S_res`` for ``gardner``.

    Raises
    ------
    UnknownModelError
        ``name`` is not registered (the message lists the valid names).
    InvalidParameterError
        A parameter is missing, unknown, or out of range.
    """
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    key = _ALIASES.get(key, key)
    if key not in _REGISTRY:
        valid = [
            f"{n} (aliases: {', '.join(a for a, t in _ALIASES.items() if t == n)})"
            if n in _ALIASES.values()
            else n
            for n in available_models()
        ]
        raise UnknownModelError(name, valid)
    cls = _REGISTRY[key]
    accepted = {f.name: f for f in fields(cls) if f.init}
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise InvalidParameterError(
            unknown[0],
            params[unknown[0]],
            f"not a parameter of {key}; accepted: {', '.join(accepted)}",
        )
    missing = [
        f.name
        for f in accepted.values()
        if f.name not in params and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise InvalidParameterError(missing[0], None, f"required by {key}")
    model = cls(**params)
    logger.debug("soil model %s %s", key, model.parameters())
    return model
