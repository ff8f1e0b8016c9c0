"""A distributed selection and sort by key: the rows of every rank ordered by (key, index), the
first `count` of them kept, and rank r handed the block [count r / size, count (r + 1) / size) of
that order, so that the blocks of any rank count together are the serial order.

The ranks' boundaries in the global order are found by bisection on the keys' bits (a
non-negative float64's bits order as integers do), each step one small allreduce of counts for
all boundaries at once (~63 steps for the key, ~log2 N for the index that breaks its ties),
then the rows move to their ranks in one alltoallv.  No rank holds more than its own rows and
the block it receives.  Used by the generators that rank points by radius (a stretch-mapped star
or Evrard sphere built in shares).
"""
import numpy as np

from treesph.parallel import mpi
from treesph.parallel.comm import communicator


def _counts(comm, local):
    return comm.allreduce_array(np.asarray(local, dtype=np.int64))


def _bisect(comm, count_at_most, targets, upper):
    """For each target k (int64 array), the smallest integer v in [0, upper] with
    sum over ranks of count_at_most(v) >= k + 1 (every target below the total)."""
    lo = np.zeros(len(targets), dtype=np.int64)
    hi = np.full(len(targets), upper, dtype=np.int64)
    while np.any(lo < hi):          # the same on every rank: the counts are global
        mid = lo + (hi - lo) // 2
        enough = _counts(comm, count_at_most(mid)) >= targets + 1
        hi = np.where(enough, mid, hi)
        lo = np.where(enough, lo, mid + 1)
    return lo


def sorted_share(keys, index, payload, comm=None, count=None):
    """(keys, index, payload rows, count) of the rank's block of the global order by (key, index),
    count the length of the kept order (every row's, or `count`).

    keys: float64 >= 0 (finite); index: int64 >= 0, unique over all ranks (ties of the key go by
    index); payload: an array of the same length (rows move with their keys); count: keep only
    the first `count` rows of the global order (None: all).  Collective over comm."""
    comm = communicator(comm)
    keys = np.ascontiguousarray(keys, dtype=np.float64)
    index = np.ascontiguousarray(index, dtype=np.int64)
    payload = np.ascontiguousarray(payload)
    problem = None
    if not (len(keys) == len(index) == len(payload)):
        problem = (f"sorted_share: keys, index and payload have {len(keys)}, {len(index)} and {len(payload)} "
                   "rows")
    elif len(keys) and (not np.all(np.isfinite(keys)) or keys.min() < 0 or index.min() < 0):
        problem = "sorted_share: keys must be finite and >= 0, indices >= 0"
    comm.raise_if_any(problem, ValueError)            # every rank stops, none waits in a collective
    keys = keys + 0.0                                 # -0.0 (bits 1 << 63) becomes +0.0
    order = np.lexsort((index, keys))
    keys, index, payload = keys[order], index[order], payload[order]
    bits = keys.view(np.int64)                      # monotonic in the key for keys >= 0
    total = int(_counts(comm, [len(keys)])[0])
    count = total if count is None else int(count)
    if count > total:
        raise ValueError(f"sorted_share: {count} rows asked of {total}")
    size = comm.size
    targets = np.array([count * r // size for r in range(1, size)] + [count], dtype=np.int64)
    inside = targets < total                         # a boundary past the last row cuts nothing
    cuts = np.full(len(targets), len(keys), dtype=np.int64)
    if np.any(inside):
        t = targets[inside]
        top = int(comm.allreduce(int(bits[-1]) if len(bits) else 0, "max"))
        value = _bisect(comm, lambda v: np.searchsorted(bits, v, side="right"), t, top)
        below = _counts(comm, np.searchsorted(bits, value, side="left"))       # rows with a smaller key
        first = np.searchsorted(bits, value, side="left")
        last = np.searchsorted(bits, value, side="right")
        top_index = int(comm.allreduce(int(index.max()) if len(index) else 0, "max"))

        def ties_at_most(v):
            return np.array([np.searchsorted(index[a:b], x, side="right") for a, b, x in zip(first, last, v)])

        tie = _bisect(comm, ties_at_most, t - below, top_index)
        # the rows before the boundary key (value, tie): the smaller keys, then the ties below it
        cuts[inside] = first + np.array([np.searchsorted(index[a:b], x, side="left")
                                         for a, b, x in zip(first, last, tie)], dtype=np.int64)
    send = np.diff(np.concatenate([[0], cuts]))      # rows for ranks 0..size-1; the rest dropped
    keep = int(cuts[-1])
    if not comm.parallel:
        return keys[:keep], index[:keep], payload[:keep], count
    fields = {"keys": keys[:keep], "index": index[:keep], "payload": payload[:keep]}
    got = mpi.alltoallv_fields(comm.raw, fields, send)
    order = np.lexsort((got["index"], got["keys"]))
    return got["keys"][order], got["index"][order], got["payload"][order], count
