"""Constitutive state of the particles and the retention term (eqs. 29-32, 75)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["State", "Retention"]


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
        self.parts = [(materials[r].soil, materials[r].porosity, _as_slice(idx))
                      for r, idx in region_index.items() if materials[r].soil is not None]
        self._counts = [len(idx) for r, idx in region_index.items()
                        if materials[r].soil is not None]
        self.evaluations = 0

    def apply(self, st: State, *, derivatives: bool, second: bool = False):
        """Fill the state; ``derivatives``: dk_r/dh (Newton); ``second``: dC/dh too (only the
        Newton Jacobian of the h form uses it; the mixed form's storage term is exact)."""
        self.evaluations += 1
        for (soil, n, idx), count in zip(self.parts, self._counts):
            if not count:
                continue
            s = soil.state(st.h[idx], derivatives=derivatives)
            if count == len(st.h):  # one soil everywhere: take its arrays
                st.kr, st.Sr = s.relative_permeability, s.saturation
            else:
                st.kr[idx] = s.relative_permeability
                st.Sr[idx] = s.saturation
            w = np.multiply(s.dsaturation_dh, n, out=s.dsaturation_dh)
            st.C[idx] += w
            w = np.multiply(s.saturation, n, out=w)
            w -= n
            st.water[idx] += w  # relative to the saturated content
            if derivatives:
                st.dkr[idx] = s.drelative_permeability_dh
            if second:
                st.dC[idx] = n * soil.d2saturation_dh2(st.h[idx])

    def apply_derivatives(self, st: State, *, second: bool = False):
        """Add dk_r/dh (and, with ``second``, dC/dh) to a state :meth:`apply` has filled at the
        same h: the Newton Jacobian after the residual (its values are not recomputed)."""
        for (soil, n, idx), count in zip(self.parts, self._counts):
            if not count:
                continue
            dkr, d2 = soil.newton_terms(st.h[idx], second=second)
            st.dkr[idx] = dkr
            if second:
                st.dC[idx] = n * d2


def _as_slice(idx: np.ndarray):
    """A region's particle indices as a slice when they are contiguous (one region: all of
    them), so that gathering and scattering its fields copies no index array."""
    if len(idx) and idx[-1] - idx[0] == len(idx) - 1:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx

