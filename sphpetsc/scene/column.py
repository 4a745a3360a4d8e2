"""A vertical soil column whose boundaries act where the geometry is (issue 11).

``column(...)`` builds the 1D :class:`~sphpetsc.scene.scene.Scene` a HYDRUS-1D user describes:
a height, a spacing, a soil, a condition at the top and one at the bottom. The soil particles
sit at the centres of cells that tile [0, height] exactly; each end gets three reflected
images of the particles next to it (within the kernel support 2h = 2.6 dx), and the
condition acts through them at the face itself:

* :class:`~sphpetsc.scene.conditions.PrescribedHead`: the images hold 2 H_b − H of their
  soil particle (odd continuation);
* :class:`~sphpetsc.scene.conditions.Flux`: the images copy H and k (even continuation, no
  water crosses through the pairs) and q enters as the operator's own spread of q over the
  cells next to the face (``SeepageProblem._setup_flux_images``); ponding and drying limits
  act on the face cell;
* :class:`~sphpetsc.scene.conditions.FreeDrainage`: the images copy h and k (unit gradient);
* ``None``: impervious (copies of H and k).

docs/boundaries.md gives the equations; docs/boundaries-convergence.md the orders measured.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .conditions import Flux, FreeDrainage, PrescribedHead
from .geometry import Interval
from .scene import Scene

__all__ = ["column"]

_KINDS = (PrescribedHead, Flux, FreeDrainage, type(None))


def column(*, height: float, dx: float, material, top=None, bottom=None, initial=None,
           output_times=(1.0,), probes: dict | None = None, name: str = "column",
           h_factor: float = 1.3) -> Scene:
    """A 1D column 0 <= z <= ``height`` (z upwards) of one ``material``.

    Parameters
    ----------
    height, dx : m. The cells are height / round(height / dx) long (dx is rounded so that
        they tile the column; at least 10).
    material : :class:`~sphpetsc.scene.materials.Material` (dim = 1).
    top, bottom : PrescribedHead, Flux, FreeDrainage or None (impervious).
    initial : callable h(x) of the (N, 1) coordinates; default h = -z (equilibrium with a
        water table at z = 0).
    output_times, probes, name : as for :class:`~sphpetsc.scene.scene.Scene`.
    h_factor : smoothing length over the spacing (1.3: three images per end).

    Returns
    -------
    Scene with boundaries ``"top"`` and ``"bottom"`` (the images; a condition of None adds
    no condition) and ``domain = Interval(0, height)``.
    """
    for what, cond in (("top", top), ("bottom", bottom)):
        if not isinstance(cond, _KINDS):
            raise InputError(f"column: {what} = {cond!r}; valid: PrescribedHead, Flux, "
                             f"FreeDrainage or None (impervious)")
    if not (np.isfinite(height) and height > 0):
        raise InputError(f"column: height = {height!r} must be > 0 and finite")
    if not (np.isfinite(dx) and 0 < dx <= height / 10):
        raise InputError(f"column: dx = {dx!r} is invalid; valid: 0 < dx <= height / 10 = "
                         f"{height / 10:g} m")
    n = max(int(round(height / dx)), 10)
    dx = height / n
    cells = (np.arange(n) + 0.5) * dx
    n_img = int(np.ceil(2.0 * h_factor - 0.5))  # images within the support 2h of the face
    below = -cells[:n_img][::-1]  # reflections of cells 0 .. n_img-1 across z = 0
    above = height + cells[:n_img]  # reflections of cells n-1, n-2, ... across z = height
    z = np.concatenate([below, cells, above])
    mirror = np.concatenate([n_img + np.arange(n_img)[::-1], np.full(n, -1),
                             n_img + n - 1 - np.arange(n_img)])
    is_bottom = z < 0.0
    is_top = z > height
    sc = Scene(points=z[:, None], volumes=dx, h=h_factor * dx, name=name, mirror=mirror,
               boundaries={"bottom": is_bottom, "top": is_top},
               initial=initial if initial is not None else (lambda x: -x[:, -1]),
               output_times=np.asarray(output_times, float), probes=probes or {},
               domain=Interval(0.0, height))
    sc.set_material(0, material)
    for where, cond in (("bottom", bottom), ("top", top)):
        if cond is not None:
            sc.add_condition(where, cond)
    return sc
