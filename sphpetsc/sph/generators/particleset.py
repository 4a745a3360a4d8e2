"""The particle set every generator returns (points, volumes, h, regions, tags)."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...scene.geometry import Domain, GeometryError

logger = logging.getLogger(__name__)



#: Paper's smoothing-length factor, :math:`h = 1.3 \sqrt{V}` (Section 3.4) and :math:`h = 1.3 dx`.
H_FACTOR = 1.3


# ============================================================================================
# the particle set
# ============================================================================================
@dataclass(frozen=True)
class GhostParticles:
    """Boundary particles outside the domain, each linked to its nearest real particle.

    Attributes
    ----------
    points : (G, 2) array
    volumes, h : (G,) arrays
        ``volumes`` is the layer spacing squared; ``h`` is the linked particle's h.
    layer : (G,) int array
        1 for the layer nearest the boundary (offset 0.5·dx), 2, 3, ...
    link : (G,) int array
        Index of the nearest real particle (the particle *k* of eq. (74)).
    tag : (G,) int array
        Index into ``ParticleSet.boundary_names`` of the segment the layer belongs to.
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray
    layer: np.ndarray
    link: np.ndarray
    tag: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class ParticleSet:
    """A generated set of SPH particles.

    Attributes
    ----------
    points : (N, 2) array
        Particle coordinates.
    volumes : (N,) array
        Particle volumes (areas in 2D): lattice cell areas or clipped Voronoi cell areas.
    h : (N,) array
        Smoothing lengths (pairs use :math:`h_{ij} = (h_i + h_j)/2`).
    region_ids : (N,) int array
        Index into ``region_names`` (-1: in no region).
    boundary_tags : (N,) int64 array
        Bit k set ↔ the particle lies on boundary segment ``boundary_names[k]``.
    region_names, boundary_names : tuple of str
    generator : str
        Registry name of the generator that made the set.
    params : dict
        The generator's parameters and diagnostics (JSON-serialisable).
    convergence : (K,) array
        Lloyd convergence error eq. (61), one entry per Voronoi diagram (empty otherwise).
    cell_vertices : (M, 2) array or None
        Voronoi cell outlines for plotting: vertices of cell i are
        ``cell_vertices[cell_offsets[i]:cell_offsets[i + 1]]`` (largest part of a cut cell).
    cell_offsets : (N + 1,) int array or None
    ghosts : GhostParticles or None
        Boundary-particle layers (:func:`add_boundary_layers`).
    """

    points: np.ndarray
    volumes: np.ndarray
    h: np.ndarray
    region_ids: np.ndarray
    boundary_tags: np.ndarray
    region_names: tuple[str, ...]
    boundary_names: tuple[str, ...]
    generator: str
    params: dict[str, Any] = field(default_factory=dict)
    convergence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cell_vertices: np.ndarray | None = None
    cell_offsets: np.ndarray | None = None
    ghosts: GhostParticles | None = None

    def __len__(self) -> int:
        return len(self.points)

    def __post_init__(self) -> None:
        n = len(self.points)
        for name in ("volumes", "h", "region_ids", "boundary_tags"):
            if len(getattr(self, name)) != n:
                raise InputError(f"ParticleSet.{name} has {len(getattr(self, name))} entries, "
                                 f"points has {n}")

    # ----- selection --------------------------------------------------------------------
    def tagged(self, name: str) -> np.ndarray:
        """Indices of the particles on boundary segment ``name``."""
        if name not in self.boundary_names:
            raise GeometryError(f"unknown boundary segment {name!r}; segments: "
                                f"{', '.join(self.boundary_names) or '(none)'}")
        bit = np.int64(1) << self.boundary_names.index(name)
        return np.flatnonzero(self.boundary_tags & bit)

    # ----- HDF5 -------------------------------------------------------------------------
    def save_hdf5(self, path: str | Path) -> None:
        """Write the set to an HDF5 file (datasets + JSON attributes); see :meth:`load_hdf5`."""
        import h5py

        with h5py.File(path, "w") as f:
            for name in ("points", "volumes", "h", "region_ids", "boundary_tags", "convergence"):
                f.create_dataset(name, data=getattr(self, name))
            if self.cell_vertices is not None:
                f.create_dataset("cell_vertices", data=self.cell_vertices)
                f.create_dataset("cell_offsets", data=self.cell_offsets)
            f.attrs["region_names"] = json.dumps(list(self.region_names))
            f.attrs["boundary_names"] = json.dumps(list(self.boundary_names))
            f.attrs["generator"] = self.generator
            f.attrs["params"] = json.dumps(self.params)
            f.attrs["format"] = "sphpetsc.ParticleSet/1"
            if self.ghosts is not None:
                g = f.create_group("ghosts")
                for name, value in asdict(self.ghosts).items():
                    g.create_dataset(name, data=value)

    @classmethod
    def load_hdf5(cls, path: str | Path) -> "ParticleSet":
        """Read a set written by :meth:`save_hdf5`."""
        import h5py

        with h5py.File(path, "r") as f:
            data = {name: f[name][...] for name in
                    ("points", "volumes", "h", "region_ids", "boundary_tags", "convergence")}
            if "cell_vertices" in f:
                data["cell_vertices"] = f["cell_vertices"][...]
                data["cell_offsets"] = f["cell_offsets"][...]
            ghosts = None
            if "ghosts" in f:
                ghosts = GhostParticles(**{k: f["ghosts"][k][...] for k in f["ghosts"]})
            return cls(
                **data,
                region_names=tuple(json.loads(f.attrs["region_names"])),
                boundary_names=tuple(json.loads(f.attrs["boundary_names"])),
                generator=str(f.attrs["generator"]),
                params=json.loads(f.attrs["params"]),
                ghosts=ghosts,
            )

    # ----- ParaView ---------------------------------------------------------------------
    def to_meshio(self, *, with_ghosts: bool = True):
        """A meshio point cloud (``vertex`` cells) with volume, h, region, tags and kind.

        Ghost particles (kind 1) follow the real ones (kind 0); ``link`` is -1 for real
        particles and the linked real particle for ghosts.
        """
        import meshio

        g = self.ghosts if with_ghosts and self.ghosts is not None else None
        ng = 0 if g is None else len(g)
        pts = self.points if g is None else np.concatenate([self.points, g.points])
        xyz = np.column_stack([pts, np.zeros(len(pts))])
        cat = (lambda a, b: a) if g is None else np.concatenate

        def both(real, ghost):
            return real if g is None else cat([real, ghost])

        point_data = {
            "volume": both(self.volumes, None if g is None else g.volumes),
            "h": both(self.h, None if g is None else g.h),
            "region_id": both(self.region_ids, None if g is None else np.full(ng, -1, np.int32)),
            "boundary_tags": both(self.boundary_tags,
                                  None if g is None else (np.int64(1) << g.tag.astype(np.int64))),
            "kind": np.concatenate([np.zeros(len(self), np.int32), np.ones(ng, np.int32)]),
            "layer": both(np.zeros(len(self), np.int32),
                          None if g is None else g.layer.astype(np.int32)),
            "link": both(np.full(len(self), -1, np.int64),
                         None if g is None else g.link.astype(np.int64)),
        }
        cells = [("vertex", np.arange(len(pts))[:, None])]
        return meshio.Mesh(xyz, cells, point_data=point_data)

    def write(self, path: str | Path) -> None:
        """Write the point cloud for ParaView; the format follows the suffix (.vtu, .xdmf)."""
        self.to_meshio().write(str(path))

    # ----- pictures ---------------------------------------------------------------------
    def plot(self, ax=None, *, color_by: str = "region", show_cells: bool = True,
             show_points: bool = True, show_ghosts: bool = True, domain: Domain | None = None):
        """Draw particles (and Voronoi cells if stored) with matplotlib; returns the axes.

        Parameters
        ----------
        color_by : {"region", "volume"}
        domain : Domain, optional
            Its outline is drawn when given.
        """
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection

        if color_by not in ("region", "volume"):
            raise InputError(f"color_by must be 'region' or 'volume', got {color_by!r}")
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 5))
        values = self.region_ids.astype(float) if color_by == "region" else self.volumes
        cmap = "tab10" if color_by == "region" else "viridis"
        if show_cells and self.cell_vertices is not None:
            polys = np.split(self.cell_vertices, self.cell_offsets[1:-1])
            pc = PolyCollection(polys, array=values, cmap=cmap, edgecolors="k",
                                linewidths=0.2 if len(self) < 20_000 else 0.05)
            ax.add_collection(pc)
            if color_by == "volume":
                ax.figure.colorbar(pc, ax=ax, label="Voronoi cell volume")
        if show_points:
            size = max(0.05, min(4.0, 4000.0 / len(self)))
            ax.scatter(*self.points.T, s=size, c="k" if show_cells else values,
                       cmap=None if show_cells else cmap, linewidths=0)
        if show_ghosts and self.ghosts is not None:
            ax.scatter(*self.ghosts.points.T, s=max(0.05, min(6.0, 6000.0 / len(self))),
                       c=self.ghosts.layer, cmap="autumn", marker="x", linewidths=0.5)
        if domain is not None:
            for line in domain.boundary_lines:
                ax.plot(*np.asarray(line.coords).T, "k-", lw=0.8)
        ax.set_aspect("equal")
        ax.autoscale_view()
        return ax


