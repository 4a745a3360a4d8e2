r"""Scenes one dimension up: a 1D or 2D scene extruded along a new horizontal axis.

A 2D scene in the (x, z) plane becomes a 3D slab in (x, y, z), a 1D column in z a 2D strip in
(x, z) (extrude it twice for a 3D column). Every particle is copied to ``n`` rows at
:math:`y_k = (k + \tfrac12)\,\Delta y`, :math:`k = 0 \dots n-1`, with volume
:math:`V\,\Delta y` and the same smoothing length, region, boundary masks and conditions; the
new faces :math:`y = 0` and :math:`y = n\,\Delta y` are impervious, through ``layers`` rows of
mirror particles on each side (eq. 74): the mirror at :math:`y = -(l - \tfrac12)\Delta y`
copies the head of the particle at :math:`y = (l - \tfrac12)\Delta y` with the same (x, z), a
reflection that is exact for the slab (its heads do not depend on y). Copies of the source
scene's mirrors and reflected heads keep their role and link to the same row (a point
reflection through the edge where the two faces meet), and copies of prescribed-head particles
are prescribed-head particles, so the boundary layers of the source continue into the corners
and the water they exchange is booked as before (a balance of 1e-13 on the extruded Muskat
dam). Conditions that act through flux images (``Flux``/``SeepageFace`` on mirror copies) are
refused: the face source of those images needs each image's depth to its own face, which the
corner copies do not have.

A field that does not depend on y stays so: the extruded run is the source problem solved
with the operators of one dimension more (same particles in every row), which is what the
3D-against-2D checks of ``tests/test_3d.py`` compare.

Boundary fluxes use the particle face area :math:`V^{(d-1)/d}` (:class:`~sphpetsc.problem.
SeepageProblem`); it is the area a lattice particle presents to the face only for cubic cells,
so :func:`extrude` refuses a ``spacing`` other than the source's particle spacing when the scene
has a flux-type condition.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from ..errors import InputError
from .conditions import _n_args
from .materials import Material
from .scene import Scene

__all__ = ["extrude"]

#: conditions whose data enter through the particle face area V^((d-1)/d)
_AREA_CONDITIONS = ("flux", "spring", "free_drainage")


def _drop(axis: int):
    return lambda x: np.delete(np.asarray(x, float), axis, axis=1)


def _material(m: Material, axis: int, k_new: float | None) -> Material:
    """The material with its k_sat tensor grown by one axis (k_new on the new diagonal, the
    first horizontal permeability by default; no coupling to the new axis)."""
    d = m.dim
    k = np.asarray(m.k_sat, float)
    knew = float(k[0, 0] if k_new is None else k_new)
    K = np.zeros((d + 1, d + 1))
    keep = [i for i in range(d + 1) if i != axis]
    K[np.ix_(keep, keep)] = k
    K[axis, axis] = knew
    return Material(soil=m.soil, k_sat=K, porosity=m.porosity, storage=m.storage,
                    k_unit=m.k_unit, dim=d + 1, name=m.name)


def _condition(cond, drop):
    """A copy of a condition whose (t, points) callables see the source's coordinates."""
    if not dataclasses.is_dataclass(cond):
        return cond
    new = copy.copy(cond)
    for f in dataclasses.fields(cond):
        v = getattr(cond, f.name)
        if callable(v) and _n_args(v) >= 2:
            object.__setattr__(new, f.name, (lambda fn: lambda t, x: fn(t, drop(x)))(v))
    return new


def _materialise(scene) -> Scene:
    """A :class:`~sphpetsc.scene.generated.DomainScene` as a plain :class:`Scene` (all of its
    particles, generated on this process)."""
    from mpi4py import MPI

    lp = scene.local_particles(MPI.COMM_SELF)
    order = np.argsort(lp.gid)
    if not np.array_equal(lp.gid[order], np.arange(len(order))):
        raise InputError("extrude: the generated particle ids are not 0 ... N-1")
    mirror = None
    if lp.mirror is not None:
        mirror = lp.mirror[order]
        if (mirror == -2).any():
            raise InputError("extrude: the scene has 'mirror' layers linked to their nearest "
                             "soil particle, which is resolved only after partitioning; use "
                             "'reflected' layers or a plain Scene")
    cut = scene.interface_cut  # a property: the pair cut of the domain interfaces, or None
    return Scene(points=lp.x[order], volumes=lp.volume[order], h=lp.h[order],
                 region=lp.region[order],
                 region_names=dict(enumerate(scene.domain.region_names)),
                 boundaries={k: v[order] for k, v in lp.masks.items()},
                 materials=dict(scene.materials), conditions=list(scene.conditions),
                 initial=scene.initial, output_times=scene.output_times,
                 probes=dict(scene.probes), gravity=scene.gravity, mirror=mirror,
                 interfaces=cut, name=scene.name, domain=scene.domain,
                 precedence=scene.precedence)


def extrude(scene: Scene, *, spacing: float, n: int, layers: int = 3, k_new: float | None = None,
            name: str | None = None) -> Scene:
    """Extrude ``scene`` (1D or 2D) by ``n`` rows of ``spacing`` along a new horizontal axis.

    Parameters
    ----------
    scene
        A 1D (z) or 2D (x, z) :class:`Scene`, or a 2D
        :class:`~sphpetsc.scene.generated.DomainScene` (generated whole on this process),
        with its materials and conditions set.
    spacing
        Row spacing :math:`\\Delta y`; the extruded width is ``n * spacing``.
    n
        Number of rows (at least ``layers``: every mirror row reflects a real one).
    layers
        Mirror rows on each new face (3 covers the support 2h = 2.6 dx of h = 1.3 dx).
    k_new
        Saturated permeability along the new axis (default: the source's first diagonal
        entry, k_xx of a 2D scene, the column's k of a 1D one).
    name
        Name of the new scene (default ``<name>_<d+1>d``).

    Returns
    -------
    Scene
        Dimension ``d + 1``: coordinates (x, z) for a 1D source, (x, y, z) for a 2D one. The
        first real rows at the new faces are the boundaries ``"left"``/``"right"`` (x = 0 and
        x = n·spacing, from 1D) or ``"front"``/``"back"`` (y = 0 and y = n·spacing, from 2D),
        impervious unless the caller adds conditions to them.
    """
    if not isinstance(scene, Scene):  # a DomainScene: generated here, whole
        scene = _materialise(scene)
    d = scene.dim
    if d not in (1, 2):
        raise InputError(f"extrude: the scene is {d}D; only 1D and 2D scenes are extruded")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError(f"extrude: spacing must be finite and > 0, got {spacing!r}")
    if int(n) != n or n < max(int(layers), 1):
        raise InputError(f"extrude: n = {n!r} rows; it must be an integer >= layers = {layers}")
    n, layers = int(n), int(layers)
    kinds = {getattr(c, "kind", "") for _, c in scene.conditions}
    real = scene.mirror < 0 if scene.mirror is not None else np.ones(len(scene.points), bool)
    dx = float(np.median(scene.volumes[real])) ** (1.0 / d)  # a 1D volume is the spacing
    if kinds & set(_AREA_CONDITIONS) and abs(spacing - dx) > 1e-9 * dx:
        raise InputError(
            f"extrude: the scene has {', '.join(sorted(kinds & set(_AREA_CONDITIONS)))} "
            f"conditions, whose face area V^((d-1)/d) is the particle's only for cubic cells: "
            f"spacing must be the particle spacing {dx:g}, got {spacing:g}")
    for bname, cond in scene.conditions:
        kind = getattr(cond, "kind", "")
        mask = scene.boundaries.get(bname)
        if (kind != "prescribed_head" and mask is not None and scene.mirror is not None
                and (mask & (scene.mirror >= 0)).any()):
            # the face source of flux images (SeepageProblem._setup_flux_images) takes an
            # image's depth as half its distance to its soil particle; a corner copy links
            # across two faces, so its depth and normal would be those of the diagonal
            raise InputError(
                f"extrude: the {kind} condition on {bname!r} acts through mirror images; "
                f"their copies at the new faces would need the face geometry (depth and normal "
                f"per face), which a Scene does not carry. Extrude the scene with the condition "
                f"on its boundary particles (for example example1_column(boundary='particles'))")
    axis = d - 1  # the new axis comes before z
    N = len(scene.points)
    mirror = scene.mirror if scene.mirror is not None else np.full(N, -1, np.int64)
    ys = (np.arange(n) + 0.5) * spacing
    # ---- real rows: copy (i, k) has index k N + i ----------------------------------------------
    src = np.tile(np.arange(N), n)
    row = np.repeat(np.arange(n), N)
    y = ys[row]
    mir = np.where(mirror[src] >= 0, mirror[src] + row * N, -1)
    ghost_src, ghost_y, ghost_row = [], [], []
    for side in (0, 1):
        for lay in range(1, layers + 1):
            k = lay - 1 if side == 0 else n - lay
            ghost_src.append(np.arange(N))
            ghost_row.append(np.full(N, k))
            gy = -(lay - 0.5) * spacing if side == 0 else (n + lay - 0.5) * spacing
            ghost_y.append(np.full(N, gy))
    gs, gr, gy = (np.concatenate(a) for a in (ghost_src, ghost_row, ghost_y))
    # a ghost of a mirror keeps that mirror's link (in its row: a point reflection through the
    # edge of the two faces) and its masks; a ghost of a prescribed-head particle is one; a ghost
    # of any other particle mirrors it and joins no mask (an even copy: the face is impervious)
    of_mirror = mirror[gs] >= 0
    # a ghost of a prescribed-head particle is one too (same head at the same x, z): the water
    # it gives the soil is then booked as boundary inflow, as its source's is
    prescribed = np.zeros(N, bool)
    for bname, cond in scene.conditions:
        if getattr(cond, "kind", "") == "prescribed_head" and bname in scene.boundaries:
            prescribed |= scene.boundaries[bname] & (mirror < 0)
    joins = of_mirror | prescribed[gs]
    gmir = np.where(of_mirror, mirror[gs] + gr * N, np.where(prescribed[gs], -1, gs + gr * N))
    allsrc = np.concatenate([src, gs])
    ally = np.concatenate([y, gy])
    pts = np.insert(scene.points[allsrc], axis, ally, axis=1)
    boundaries = {}
    for bname, mask in scene.boundaries.items():
        boundaries[bname] = np.concatenate([mask[src], mask[gs] & joins])
    real_soil = np.concatenate([mirror[src] < 0, np.zeros(len(gs), bool)])
    faces = ("left", "right") if d == 1 else ("front", "back")  # the new axis is x, or y
    for bname, k in ((faces[0], 0), (faces[1], n - 1)):
        if bname in boundaries:
            raise InputError(f"extrude: the scene already has a boundary named {bname!r}")
        boundaries[bname] = real_soil & np.concatenate([row == k, np.zeros(len(gs), bool)])
    drop = _drop(axis)
    width = n * spacing
    new = Scene(
        points=pts, volumes=scene.volumes[allsrc] * spacing, h=scene.h[allsrc],
        region=scene.region[allsrc], region_names=dict(scene.region_names),
        boundaries=boundaries,
        materials={r: _material(m, axis, k_new) for r, m in scene.materials.items()},
        conditions=[(b, _condition(c, drop)) for b, c in scene.conditions],
        initial=(None if scene.initial is None else
                 (lambda f: lambda x: f(drop(x)))(scene.initial)),
        output_times=None if scene.output_times is None else np.array(scene.output_times),
        probes={k: np.insert(np.atleast_1d(np.asarray(v, float)), axis, 0.5 * width)
                for k, v in scene.probes.items()},
        gravity=scene.gravity, mirror=np.concatenate([mir, gmir]).astype(np.int64),
        interfaces=(None if scene.interfaces is None else
                    (lambda cut: lambda xi, xj: cut(drop(xi), drop(xj)))(scene.interfaces)),
        name=name or f"{scene.name}_{d + 1}d", domain=None, precedence=scene.precedence)
    return new
