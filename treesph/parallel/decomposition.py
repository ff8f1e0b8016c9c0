"""Domain decomposition along the Morton curve (Warren & Salmon 1993).

Ranks own contiguous ranges of the sorted key space.  The global top of the
tree -- every cell holding more than `group_size` particles over all ranks --
is found level by level from per-rank key histograms (one Allreduce per
level).  It fixes the groups exactly as a serial tree would form them (a cell
with at most `group_size` particles, or a run of small sibling cells), and
domain boundaries are always placed between groups: every group, and every
cell below the top, then lives on one rank, so each rank's tree below the top
is the serial tree's, cell for cell.  The split points balance the measured
work of the last step (interactions, not particle counts); they are kept from
step to step (snapped to the nearest group boundary) and recomputed when the
imbalance exceeds the threshold.
"""
import numpy as np

from treesph.parallel import mpi
from treesph.tree.keys import max_level


def cell_key_range(keys, dim):
    """Full-depth key range [lo, hi] (inclusive) of cells `keys` (uint64 arrays)."""
    keys = np.asarray(keys, dtype=np.uint64)
    bits = max_level(dim)
    shift = (dim * (bits - key_levels(keys, dim))).astype(np.uint64)
    lo = keys << shift
    hi = lo | ((np.uint64(1) << shift) - np.uint64(1))
    return lo, hi


def key_levels(keys, dim):
    """Level of each cell key (exact: the position of the place-holder bit)."""
    k = np.array(keys, dtype=np.uint64)
    level = np.zeros(k.shape, dtype=np.int64)
    # binary search for the highest set bit, shifting every key by 0 or `step` at once (arithmetic
    # on whole arrays: no masked assignment, ~8x faster on the cells of a merged tree)
    for step in (32, 16, 8, 4, 2, 1):
        shift = ((k >> np.uint64(step)) != 0).astype(np.uint64) * np.uint64(step)
        level += shift.astype(np.int64)
        k >>= shift
    return level // dim


class TopTree:
    """The global top of the tree: cells with more than `group_size` particles on all ranks.

    top_keys (pre-order); for each top cell its 2**d child keys, global counts
    and work; and the groups the serial tree would form, in key order.
    """

    def __init__(self, comm, keys, work, dim, group_size):
        self.dim = dim
        self.group_size = group_size
        bits = max_level(dim)
        nch = 1 << dim
        self.n_total = int(comm.allreduce(len(keys)))
        cum = np.concatenate([[0.0], np.cumsum(work)])
        tops, child_keys, child_counts, child_work = [], [], [], []
        frontier = np.array([1], dtype=np.uint64)
        level = 0
        if self.n_total <= group_size:
            frontier = frontier[:0]
            self._root_work = float(comm.allreduce(float(cum[-1])))     # the one group's (the root's)
        while frontier.size:
            ck = (frontier[:, None] << np.uint64(dim)) | np.arange(nch, dtype=np.uint64)[None, :]
            shift = np.uint64(dim * (bits - level - 1))
            lo = ck.ravel() << shift
            hi = lo | ((np.uint64(1) << shift) - np.uint64(1))
            i0 = np.searchsorted(keys, lo, side="left")
            i1 = np.searchsorted(keys, hi, side="right")
            counts = mpi.allreduce(comm, (i1 - i0).astype(np.int64))
            wsum = mpi.allreduce(comm, cum[i1] - cum[i0])
            tops.append(frontier)
            child_keys.append(ck)
            child_counts.append(counts.reshape(-1, nch))
            child_work.append(wsum.reshape(-1, nch))
            split = (counts > group_size) & (level + 1 < bits)
            frontier = ck.ravel()[split]
            level += 1
        if tops:
            top = np.concatenate(tops)
            ck = np.concatenate(child_keys)
            cc = np.concatenate(child_counts)
            cw = np.concatenate(child_work)
        else:
            top = np.zeros(0, dtype=np.uint64)
            ck = np.zeros((0, nch), dtype=np.uint64)
            cc = np.zeros((0, nch), dtype=np.int64)
            cw = np.zeros((0, nch))
        # pre-order: by the first full-depth key of each cell, parents before children
        lo, _ = cell_key_range(top, dim) if top.size else (top, top)
        order = np.lexsort((key_levels(top, dim), lo)) if top.size else np.zeros(0, dtype=np.int64)
        self.top_keys = top[order]
        self.child_keys = ck[order]
        self.child_counts = cc[order]
        self.child_work = cw[order]
        self._groups()

    def _groups(self):
        """The serial tree's groups (tree.hot.groups), from the global counts: walking the top cells
        depth first, each non-empty child that is not a top cell joins the group of the sibling
        before it if that sibling started or joined one, no top cell lies between them, and the
        group stays within group_size; otherwise it starts a group.  Done for all top cells at
        once, octant by octant (a group never spans two parents), then the groups in key order."""
        dim, gs = self.dim, self.group_size
        nch = 1 << dim
        if self.top_keys.size == 0:
            # everything is one group: the root
            first, last = np.array([1], dtype=np.uint64), np.array([1], dtype=np.uint64)
            self.group_count = np.array([self.n_total], dtype=np.int64)
            self.group_work = np.array([self._root_work])
        else:
            counts, child_keys = self.child_counts, self.child_keys
            is_top = np.isin(child_keys, self.top_keys) & (counts > 0)
            leaf = (counts > 0) & ~is_top
            starts = np.zeros(counts.shape, dtype=bool)
            run = np.zeros(len(counts), dtype=bool)             # the previous sibling is in a group
            size = np.zeros(len(counts), dtype=np.int64)        # and that group's count so far
            for o in range(nch):
                c = counts[:, o]
                joins = leaf[:, o] & run & (size + c <= gs)
                starts[:, o] = leaf[:, o] & ~joins
                size = np.where(joins, size + c, np.where(starts[:, o], c, size))
                run = np.where(is_top[:, o], False, run | leaf[:, o])
            # the leaves in key order (a depth-first walk visits them so); a group's members follow
            # one another in that order, its first one starting it
            keys, member_counts = child_keys[leaf], counts[leaf]
            member_work, member_starts = self.child_work[leaf], starts[leaf]
            order = np.argsort(cell_key_range(keys, dim)[0], kind="stable")
            keys, member_counts = keys[order], member_counts[order]
            member_work, member_starts = member_work[order], member_starts[order]
            heads = np.flatnonzero(member_starts)
            tails = np.concatenate([heads[1:], [len(keys)]]) - 1
            first, last = keys[heads], keys[tails]
            self.group_count = np.add.reduceat(member_counts, heads).astype(np.int64)
            self.group_work = np.add.reduceat(member_work, heads).astype(np.float64)
        self.group_first = first
        self.group_last = last
        lo, _ = cell_key_range(self.group_first, dim)
        _, hi = cell_key_range(self.group_last, dim)
        self.group_lo_key = lo
        self.group_hi_key = hi

    @property
    def below_top(self):
        """Keys, counts and work of the non-empty children of top cells that are not top cells."""
        if self.top_keys.size == 0:
            return np.array([1], dtype=np.uint64), np.array([self.n_total]), np.zeros(1)
        ck = self.child_keys.ravel()
        cc = self.child_counts.ravel()
        cw = self.child_work.ravel()
        keep = (cc > 0) & ~np.isin(ck, self.top_keys)
        return ck[keep], cc[keep], cw[keep]


class Domains:
    """Which rank owns which key range; split keys kept between steps, rebalanced on demand."""

    def __init__(self, size, threshold=0.1):
        self.size = size
        self.threshold = threshold
        self.split_keys = None      # (size - 1,) first full-depth key of ranks 1..size-1
        self.imbalance = 0.0
        self.rebalances = 0

    def assign(self, top, rebalance=False):
        """Split points on group boundaries; returns the group index where each rank starts."""
        ng = top.group_count.size
        if self.size == 1 or ng == 0:
            self.split_keys = np.zeros(0, dtype=np.uint64)
            return np.array([0] * self.size + [ng])
        work = np.maximum(top.group_work, 1e-300)
        if self.split_keys is not None and self.split_keys.size == self.size - 1 and not rebalance:
            starts = self._snap(top)
            self.imbalance = self._imbalance(work, starts)
            if self.imbalance <= self.threshold:
                self._set_splits(top, starts)
                return starts
        starts = self._balanced(work)
        self.rebalances += 1
        self._set_splits(top, starts)
        self.imbalance = self._imbalance(work, starts)
        return starts

    def _set_splits(self, top, starts):
        """Split keys at the first key of each rank's first group (past the end: owns nothing)."""
        inner = starts[1:-1]
        ng = top.group_count.size
        past = np.iinfo(np.uint64).max
        self.split_keys = np.where(inner < ng, top.group_lo_key[np.minimum(inner, ng - 1)], past).astype(np.uint64)

    def _balanced(self, work):
        cum = np.cumsum(work)
        targets = cum[-1] * np.arange(1, self.size) / self.size
        inner = np.searchsorted(cum, targets, side="left") + 1
        inner = np.clip(inner, 1, len(work))
        return np.concatenate([[0], np.maximum.accumulate(inner), [len(work)]])

    def _snap(self, top):
        inner = np.searchsorted(top.group_lo_key, self.split_keys, side="left")
        inner = np.clip(inner, 0, top.group_count.size)
        return np.concatenate([[0], np.maximum.accumulate(inner), [top.group_count.size]])

    def _imbalance(self, work, starts):
        per_rank = np.add.reduceat(np.concatenate([work, [0.0]]), np.minimum(starts[:-1], len(work)))
        per_rank[starts[:-1] == starts[1:]] = 0.0
        mean = work.sum() / self.size
        return float(per_rank.max() / mean - 1.0) if mean > 0 else 0.0

    def owner(self, keys):
        """Rank owning each full-depth key."""
        if self.size == 1 or self.split_keys is None or self.split_keys.size == 0:
            return np.zeros(len(keys), dtype=np.int64)
        return np.searchsorted(self.split_keys, keys, side="right").astype(np.int64)
