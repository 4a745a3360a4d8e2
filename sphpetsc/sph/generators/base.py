"""Generator registry, smoothing-length rules and set assembly shared by the generators."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import shapely.vectorized

from ...errors import InputError
from ...scene.geometry import Domain
from .particleset import H_FACTOR, ParticleSet

logger = logging.getLogger(__name__)

# ============================================================================================
# registry
# ============================================================================================
GENERATORS: dict[str, Callable[..., ParticleSet]] = {}


class UnknownGeneratorError(InputError, KeyError):
    """A generator name that is not registered; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def register_generator(name: str) -> Callable[[Callable[..., ParticleSet]], Callable[..., ParticleSet]]:
    """Decorator adding a generator ``f(domain, **params) -> ParticleSet`` under ``name``."""

    def deco(func: Callable[..., ParticleSet]) -> Callable[..., ParticleSet]:
        if name in GENERATORS:
            raise ValueError(f"generator {name!r} registered twice")
        GENERATORS[name] = func
        return func

    return deco


def generate(name: str, domain: Domain, **params: Any) -> ParticleSet:
    """Fill ``domain`` with the generator registered as ``name`` (see :data:`GENERATORS`)."""
    try:
        func = GENERATORS[name]
    except KeyError:
        raise UnknownGeneratorError(
            f"unknown particle generator {name!r}; valid generators: {', '.join(sorted(GENERATORS))}"
        ) from None
    return func(domain, **params)


# ============================================================================================
# smoothing lengths and tags
# ============================================================================================
#: Smoothing-length rules, see :func:`smoothing_lengths`.
H_RULES = ("global", "region", "neighbours")


def smoothing_lengths(
    volumes: np.ndarray,
    *,
    rule: str = "global",
    region_ids: np.ndarray | None = None,
    neighbour_pairs: np.ndarray | None = None,
    factor: float = H_FACTOR,
) -> np.ndarray:
    """Smoothing lengths from particle volumes, :math:`h = 1.3 \\sqrt{V_{max}}` (Section 3.4).

    Parameters
    ----------
    volumes : (N,) array
    rule : {"global", "region", "neighbours"}
        ``"global"``: :math:`h = 1.3\\sqrt{\\max_j V_j}` for every particle (Fig. 7).
        ``"region"``: the maximum is taken per sub-region (the paper's multi-resolution rule,
        Fig. 8 and Example 5).
        ``"neighbours"``: :math:`h_i = 1.3\\sqrt{\\max(V_i, \\max_{j \\in \\mathcal{N}_i} V_j)}`
        over the Voronoi neighbours of i, a per-particle alternative for strongly graded sets
        that avoids the jump of the region rule at sub-region borders.
    region_ids : (N,) int array
        Required for ``"region"``.
    neighbour_pairs : (P, 2) int array
        Voronoi neighbour pairs (both directions implied); required for ``"neighbours"``.
    factor : float
        1.3 in the paper.
    """
    volumes = np.asarray(volumes, dtype=float)
    if rule == "global":
        return np.full(len(volumes), factor * np.sqrt(volumes.max()))
    if rule == "region":
        if region_ids is None:
            raise InputError("smoothing-length rule 'region' needs region_ids")
        ids = np.asarray(region_ids)
        vmax = np.zeros(ids.max() + 2)
        np.maximum.at(vmax, ids + 1, volumes)
        return factor * np.sqrt(vmax[ids + 1])
    if rule == "neighbours":
        if neighbour_pairs is None:
            raise InputError("smoothing-length rule 'neighbours' needs neighbour_pairs")
        vmax = volumes.copy()
        p = np.asarray(neighbour_pairs)
        np.maximum.at(vmax, p[:, 0], volumes[p[:, 1]])
        np.maximum.at(vmax, p[:, 1], volumes[p[:, 0]])
        return factor * np.sqrt(vmax)
    raise InputError(f"unknown smoothing-length rule {rule!r}; valid rules: {', '.join(H_RULES)}")


def _make_set(domain: Domain, points: np.ndarray, volumes: np.ndarray, h: np.ndarray,
              generator: str, params: dict, *, tag_width: float, **extra: Any) -> ParticleSet:
    """Assemble a :class:`ParticleSet`: region ids and boundary tags from the domain."""
    region_ids = domain.region_ids(points)
    unassigned = int(np.count_nonzero(region_ids < 0))
    if unassigned:
        logger.warning("%s: %d particles lie in no region (region id -1)", generator, unassigned)
    tags = domain.boundary_tags(points, tag_width * np.sqrt(volumes))
    return ParticleSet(
        points=points, volumes=volumes, h=h, region_ids=region_ids, boundary_tags=tags,
        region_names=domain.region_names, boundary_names=domain.boundary_names,
        generator=generator, params=params, **extra,
    )


def _positive_int(value: Any, what: str) -> int:
    if int(value) != value or int(value) <= 0:
        raise InputError(f"{what} must be a positive integer, got {value!r}")
    return int(value)


def _sample_uniform(region_shape, n: int, rng: np.random.Generator,
                    accept: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """``n`` uniform random points in a shapely polygon by rejection from its bounding box."""
    xmin, ymin, xmax, ymax = region_shape.bounds
    out: list[np.ndarray] = []
    have = 0
    frac = max(region_shape.area / ((xmax - xmin) * (ymax - ymin)), 1e-3)
    while have < n:
        m = int(1.2 * (n - have) / frac) + 16
        p = rng.uniform((xmin, ymin), (xmax, ymax), size=(m, 2))
        keep = shapely.vectorized.contains(region_shape, p[:, 0], p[:, 1])
        if accept is not None:
            keep &= accept(p)
        out.append(p[keep])
        have += int(keep.sum())
    return np.concatenate(out)[:n]
