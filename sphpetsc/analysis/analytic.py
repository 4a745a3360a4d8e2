r"""Analytical reference solutions and loaders for the tabulated reference data.

* :func:`gardner_steady_state` -- steady 1D pressure-head profile above a water table for a
  constant surface flux in a Gardner soil (Gardner 1958), the large-time limit of the next;
* :class:`SrivastavaYeh` -- the exact transient 1D infiltration/evaporation solution of
  Srivastava & Yeh (1991), Water Resour. Res. 27(5), 753-762, their eqs. (12a-b), homogeneous
  case, as summarised in ``reference/srivastava_yeh_1991.md``;
* :func:`example1_solution`, :func:`example1_pressure_head` -- that solution for Example 1 of
  Lian et al., CMAME 387 (2021) 114169 (Section 5.1, eq. 75, Table 3);
* loaders for ``srivastava_yeh_caseA_psi.csv``, ``srivastava_yeh_caseA_flux.csv`` and
  ``polubarinova_kochina_dam.csv``.

Conventions: :math:`z` is the height above the water table (:math:`0 \le z \le L`), the flux
:math:`q` is positive *downward* (infiltration :math:`q > 0`, evaporation :math:`q < 0`), and the
Gardner soil is :math:`K(\psi) = K_s e^{\alpha\psi}`,
:math:`\theta(\psi) = \theta_r + (\theta_s - \theta_r) e^{\alpha\psi}` (eq. 75 with
:math:`\theta = n S_r`). Any consistent units.
"""

from __future__ import annotations

import functools
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.special import erfc

from ..scene.soils import InvalidParameterError

__all__ = [
    "gardner_steady_state",
    "gardner_evaporation_limit",
    "srivastava_yeh_eigenvalues",
    "SrivastavaYeh",
    "EXAMPLE1",
    "example1_solution",
    "example1_pressure_head",
    "srivastava_yeh_case_a",
    "REFERENCE_DIR_ENV",
    "reference_file",
    "PsiTable",
    "FluxTable",
    "load_srivastava_yeh_psi",
    "load_srivastava_yeh_flux",
    "load_polubarinova_kochina_dam",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def gardner_evaporation_limit(
    *, k_sat: float, alpha: float, height: float, psi0: float = 0.0
) -> float:
    r"""Largest evaporation rate with a steady state in a column of height ``height``.

    .. math::

        |q|_{max} = \frac{K_s e^{\alpha\psi_0}}{e^{\alpha L} - 1}

    (Gardner 1958): for a stronger evaporation the surface head of the steady profile would be
    :math:`-\infty`. For Example 1 (:math:`K_s = 1` m/day, :math:`\alpha = 2` 1/m,
    :math:`L = 3` m) it is 2.4849e-3 m/day, just above the paper's 2e-3 m/day.
    """
    return k_sat * np.exp(alpha * psi0) / np.expm1(alpha * height)


def gardner_steady_state(
    z: ArrayLike, *, q: float, k_sat: float, alpha: float, psi0: float = 0.0
) -> FloatArray:
    r"""Steady pressure head above a water table for a constant downward surface flux ``q``.

    .. math::

        \psi_{ss}(z) = \frac{1}{\alpha}\ln\left[\hat q - (\hat q - e^{\alpha\psi_0})\,
        e^{-\alpha z}\right], \qquad \hat q = q / K_s,

    the solution of :math:`K(\psi)(d\psi/dz + 1) = q` with :math:`\psi(0) = \psi_0`,
    :math:`K = K_s e^{\alpha\psi}` (Gardner 1958; Srivastava & Yeh 1991). ``q = 0`` gives the
    hydrostatic profile :math:`\psi = \psi_0 - z` (the paper's initial state :math:`h = -z`).

    Parameters
    ----------
    z
        Height above the water table (any shape, >= 0).
    q
        Surface flux, positive downward (infiltration), negative for evaporation.
    k_sat, alpha
        Gardner parameters :math:`K_s > 0`, :math:`\alpha > 0`.
    psi0
        Head at the water table :math:`z = 0` (default 0).

    Raises
    ------
    InvalidParameterError
        If the evaporation exceeds :func:`gardner_evaporation_limit` at the largest ``z``.
    """
    z_arr = np.asarray(z, dtype=float)
    q_hat = q / k_sat
    argument = q_hat - (q_hat - np.exp(alpha * psi0)) * np.exp(-alpha * z_arr)
    if np.any(argument <= 0.0):
        limit = gardner_evaporation_limit(
            k_sat=k_sat, alpha=alpha, height=float(np.max(z_arr)), psi0=psi0
        )
        raise InvalidParameterError(
            "q", q, f"no steady state up to z = {np.max(z_arr):g}: evaporation limit is {limit:.6g}"
        )
    return np.log(argument) / alpha


def _eigen_function(lam: float, alpha_L: float) -> float:
    return np.sin(lam * alpha_L) + 2.0 * lam * np.cos(lam * alpha_L)


@functools.lru_cache(maxsize=16)
def _eigenvalues_cached(alpha_L: float, count: int) -> FloatArray:
    lam = np.empty(count)
    for n in range(1, count + 1):
        lo, hi = (n - 0.5) * np.pi / alpha_L, n * np.pi / alpha_L
        lam[n - 1] = brentq(_eigen_function, lo, hi, args=(alpha_L,), xtol=1e-15, rtol=1e-15)
    lam.setflags(write=False)
    return lam


def srivastava_yeh_eigenvalues(alpha_L: float, count: int) -> FloatArray:
    r"""The first ``count`` positive roots of :math:`\tan(\lambda\hat L) + 2\lambda = 0`.

    Each root is bracketed in :math:`((n - \tfrac12)\pi/\hat L,\ n\pi/\hat L)`, where
    :math:`f(\lambda) = \sin(\lambda\hat L) + 2\lambda\cos(\lambda\hat L)` (no poles) changes
    sign exactly once, and found by Brent's method to 1e-15 (absolute and relative).

    Parameters
    ----------
    alpha_L
        :math:`\hat L = \alpha L > 0`.
    count
        Number of eigenvalues (>= 1).
    """
    if not alpha_L > 0.0:
        raise InvalidParameterError("alpha_L", alpha_L, "must be > 0")
    if count < 1:
        raise InvalidParameterError("count", count, "must be >= 1")
    return _eigenvalues_cached(float(alpha_L), int(count))


@dataclass(frozen=True, kw_only=True)
class SrivastavaYeh:
    r"""Exact transient 1D infiltration/evaporation toward a water table (Srivastava & Yeh 1991).

    Column :math:`0 \le z \le L`, Gardner soil, :math:`\psi(0, t) = \psi_0`, initial steady
    state for the downward surface flux :math:`q_A`, surface flux :math:`q_B` for
    :math:`t > 0`. With :math:`Z = \alpha z`, :math:`\hat L = \alpha L`,
    :math:`\hat K = K/K_s`, :math:`\hat q = q/K_s`, :math:`T = \alpha K_s t/(\theta_s - \theta_r)`:

    .. math::

        \hat K(Z, T) = \hat q_B - (\hat q_B - e^{\alpha\psi_0}) e^{-Z}
            - 4(\hat q_B - \hat q_A)\, e^{(\hat L - Z)/2} e^{-T/4} \sum_{n \ge 1}
              \frac{\sin(\lambda_n \hat L) \sin(\lambda_n Z)\, e^{-\lambda_n^2 T}}
                   {1 + \hat L/2 + 2\lambda_n^2 \hat L}  \qquad (12a)

        q(0, t) = K_s \hat q_B - 4 K_s (\hat q_B - \hat q_A)\, e^{\hat L/2} e^{-T/4}
            \sum_{n \ge 1} \frac{\lambda_n \sin(\lambda_n \hat L)\, e^{-\lambda_n^2 T}}
                                {1 + \hat L/2 + 2\lambda_n^2 \hat L}  \qquad (12b)

    with :math:`\lambda_n` from :func:`srivastava_yeh_eigenvalues`;
    :math:`\psi = \ln(\hat K)/\alpha` and :math:`\theta = \theta_r + (\theta_s - \theta_r)\hat K`.

    Parameters
    ----------
    k_sat, alpha
        Gardner :math:`K_s > 0` (length/time) and :math:`\alpha > 0` (1/length).
    theta_s, theta_r
        Saturated and residual volumetric water content, :math:`\theta_s > \theta_r \ge 0`
        (:math:`n S_{sat}` and :math:`n S_{res}` in the paper's notation).
    height
        Column height :math:`L > 0`.
    q_initial, q_final
        :math:`q_A` (the flux of the initial steady state) and :math:`q_B` (for :math:`t > 0`),
        positive downward.
    psi0
        Head at the water table.
    tolerance
        Bound on the truncation error of the series for :math:`\hat K` and for
        :math:`q(0, t)/K_s` (default 1e-12); see Notes.
    max_eigenvalues
        Largest number of terms allowed (default 20000); smaller times raise an error.

    Notes
    -----
    The number of terms is chosen per call from the smallest positive time requested, as the
    smallest :math:`N` whose rigorous tail bound is below ``tolerance``. With
    :math:`\mu_N = (N - \tfrac12)\pi/\hat L \le \lambda_{N+1}`, :math:`a = 1 + \hat L/2`,
    :math:`b = 2\hat L` and :math:`\sum_{n > N} e^{-\lambda_n^2 T} \le
    \int_N^\infty e^{-\mu(s)^2 T} ds
    = \frac{\hat L}{2\sqrt{\pi T}}\operatorname{erfc}(\mu_N\sqrt T)`,

    .. math::

        |\text{tail}_{\hat K}| \le 4|\hat q_B - \hat q_A| e^{\hat L/2 - T/4}
            \frac{1}{a + b\mu_N^2} \frac{\hat L}{2\sqrt{\pi T}}\operatorname{erfc}(\mu_N\sqrt T),
        \qquad
        |\text{tail}_{q}|/K_s \le 4|\hat q_B - \hat q_A| e^{\hat L/2 - T/4}
            \frac{1}{2\sqrt{ab}} \frac{\hat L}{2\sqrt{\pi T}}\operatorname{erfc}(\mu_N\sqrt T).

    For case A of the reference table (:math:`\hat L = 10`) this gives 33 terms at
    :math:`T = 0.29` (t = 0.1 h); for Example 1 (:math:`\hat L = 6`), t = 0.01 day needs 40
    terms. At :math:`t = 0` the initial steady state is returned exactly (the series converges
    only slowly there). The error in :math:`\psi` is about ``tolerance`` / :math:`(\alpha\hat K)`.
    """

    k_sat: float
    alpha: float
    theta_s: float
    theta_r: float
    height: float
    q_initial: float
    q_final: float
    psi0: float = 0.0
    tolerance: float = 1.0e-12
    max_eigenvalues: int = 20000

    def __post_init__(self) -> None:
        for name in ("k_sat", "alpha", "height", "tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise InvalidParameterError(name, value, "must be finite and > 0")
        if not (0.0 <= self.theta_r < self.theta_s <= 1.0):
            raise InvalidParameterError(
                "theta_r, theta_s", (self.theta_r, self.theta_s), "need 0 <= theta_r < theta_s <= 1"
            )
        gardner_steady_state(
            self.height, q=self.q_initial, k_sat=self.k_sat, alpha=self.alpha, psi0=self.psi0
        )
        gardner_steady_state(
            self.height, q=self.q_final, k_sat=self.k_sat, alpha=self.alpha, psi0=self.psi0
        )

    @property
    def alpha_L(self) -> float:
        r""":math:`\hat L = \alpha L`."""
        return self.alpha * self.height

    def dimensionless_time(self, t: ArrayLike) -> FloatArray:
        r""":math:`T = \alpha K_s t / (\theta_s - \theta_r)`."""
        return self.alpha * self.k_sat * np.asarray(t, dtype=float) / (self.theta_s - self.theta_r)

    def truncation_bound(self, count: ArrayLike, T: float) -> FloatArray:
        """Bound on the truncation error after ``count`` terms at dimensionless time ``T > 0``.

        The maximum of the two bounds of the Notes (for :math:`\\hat K` and for :math:`q/K_s`).
        """
        N = np.asarray(count, dtype=float)
        aL = self.alpha_L
        a, b = 1.0 + 0.5 * aL, 2.0 * aL
        mu = (N - 0.5) * np.pi / aL
        prefactor = 4.0 * abs(self.q_final - self.q_initial) / self.k_sat
        tail_sum = aL / (2.0 * np.sqrt(np.pi * T)) * erfc(mu * np.sqrt(T))
        envelope = prefactor * np.exp(0.5 * aL - 0.25 * T) * tail_sum
        return envelope * np.maximum(1.0 / (a + b * mu**2), 0.5 / np.sqrt(a * b))

    def eigenvalue_count(self, t_min: float) -> int:
        """Number of terms for truncation error <= ``tolerance`` at all times >= ``t_min`` > 0."""
        T = float(self.dimensionless_time(t_min))
        if not T > 0.0:
            raise InvalidParameterError("t_min", t_min, "must be > 0")
        counts = np.arange(1, self.max_eigenvalues + 1)
        ok = self.truncation_bound(counts, T) <= self.tolerance
        if not ok.any():
            raise InvalidParameterError(
                "t",
                t_min,
                f"needs more than max_eigenvalues={self.max_eigenvalues} terms for tolerance "
                f"{self.tolerance:g}",
            )
        return int(counts[np.argmax(ok)])

    def steady_state(self, z: ArrayLike, *, final: bool = True) -> FloatArray:
        """Steady head for ``q_final`` (the large-t limit) or, if ``final=False``, ``q_initial``."""
        q = self.q_final if final else self.q_initial
        return gardner_steady_state(z, q=q, k_sat=self.k_sat, alpha=self.alpha, psi0=self.psi0)

    def _series_terms(self, t_positive: FloatArray) -> FloatArray:
        count = self.eigenvalue_count(float(np.min(t_positive)))
        logger.debug("Srivastava-Yeh: %d eigenvalues for t >= %g", count, np.min(t_positive))
        return srivastava_yeh_eigenvalues(self.alpha_L, count)

    def _times(self, t: ArrayLike) -> FloatArray:
        t_arr = np.asarray(t, dtype=float)
        if np.any(t_arr < 0.0) or not np.all(np.isfinite(t_arr)):
            raise InvalidParameterError("t", t, "times must be finite and >= 0")
        return t_arr

    def relative_conductivity(self, z: ArrayLike, t: ArrayLike) -> FloatArray:
        r""":math:`\hat K(z, t) = K/K_s` of eq. (12a); ``z`` and ``t`` broadcast against each other.

        E.g. ``relative_conductivity(z[:, None], t[None, :])`` gives a (z, t) table.
        """
        z_arr, t_arr = np.broadcast_arrays(np.asarray(z, dtype=float), self._times(t))
        q_a, q_b = self.q_initial / self.k_sat, self.q_final / self.k_sat
        k0 = np.exp(self.alpha * self.psi0)
        Z = self.alpha * z_arr
        positive = t_arr > 0.0
        K_hat = np.array(q_a - (q_a - k0) * np.exp(-Z))  # initial steady state, exact at t = 0
        if np.any(positive):
            Zp, Tp = Z[positive], self.dimensionless_time(t_arr[positive])
            lam = self._series_terms(t_arr[positive])
            aL = self.alpha_L
            weights = np.sin(lam * aL) / (1.0 + 0.5 * aL + 2.0 * lam**2 * aL)
            exponent = 0.5 * (aL - Zp) - 0.25 * Tp
            series = np.zeros_like(Zp)
            for block in np.array_split(np.arange(lam.size), max(1, lam.size // 256)):
                lb = lam[block]
                series += np.sum(
                    weights[block]
                    * np.sin(lb * Zp[..., None])
                    * np.exp(exponent[..., None] - lb**2 * Tp[..., None]),
                    axis=-1,
                )
            K_hat[positive] = q_b - (q_b - k0) * np.exp(-Zp) - 4.0 * (q_b - q_a) * series
        return K_hat

    def pressure_head(self, z: ArrayLike, t: ArrayLike) -> FloatArray:
        r"""Pressure head :math:`\psi(z, t) = \ln(\hat K)/\alpha` (broadcast over ``z``, ``t``)."""
        return np.log(self.relative_conductivity(z, t)) / self.alpha

    def water_content(self, z: ArrayLike, t: ArrayLike) -> FloatArray:
        r""":math:`\theta(z, t) = \theta_r + (\theta_s - \theta_r)\hat K`."""
        return self.theta_r + (self.theta_s - self.theta_r) * self.relative_conductivity(z, t)

    def water_table_flux(self, t: ArrayLike) -> FloatArray:
        r"""Downward flux reaching the water table, :math:`q(0, t)` of eq. (12b)."""
        t_arr = self._times(t)
        flux = np.full(t_arr.shape, float(self.q_initial))
        positive = t_arr > 0.0
        if np.any(positive):
            Tp = self.dimensionless_time(t_arr[positive])
            lam = self._series_terms(t_arr[positive])
            aL = self.alpha_L
            weights = lam * np.sin(lam * aL) / (1.0 + 0.5 * aL + 2.0 * lam**2 * aL)
            series = np.sum(
                weights * np.exp(0.5 * aL - 0.25 * Tp[..., None] - lam**2 * Tp[..., None]), axis=-1
            )
            flux[positive] = self.q_final - 4.0 * (self.q_final - self.q_initial) * series
        return flux


#: Example 1 of the paper (Section 5.1, Table 3): lengths in m, times in days.
EXAMPLE1: Final[dict[str, float]] = {
    "height": 3.0,
    "k_sat": 1.0,
    "alpha": 2.0,
    "porosity": 0.4,
    "S_sat": 1.0,
    "S_res": 0.23,
    "infiltration": 0.1,
    "evaporation": -0.002,
    "duration": 5.0,
}


def example1_solution(case: str) -> SrivastavaYeh:
    r"""Exact solution of the paper's Example 1 (Section 5.1, Table 3), in m and days.

    :math:`L = 3` m, :math:`K_s = 1` m/day, :math:`\alpha = 2` 1/m,
    :math:`\theta_s = n S_{sat} = 0.4`, :math:`\theta_r = n S_{res} = 0.092`; the initial
    state :math:`h = -z` is the steady state for :math:`q_A = 0`, and for :math:`t > 0` the
    surface flux is :math:`q_B = 0.1` m/day (``case="infiltration"``) or :math:`-0.002` m/day
    (``case="evaporation"``). The paper's storage :math:`C_l` is not part of this solution.
    """
    if case not in ("infiltration", "evaporation"):
        raise InvalidParameterError("case", case, "valid cases are infiltration, evaporation")
    p = EXAMPLE1
    return SrivastavaYeh(
        k_sat=p["k_sat"],
        alpha=p["alpha"],
        theta_s=p["porosity"] * p["S_sat"],
        theta_r=p["porosity"] * p["S_res"],
        height=p["height"],
        q_initial=0.0,
        q_final=p[case],
    )


def example1_pressure_head(z: ArrayLike, t: ArrayLike, *, case: str) -> FloatArray:
    """Pressure head (m) of Example 1 at height ``z`` (m) and time ``t`` (days), broadcast."""
    return example1_solution(case).pressure_head(z, t)


def srivastava_yeh_case_a() -> SrivastavaYeh:
    """The parameter set of the reference tables ``srivastava_yeh_caseA_*.csv`` (cm and hours)."""
    return SrivastavaYeh(
        k_sat=1.0, alpha=1.0, theta_s=0.40, theta_r=0.06, height=10.0, q_initial=0.1, q_final=0.9
    )


#: Environment variable naming the directory of the reference data files.
REFERENCE_DIR_ENV: Final[str] = "SPHPETSC_REFERENCE_DIR"

_REPO_ROOT = Path(__file__).resolve().parents[2]
_REFERENCE_DIRS: Final[tuple[Path, ...]] = (
    _REPO_ROOT / "tests" / "data" / "reference",
    _REPO_ROOT.parent / "shared" / "reference",
)


def reference_file(filename: str) -> Path:
    """Locate a reference data file.

    Searched in order: ``$SPHPETSC_REFERENCE_DIR``, ``<repo>/tests/data/reference``,
    ``<repo>/../shared/reference``.

    Raises
    ------
    FileNotFoundError
        Listing the directories searched.
    """
    env = os.environ.get(REFERENCE_DIR_ENV)
    directories = ((Path(env),) if env else ()) + _REFERENCE_DIRS
    for directory in directories:
        if (directory / filename).is_file():
            return directory / filename
    searched = ", ".join(str(d) for d in directories)
    raise FileNotFoundError(f"reference file {filename!r} not found in: {searched}")


def _read_csv(path: Path) -> tuple[list[str], FloatArray]:
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    header = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return header, data


class PsiTable(NamedTuple):
    """A (z, t) table of pressure head: ``psi[i, j]`` at ``z[i]``, ``t[j]``."""

    z: FloatArray
    t: FloatArray
    psi: FloatArray


class FluxTable(NamedTuple):
    """Flux ``flux[j]`` at time ``t[j]``."""

    t: FloatArray
    flux: FloatArray


def load_srivastava_yeh_psi(path: str | Path | None = None) -> PsiTable:
    """Load ``srivastava_yeh_caseA_psi.csv``: z (cm), t (h, from the column names), psi (cm)."""
    header, data = _read_csv(Path(path) if path else reference_file("srivastava_yeh_caseA_psi.csv"))
    times = np.array([float(name.removeprefix("psi_t").removesuffix("h")) for name in header[1:]])
    return PsiTable(z=data[:, 0], t=times, psi=data[:, 1:])


def load_srivastava_yeh_flux(path: str | Path | None = None) -> FluxTable:
    """Load ``srivastava_yeh_caseA_flux.csv``: t (h) and the flux at the water table (cm/h)."""
    _, data = _read_csv(Path(path) if path else reference_file("srivastava_yeh_caseA_flux.csv"))
    return FluxTable(t=data[:, 0], flux=data[:, 1])


def load_polubarinova_kochina_dam(path: str | Path | None = None) -> dict[str, FloatArray]:
    """Load ``polubarinova_kochina_dam.csv``: exact seepage through a rectangular dam.

    Returns
    -------
    dict
        Arrays keyed by the column names: ``L`` (dam length), ``H1`` (upstream level), ``H2``
        (tail-water level), ``seepage_face`` (length above the tail water), ``exit_elevation``
        (``H2 + seepage_face``), ``Q_over_K`` (discharge per unit width / K, equal to the
        Dupuit-Charny value :math:`(H_1^2 - H_2^2)/(2L)`). Rows 1-6 are the paper's Example 2
        geometry (L = 1.62 m, H1 = 3.22 m); the last row is a classic case (16, 24, 4).
    """
    header, data = _read_csv(Path(path) if path else reference_file("polubarinova_kochina_dam.csv"))
    return {name: data[:, i].copy() for i, name in enumerate(header)}
