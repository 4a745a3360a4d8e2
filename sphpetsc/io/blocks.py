"""Move per-particle arrays between the owners' order and contiguous global-id blocks.

Output files store particles in global-id order, each rank writing one contiguous block of
rows, so a file does not depend on how many ranks wrote it and a run can be restarted on any
number of ranks. :class:`BlockLayout` is the exchange between the two orders: rank r owns the
particles the partition gave it (any subset of 0..N-1) and is responsible for the block
``[start[r], start[r+1])`` of global ids, ``start[r] = r N // size``. One ``Alltoallv`` moves
an array either way; nobody ever holds more than its own particles plus its block.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BlockLayout", "block_starts"]


def block_starts(n_global: int, size: int) -> np.ndarray:
    """(size + 1,) first global id of each rank's block (the last entry is N)."""
    return (np.arange(size + 1, dtype=np.int64) * int(n_global)) // max(int(size), 1)


class BlockLayout:
    """The exchange plan between owned particles and global-id blocks (collective).

    Parameters
    ----------
    comm
        mpi4py communicator.
    gid
        (m,) global ids of this rank's owned particles; over all ranks a permutation of
        0..N-1 (the caller checks).
    n_global
        N.

    Attributes
    ----------
    start, stop : int
        This rank's block ``[start, stop)``.
    n_block : int
        ``stop - start``.
    """

    def __init__(self, comm: Any, gid: np.ndarray, n_global: int) -> None:
        from mpi4py import MPI

        self._MPI = MPI
        self.comm = comm
        gid = np.asarray(gid, dtype=np.int64)
        size, rank = comm.size, comm.rank
        self.starts = block_starts(n_global, size)
        self.start, self.stop = int(self.starts[rank]), int(self.starts[rank + 1])
        self.n_block = self.stop - self.start
        self.n_local = gid.size
        dest = np.searchsorted(self.starts, gid, side="right") - 1
        self._send_order = np.argsort(dest, kind="stable")
        self._send_counts = np.bincount(dest, minlength=size).astype(np.int64)
        self._recv_counts = np.empty(size, dtype=np.int64)
        comm.Alltoall(self._send_counts, self._recv_counts)
        received = self._exchange(gid[self._send_order], self._send_counts, self._recv_counts)
        #: position in the block of each received value (in arrival order)
        self._block_pos = received - self.start

    def _exchange(self, data: np.ndarray, scounts: np.ndarray, rcounts: np.ndarray) -> np.ndarray:
        """Alltoallv of the rows of ``data`` (any trailing shape, any numeric dtype)."""
        MPI = self._MPI
        data = np.ascontiguousarray(data)
        row = int(np.prod(data.shape[1:], dtype=np.int64)) * data.dtype.itemsize
        flat = data.view(np.uint8).reshape(-1) if data.size else np.zeros(0, np.uint8)
        out = np.empty((int(rcounts.sum()), *data.shape[1:]), dtype=data.dtype)
        oflat = out.view(np.uint8).reshape(-1) if out.size else np.zeros(0, np.uint8)
        sb, rb = scounts * row, rcounts * row
        sd = np.concatenate([[0], np.cumsum(sb)[:-1]])
        rd = np.concatenate([[0], np.cumsum(rb)[:-1]])
        self.comm.Alltoallv([flat, (sb, sd), MPI.BYTE], [oflat, (rb, rd), MPI.BYTE])
        return out

    def to_blocks(self, values: np.ndarray) -> np.ndarray:
        """Owned-order (m, ...) values -> this rank's block (n_block, ...) in gid order."""
        values = np.asarray(values)
        got = self._exchange(values[self._send_order], self._send_counts, self._recv_counts)
        out = np.empty((self.n_block, *values.shape[1:]), dtype=values.dtype)
        out[self._block_pos] = got
        return out

    def from_blocks(self, block: np.ndarray) -> np.ndarray:
        """This rank's block (n_block, ...) in gid order -> owned-order (m, ...) values."""
        block = np.asarray(block)
        got = self._exchange(block[self._block_pos], self._recv_counts, self._send_counts)
        out = np.empty((self.n_local, *block.shape[1:]), dtype=block.dtype)
        out[self._send_order] = got
        return out
