r"""A box of lattice particles in 2D or 3D with images across its faces.

:func:`box` tiles :math:`\prod_a [o_a, o_a + L_a]` with cell-centre particles (spacing
:math:`L_a / \mathrm{round}(L_a/\Delta x)` per axis, so the cells tile the box for any
spacing) and adds ``layers`` rows of images beyond each face listed in ``faces``:

* ``"reflected"``: the images join the boundary ``<face>_layers``; with a
  :class:`~sphpetsc.scene.conditions.PrescribedHead` there, each holds
  :math:`2 H_b - H_k` of the soil particle k it reflects, so that the head acts at the face
  itself (docs/boundaries.md; :meth:`sphpetsc.problem.SeepageProblem._setup_reflected`);
* ``"mirror"``: an impervious face (eq. 74), each image copies the head of the particle it
  reflects.

An image beyond two or three faces (an edge or a corner) reflects through all of them (its soil
particle is the point reflection through the edge or corner, the face point half-way between
them lies on it) and takes the role of the first ``"reflected"`` face of ``faces`` among them,
else it is a mirror. Faces not listed get no images: the kernel is cut there (no flux through
the face by eq. 72). Face names: ``left``/``right`` (x), ``front``/``back`` (y, 3D),
``bottom``/``top`` (z, the last axis). The first row of real particles at each face is the
boundary of the face's name.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import InputError
from .scene import Scene

__all__ = ["box", "FACES"]

#: face names per axis, for 2D and 3D boxes
FACES = {2: (("left", "right"), ("bottom", "top")),
         3: (("left", "right"), ("front", "back"), ("bottom", "top"))}


def box(lengths, spacing: float, *, faces: dict | None = None, layers: int = 3,
        origin=None, h_factor: float = 1.3, points=None, volumes=None, **scene_kw) -> Scene:
    """A lattice box scene with reflected or mirror images across the chosen faces.

    Parameters
    ----------
    lengths
        Box edge lengths (2 or 3 values; the last axis is z).
    spacing
        Target particle spacing; per axis the box length over the nearest whole number of
        cells.
    faces
        Face name -> ``"reflected"`` or ``"mirror"`` (see the module docstring); the order
        decides the role of edge and corner images.
    layers
        Rows of images beyond each listed face (3 cover the support 2h of h = 1.3 dx).
    origin
        The box's lower corner (zeros by default).
    h_factor
        Smoothing length over the largest per-axis spacing (with ``points``: over
        ``spacing``).
    points, volumes
        Particles of the box's interior instead of the lattice (e.g.
        :func:`~sphpetsc.sph.generators.voronoi3d.lloyd_box`, whose volumes tile the box):
        every particle within ``layers`` x ``spacing`` of a listed face is reflected across it
        (through an edge or corner: across each of its faces) with its volume; the boundary of
        a face's name is the particles within 0.75 ``spacing`` of it.
    **scene_kw
        Passed to :class:`~sphpetsc.scene.scene.Scene` (``name``, ``initial``,
        ``output_times``, ``probes``, ``gravity``, ...).
    """
    lengths = np.asarray(lengths, float)
    d = len(lengths)
    if d not in FACES:
        raise InputError(f"box: {d} lengths; a box is 2D or 3D")
    if not (np.all(np.isfinite(lengths)) and np.all(lengths > 0)):
        raise InputError(f"box: lengths must be finite and > 0, got {lengths.tolist()}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError(f"box: spacing must be finite and > 0, got {spacing!r}")
    faces = dict(faces or {})
    names = [f for pair in FACES[d] for f in pair]
    for f, role in faces.items():
        if f not in names:
            raise InputError(f"box: unknown face {f!r}; faces: {', '.join(names)}")
        if role not in ("reflected", "mirror"):
            raise InputError(f"box: face {f!r} role {role!r}; valid: 'reflected', 'mirror'")
    o = np.zeros(d) if origin is None else np.asarray(origin, float)
    if points is not None:
        return _point_box(lengths, spacing, faces, layers, o, h_factor, points, volumes,
                          scene_kw)
    n = np.maximum(np.round(lengths / spacing).astype(int), 1)
    if np.any(n < layers):
        raise InputError(f"box: {n.tolist()} cells per axis; every axis needs at least "
                         f"layers = {layers} for its images to reflect real particles")
    dxs = lengths / n
    ranges = []
    for a in range(d):
        lo = -layers if FACES[d][a][0] in faces else 0
        hi = n[a] + (layers if FACES[d][a][1] in faces else 0)
        ranges.append(np.arange(lo, hi))
    idx = np.array(list(itertools.product(*ranges)), dtype=np.int64).reshape(-1, d)
    # reflect each coordinate index that lies beyond a face: i -> -1 - i, or 2n - 1 - i
    below, above = idx < 0, idx >= n
    src = np.where(below, -1 - idx, np.where(above, 2 * n - 1 - idx, idx))
    outside = (below | above).any(axis=1)
    real = ~outside
    # the point list: real particles first, images after (in index order)
    order = np.concatenate([np.flatnonzero(real), np.flatnonzero(outside)])
    idx, src, below, above = idx[order], src[order], below[order], above[order]
    n_real = int(real.sum())
    strides = np.array([int(np.prod(n[a + 1:])) for a in range(d)], np.int64)
    link_flat = src @ strides  # flat index of the reflected real particle among the reals
    real_flat = idx[:n_real] @ strides
    pos = np.empty(int(np.prod(n)), np.int64)
    pos[real_flat] = np.arange(n_real)
    mirror = np.full(len(idx), -1, np.int64)
    mirror[n_real:] = pos[link_flat[n_real:]]
    points = o + (idx + 0.5) * dxs
    boundaries = {}
    for a in range(d):
        for side, face in enumerate(FACES[d][a]):
            row = idx[:, a] == (0 if side == 0 else n[a] - 1)
            mask = np.zeros(len(idx), bool)
            mask[:n_real] = row[:n_real]
            boundaries[face] = mask
    beyond = {FACES[d][a][s]: (below if s == 0 else above)[:, a]
              for a in range(d) for s in (0, 1)}
    taken = np.zeros(len(idx), bool)
    for face, role in faces.items():
        if role != "reflected":
            continue
        mine = beyond[face] & ~taken
        taken |= mine
        boundaries[f"{face}_layers"] = mine
    return Scene(points=points, volumes=float(np.prod(dxs)), h=h_factor * float(dxs.max()),
                 boundaries=boundaries, mirror=mirror, **scene_kw)


def _point_box(lengths, spacing, faces, layers, o, h_factor, points, volumes, scene_kw):
    """:func:`box` for given interior particles: images by reflecting those near each face."""
    x = np.asarray(points, float)
    d = len(lengths)
    if x.ndim != 2 or x.shape[1] != d:
        raise InputError(f"box: points must be (N, {d})")
    if volumes is None:
        raise InputError("box: points need their volumes")
    v = np.broadcast_to(np.asarray(volumes, float), (len(x),)).copy()
    hi = o + lengths
    if np.any(x < o) or np.any(x > hi):
        raise InputError("box: every particle must lie inside the box")
    reach = layers * spacing
    pts, vols, link = [x], [v], [np.full(len(x), -1, np.int64)]
    role_of = []  # per image: the face whose layers it joins, or None (mirror)
    order = list(faces)
    for sig in itertools.product((-1, 0, 1), repeat=d):
        if not any(sig):
            continue
        involved = []
        for a, sg in enumerate(sig):
            if sg:
                face = FACES[d][a][0 if sg < 0 else 1]
                if face not in faces:
                    break
                involved.append((a, sg, face))
        else:
            sel = np.ones(len(x), bool)
            for a, sg, _ in involved:
                sel &= (x[:, a] - o[a] < reach) if sg < 0 else (hi[a] - x[:, a] < reach)
            idx = np.flatnonzero(sel)
            if not idx.size:
                continue
            y = x[idx].copy()
            for a, sg, _ in involved:
                y[:, a] = 2.0 * (o[a] if sg < 0 else hi[a]) - y[:, a]
            refl = [f for _, _, f in involved if faces[f] == "reflected"]
            role = min(refl, key=order.index) if refl else None
            pts.append(y)
            vols.append(v[idx])
            link.append(idx.astype(np.int64))
            role_of += [role] * len(idx)
    allx = np.concatenate(pts)
    mirror = np.concatenate(link)
    n_real = len(x)
    boundaries = {}
    for a in range(d):
        for side, face in enumerate(FACES[d][a]):
            dist = x[:, a] - o[a] if side == 0 else hi[a] - x[:, a]
            mask = np.zeros(len(allx), bool)
            mask[:n_real] = dist < 0.75 * spacing
            boundaries[face] = mask
    role_arr = np.array(role_of, dtype=object)
    for face, role in faces.items():
        if role != "reflected":
            continue
        mask = np.zeros(len(allx), bool)
        mask[n_real:] = role_arr == face
        boundaries[f"{face}_layers"] = mask
    return Scene(points=allx, volumes=np.concatenate(vols), h=h_factor * float(spacing),
                 boundaries=boundaries, mirror=mirror, **scene_kw)
