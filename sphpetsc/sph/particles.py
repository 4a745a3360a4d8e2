"""Particles distributed over MPI ranks in a PETSc DMSwarm.

A :class:`DistributedParticles` holds the particles a rank owns in a BASIC DMSwarm with the
fields ``coor`` (d), ``volume``, ``h`` (per-particle smoothing length), ``region``, ``tag``
(boundary tag) and ``gid`` (64-bit global id stored as two int32). Construction

1. takes whatever particles each rank was handed (any split, e.g. a slice of a generator);
2. computes a recursive coordinate bisection (RCB) of all particles with collective counts
   only (no rank ever gathers the particle set);
3. migrates particles to their owners with one ``DMSwarm.migrate``;
4. numbers the owned particles contiguously (``row = exscan(m) + local index``), the row
   ordering of every PETSc Vec/Mat built on them;
5. exchanges a halo: owned particles within the kernel support of another rank's bounding box
   are sent to it (``Alltoallv``), with their coordinates, volume, h and row number.

Per PETSC-NOTES.md: only BASIC swarms, ``getField``/``restoreField`` with copies, int64 ids
as 2×int32, no ``create*VectorFromField``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..errors import InputError

__all__ = ["DistributedParticles", "rcb_owners", "Halo", "lattice_slice"]

log = logging.getLogger(__name__)

_REAL = PETSc.RealType
_INT = PETSc.IntType


def _allreduce(comm: MPI.Comm, arr: np.ndarray, op=MPI.SUM) -> np.ndarray:
    out = np.empty_like(arr)
    comm.Allreduce(np.ascontiguousarray(arr), out, op=op)
    return out


def rcb_owners(comm: MPI.Comm, x: np.ndarray, *, iterations: int = 64) -> np.ndarray:
    """Owner rank of each local point by recursive coordinate bisection.

    All groups of a level are cut at once: each group of ranks [lo, hi) is split into
    [lo, mid) and [mid, hi), mid = (lo+hi)//2, along its longest bounding-box side, at the
    coordinate where the fraction (mid-lo)/(hi-lo) of the group's particles lies below. The cut
    is found by bisection on the coordinate with one ``Allreduce`` of per-group counts per
    iteration, so the cost is O(levels × iterations) small reductions.

    Parameters
    ----------
    x : (n_local, d) coordinates of the points this rank holds (any subset).

    Returns
    -------
    (n_local,) int32 owner ranks.
    """
    size = comm.size
    n, d = x.shape
    lo = np.zeros(n, dtype=np.int64)
    hi = np.full(n, size, dtype=np.int64)
    while True:
        active = hi - lo > 1
        if not _allreduce(comm, np.array([int(active.any())]), MPI.MAX)[0]:
            break
        # groups are identified by their lo rank; there are at most `size` of them
        gmin = np.full((size, d), np.inf)
        gmax = np.full((size, d), -np.inf)
        cnt = np.zeros(size)
        for g in np.unique(lo[active]):
            sel = active & (lo == g)
            gmin[g] = x[sel].min(axis=0)
            gmax[g] = x[sel].max(axis=0)
            cnt[g] = sel.sum()
        gmin = _allreduce(comm, gmin, MPI.MIN)
        gmax = _allreduce(comm, gmax, MPI.MAX)
        cnt = _allreduce(comm, cnt)
        ghi = np.full(size, -1, dtype=np.int64)
        for g in np.unique(lo[active]):
            ghi[g] = hi[active & (lo == g)][0]
        ghi = _allreduce(comm, ghi, MPI.MAX)
        groups = np.flatnonzero((ghi - np.arange(size)) > 1)
        axis = np.zeros(size, dtype=np.int64)
        a = np.full(size, 0.0)
        b = np.full(size, 0.0)
        target = np.zeros(size)
        for g in groups:
            ext = gmax[g] - gmin[g]
            axis[g] = int(np.argmax(ext))
            a[g], b[g] = gmin[g, axis[g]], gmax[g, axis[g]]
            mid = (g + ghi[g]) // 2
            target[g] = cnt[g] * (mid - g) / (ghi[g] - g)
        pg = lo[active]
        coord = x[active, axis[pg]] if active.any() else np.zeros(0)
        for _ in range(iterations):
            c = 0.5 * (a + b)
            below = np.bincount(pg[coord < c[pg]], minlength=size).astype(float)
            below = _allreduce(comm, below)
            too_many = below > target
            b = np.where(too_many, c, b)
            a = np.where(too_many, a, c)
        cut = 0.5 * (a + b)
        mid = (np.arange(size) + ghi) // 2
        left = coord < cut[pg]
        idx = np.flatnonzero(active)
        hi[idx[left]] = mid[pg[left]]
        lo[idx[~left]] = mid[pg[~left]]
    return lo.astype(np.int32)


@dataclass
class Halo:
    """Ghost particles of other ranks within the kernel support of this rank's particles."""

    x: np.ndarray  # (n_ghost, d)
    volume: np.ndarray
    h: np.ndarray
    row: np.ndarray  # global PETSc row numbers (int64)
    gid: np.ndarray  # global ids (int64)
    owner: np.ndarray  # owning rank


class DistributedParticles:
    """Particles partitioned over ``comm`` in a DMSwarm, with their halo.

    Parameters
    ----------
    comm : MPI communicator (mpi4py) — every call below is collective on it.
    points, volumes, h, region, tag, gid : the particles *this rank was handed* (any split of
        the global set; ranks may pass empty arrays). ``gid`` defaults to a global numbering
        by rank order.
    support : kernel support in units of h (2 for the kernels here); sets the halo width.
    partition : ``"rcb"`` (default) or ``"none"`` (keep the given split).
    """

    FIELDS = ("coor", "volume", "h", "region", "tag", "gid")

    def __init__(
        self,
        comm,
        points,
        volumes,
        h,
        *,
        region=None,
        tag=None,
        gid=None,
        link=None,
        support: float = 2.0,
        partition: str = "rcb",
    ):
        self.comm = comm if isinstance(comm, MPI.Comm) else comm.tompi4py()
        x = np.asarray(points, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        n = len(x)
        dims = self.comm.allgather(x.shape[1] if n else -1)
        dim = max(dims)
        if dim < 1 or any(dd not in (-1, dim) for dd in dims):
            raise InputError(f"points must have the same dimension on every rank, got {dims}")
        x = x.reshape(n, dim)
        self.dim = dim
        self.support = support
        first = self.comm.exscan(n) or 0
        self.n_global = self.comm.allreduce(n)
        volumes = np.broadcast_to(np.asarray(volumes, dtype=float), (n,))
        h = np.broadcast_to(np.asarray(h, dtype=float), (n,))
        region = np.zeros(n, np.int32) if region is None else np.asarray(region, np.int32)
        tag = np.zeros(n, np.int32) if tag is None else np.asarray(tag, np.int32)
        gid = np.arange(first, first + n, dtype=np.int64) if gid is None else np.asarray(
            gid, dtype=np.int64
        )
        # an optional 64-bit payload that travels with each particle (e.g. the global id of
        # the soil particle an eq. (74) mirror particle copies); -1 where absent
        self.has_link = bool(self.comm.allreduce(int(link is not None), op=MPI.MAX))
        link = np.full(n, -1, np.int64) if link is None else np.asarray(link, dtype=np.int64)
        self._check(x, volumes, h, first)
        if partition == "rcb":
            owners = rcb_owners(self.comm, x)
        elif partition == "none":
            owners = np.full(n, self.comm.rank, dtype=np.int32)
        else:
            raise InputError(f"unknown partition {partition!r}; valid: rcb, none")
        self.swarm = self._make_swarm(x, volumes, h, region, tag, gid, owners, link)
        self._read_owned()
        self.halo = self._exchange_halo()

    # ---------------------------------------------------------------------------------------
    def _check(self, x, v, h, first):
        """Bad input raises the same InputError on every rank (collective), never a hang."""
        msg = None
        for name, arr in (("coordinate", x), ("volume", v), ("smoothing length h", h)):
            bad = ~np.isfinite(arr).all(axis=tuple(range(1, arr.ndim)))
            if bad.any():
                msg = f"particle {first + int(np.argmax(bad))}: non-finite {name}"
                break
        if msg is None:
            for name, arr in (("volume", v), ("smoothing length h", h)):
                bad = arr <= 0
                if bad.any():
                    i = int(np.argmax(bad))
                    msg = f"particle {first + i}: {name} must be > 0, got {arr[i]}"
                    break
        msgs = [m for m in self.comm.allgather(msg) if m is not None]
        if msgs:
            raise InputError(msgs[0])

    def _make_swarm(self, x, v, h, region, tag, gid, owners, link):
        sw = PETSc.DMSwarm().create(comm=self.comm)
        sw.setDimension(self.dim)
        sw.setType(PETSc.DMSwarm.Type.BASIC)
        sw.registerField("coor", self.dim, dtype=_REAL)
        sw.registerField("volume", 1, dtype=_REAL)
        sw.registerField("h", 1, dtype=_REAL)
        sw.registerField("region", 1, dtype=_INT)
        sw.registerField("tag", 1, dtype=_INT)
        sw.registerField("gid", 2, dtype=_INT)
        if self.has_link:
            sw.registerField("link", 2, dtype=_INT)
        sw.finalizeFieldRegister()
        sw.setLocalSizes(len(x), 0)
        self._set(sw, "coor", x.ravel())
        self._set(sw, "volume", v)
        self._set(sw, "h", h)
        self._set(sw, "region", region)
        self._set(sw, "tag", tag)
        self._set(sw, "gid", _split64(gid))
        if self.has_link:
            self._set(sw, "link", _split64(link))
        self._set(sw, "DMSwarm_rank", owners)
        sw.migrate(remove_sent_points=True)
        return sw

    @staticmethod
    def _set(sw, name, values):
        arr = sw.getField(name)
        try:
            arr[:] = np.asarray(values).ravel().astype(arr.dtype, copy=False)
        finally:
            sw.restoreField(name)

    def _get(self, name) -> np.ndarray:
        arr = self.swarm.getField(name)
        try:
            return np.array(arr, copy=True)
        finally:
            self.swarm.restoreField(name)

    def _read_owned(self):
        x = self._get("coor").reshape(-1, self.dim)
        gid = _join64(self._get("gid"))
        # sort owned particles by global id: a deterministic local order for any partition
        order = np.argsort(gid, kind="stable")
        self.x = x[order]
        self.gid = gid[order]
        self.volume = self._get("volume")[order]
        self.h = self._get("h")[order]
        self.region = self._get("region")[order].astype(np.int32)
        self.tag = self._get("tag")[order].astype(np.int32)
        self.link = _join64(self._get("link"))[order] if self.has_link else None
        self.n_local = len(self.x)
        self.row_start = self.comm.exscan(self.n_local) or 0
        self.rows = np.arange(self.row_start, self.row_start + self.n_local, dtype=np.int64)
        counts = np.array(self.comm.allgather(self.n_local))
        self.load_balance = float(counts.max() / counts.mean()) if counts.sum() else 1.0
        self.counts = counts

    def _exchange_halo(self) -> Halo:
        comm, d = self.comm, self.dim
        hmax = comm.allreduce(float(self.h.max()) if self.n_local else 0.0, op=MPI.MAX)
        width = self.support * hmax
        if self.n_local:
            box = np.concatenate([self.x.min(axis=0), self.x.max(axis=0)])
        else:
            box = np.concatenate([np.full(d, np.inf), np.full(d, -np.inf)])
        boxes = np.array(comm.allgather(box))
        send_idx = []
        for q in range(comm.size):
            if q == comm.rank or self.n_local == 0 or not np.isfinite(boxes[q]).all():
                send_idx.append(np.zeros(0, dtype=np.int64))
                continue
            lo, hi = boxes[q, :d] - width, boxes[q, d:] + width
            inside = np.all((self.x >= lo) & (self.x <= hi), axis=1)
            send_idx.append(np.flatnonzero(inside))
        ncol = d + 5  # coords, volume, h, row, gid, owner (ints exact in float64 below 2**53)
        sendbuf = np.concatenate(
            [
                np.column_stack(
                    [self.x[i], self.volume[i], self.h[i], self.rows[i], self.gid[i],
                     np.full(len(i), comm.rank)]
                ).reshape(-1)
                for i in send_idx
            ]
        ) if self.n_local else np.zeros(0)
        scount = np.array([len(i) * ncol for i in send_idx], dtype=np.int64)
        rcount = np.empty_like(scount)
        comm.Alltoall(scount, rcount)
        recvbuf = np.empty(int(rcount.sum()))
        sdisp = np.concatenate([[0], np.cumsum(scount)[:-1]])
        rdisp = np.concatenate([[0], np.cumsum(rcount)[:-1]])
        comm.Alltoallv(
            [np.ascontiguousarray(sendbuf, dtype=float), (scount, sdisp), MPI.DOUBLE],
            [recvbuf, (rcount, rdisp), MPI.DOUBLE],
        )
        g = recvbuf.reshape(-1, ncol)
        halo = Halo(
            x=g[:, :d].copy(),
            volume=g[:, d].copy(),
            h=g[:, d + 1].copy(),
            row=g[:, d + 2].astype(np.int64),
            gid=g[:, d + 3].astype(np.int64),
            owner=g[:, d + 4].astype(np.int32),
        )
        order = np.argsort(halo.gid, kind="stable")
        return Halo(**{k: getattr(halo, k)[order] for k in halo.__dataclass_fields__})

    # ---------------------------------------------------------------------------------------
    @property
    def x_all(self) -> np.ndarray:
        """Owned then ghost coordinates (the local numbering of the pair geometry)."""
        return np.concatenate([self.x, self.halo.x])

    @property
    def volume_all(self) -> np.ndarray:
        return np.concatenate([self.volume, self.halo.volume])

    @property
    def h_all(self) -> np.ndarray:
        return np.concatenate([self.h, self.halo.h])

    @property
    def row_all(self) -> np.ndarray:
        return np.concatenate([self.rows, self.halo.row])

    @property
    def gid_all(self) -> np.ndarray:
        return np.concatenate([self.gid, self.halo.gid])

    def ghost_values(self, values: np.ndarray) -> np.ndarray:
        """Values of a per-particle quantity at the halo particles (collective).

        ``values`` are this rank's owned values; the result is ordered like ``self.halo``.
        Uses a ghosted PETSc Vec (its scatter is built on first use and kept).
        """
        if getattr(self, "_ghost_vec", None) is None:
            self._ghost_vec = PETSc.Vec().createGhost(
                self.halo.row.astype(PETSc.IntType), size=(self.n_local, self.n_global),
                comm=self.comm)
        v = self._ghost_vec
        with v.localForm() as loc:
            loc.getArray()[: self.n_local] = values
        v.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with v.localForm() as loc:
            return loc.getArray(readonly=True)[self.n_local:].copy()

    def global_vector(self, values=None) -> PETSc.Vec:
        """A PETSc Vec in the row ordering (owned particles), optionally filled."""
        v = PETSc.Vec().createMPI((self.n_local, self.n_global), comm=self.comm)
        if values is not None:
            v.getArray()[:] = values
        return v

    def summary(self) -> dict:
        """Partition figures (collective): particles per rank, load balance max/mean, ghosts."""
        ghosts = np.array(self.comm.allgather(len(self.halo.gid)))
        return {
            "ranks": self.comm.size,
            "particles": int(self.n_global),
            "per_rank": self.counts.tolist(),
            "load_balance_max_over_mean": self.load_balance,
            "ghosts_per_rank": ghosts.tolist(),
        }

    def destroy(self):
        self.swarm.destroy()


def _split64(gid: np.ndarray) -> np.ndarray:
    """int64 ids as (lo, hi) int32 pairs (DMSwarm has no int64 fields)."""
    g = np.ascontiguousarray(gid, dtype=np.int64)
    return g.view(np.int32).reshape(-1, 2)


def _join64(pairs: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(pairs.astype(np.int32).reshape(-1, 2)).view(np.int64).ravel()


def lattice_slice(comm, lower, upper, dx: float, *, jitter: float = 0.0, seed: int = 0):
    """This rank's share of a (jittered) square lattice of cell centres in a box.

    The lattice is numbered globally (C order); rank r takes the contiguous block of global
    indices [r N/size, (r+1) N/size) and generates only those points, so no rank ever holds
    the whole set. The jitter of point g (uniform ±jitter·dx per axis) comes from a generator
    seeded with (seed, g), so the set does not depend on the number of ranks.

    Returns
    -------
    x, volume, gid : this rank's points (n, d), volumes dx^d and global ids.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    counts = np.maximum(np.round((upper - lower) / dx).astype(np.int64), 1)
    n_total = int(np.prod(counts))
    a = comm.rank * n_total // comm.size
    b = (comm.rank + 1) * n_total // comm.size
    gid = np.arange(a, b, dtype=np.int64)
    idx = np.stack(np.unravel_index(gid, counts), axis=1)
    x = lower + (idx + 0.5) * dx
    if jitter:
        x = x + jitter * dx * _hash_uniform(gid, x.shape[1], seed)
    return x, np.full(len(x), dx ** x.shape[1]), gid


def _hash_uniform(gid: np.ndarray, dim: int, seed: int) -> np.ndarray:
    """Uniform(-1, 1) numbers that depend only on (seed, gid, axis): a splitmix64 hash."""
    out = np.empty((len(gid), dim))
    with np.errstate(over="ignore"):
        for axis in range(dim):
            z = ((gid.astype(np.uint64) + np.uint64(1)) * np.uint64(dim) + np.uint64(axis)
                 + np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15))
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            z = z ^ (z >> np.uint64(31))
            out[:, axis] = (z >> np.uint64(11)).astype(np.float64) / 2.0**53 * 2.0 - 1.0
    return out
