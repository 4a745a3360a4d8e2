"""Initial conditions (Section 4c): hydrostatic states and a trial phreatic line."""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["equilibrium", "hydrostatic_below", "constant"]


def equilibrium(water_table: float = 0.0) -> Callable:
    """h = z_wt − z: hydrostatic equilibrium with a horizontal water table (h = −z for 0)."""
    return lambda x: water_table - x[:, -1]


def hydrostatic_below(line: Callable[[np.ndarray], np.ndarray]) -> Callable:
    """h = z_line(x) − z: hydrostatic below (and suction above) a trial phreatic line."""
    return lambda x: line(x[:, 0]) - x[:, -1]


def constant(h0: float) -> Callable:
    """A uniform pressure head."""
    return lambda x: np.full(len(x), float(h0))

