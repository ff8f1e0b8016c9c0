"""Halo (ghost) particles for distributed SPH.

A rank's active groups, with the largest search radius of their active
particles, go to every other rank; each rank answers with copies of its
particles that may be neighbours of them: within the group's radius, or
within their own radius (the symmetric search of SPH with variable h).
Periodic images need nothing special: the receiver's search takes the
minimum image.  The send lists are kept, so later exchanges of the same
ghosts (updated densities for the force pass, time bins for the limiter)
move only values, and requests on ghosts (wake-ups) travel back to their
owners along the same lists.
"""
import numpy as np

from treesph.parallel import mpi
from treesph.tree.neighbors import particles_near_boxes


def group_rows(start, count):
    """The rows of the groups (start, count), concatenated, and each group's offset in them."""
    offsets = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    rows = np.arange(int(np.sum(count)), dtype=np.int64) + np.repeat(start - offsets, count)
    return rows, offsets


def group_boxes(pos3, start, count):
    """Tight boxes (lo, hi), (g, 3) each, of the groups (start, count) of rows of pos3: computed over
    those groups' rows only (min and max are exact, so the same numbers as over the whole array)."""
    if not len(start):
        return np.zeros((0, 3)), np.zeros((0, 3))
    if start[0] == 0 and start[-1] + count[-1] == len(pos3) and np.array_equal(start[1:], start[:-1] + count[:-1]):
        # every group, back to back: one pass over the rows as they are
        return np.minimum.reduceat(pos3, start, axis=0), np.maximum.reduceat(pos3, start, axis=0)
    rows, offsets = group_rows(start, count)
    sub = pos3[rows]
    return np.minimum.reduceat(sub, offsets, axis=0), np.maximum.reduceat(sub, offsets, axis=0)


class Halo:
    def __init__(self, comm, hot, groups, radius, active):
        """hot: this rank's tree (its particles in key order); groups: (start, count, lo, hi), every
        group holding an active particle among them (others are skipped); radius: (n,) search
        radius of every local particle; active: (n,) bool.  The work is that of the given groups'
        rows, not of the rank's particle count."""
        self.comm = comm
        n = len(radius)
        gstart, gcount, glo, ghi = groups
        if len(gstart) and n:
            rows, offsets = group_rows(gstart, gcount)
            live = active[rows]
            has_active = np.add.reduceat(live.astype(np.int64), offsets) > 0
            reach = np.maximum.reduceat(np.where(live, radius[rows], 0.0), offsets)
        else:
            has_active = np.zeros(0, dtype=bool)
            reach = np.zeros(0)
        # every rank's active boxes and reaches in one message (lo, hi, reach: 7 numbers a group)
        boxes, per_rank = mpi.allgather(comm, np.hstack([glo[has_active], ghi[has_active], reach[has_active, None]]),
                                        with_counts=True)
        boxes_lo, boxes_hi, boxes_reach = boxes[:, :3], boxes[:, 3:6], boxes[:, 6]
        offsets = np.concatenate([[0], np.cumsum(per_rank)])
        send, counts = [], np.zeros(comm.size, dtype=np.int64)
        for r in range(comm.size):
            if r == comm.rank or per_rank[r] == 0 or n == 0:
                continue
            sl = slice(offsets[r], offsets[r + 1])
            sel = np.flatnonzero(particles_near_boxes(hot, radius, boxes_lo[sl], boxes_hi[sl], boxes_reach[sl],
                                                      True))
            send.append(sel)
            counts[r] = sel.size
        self.send_index = np.concatenate(send) if send else np.zeros(0, dtype=np.int64)
        self.send_counts = counts
        self.recv_counts = np.empty_like(counts)
        comm.Alltoall(counts, self.recv_counts)
        self.n_ghost = int(self.recv_counts.sum())

    def fetch(self, arrays):
        """Ghost copies of the given per-particle arrays (a dict), in the receive order (one
        message per rank pair for all of them)."""
        return mpi.alltoallv_fields(self.comm, {name: values[self.send_index] for name, values in arrays.items()},
                                    self.send_counts, self.recv_counts)

    def send_back_max(self, ghost_values, local_values):
        """Each ghost's value travels to its owner, which keeps the maximum with its own."""
        back, _ = mpi.alltoallv(self.comm, np.ascontiguousarray(ghost_values), self.recv_counts)
        if back.size:
            np.maximum.at(local_values, self.send_index, back)
        return local_values


def short_range_halo(comm, pos3, mass, support, ids, active, r_cut, dim, size3, box3, group_size):
    """The other ranks' particles within r_cut of this rank's groups: the extra sources of the
    TreePM short-range walk (positions wrapped into the box).  Empty on one rank."""
    if not comm.parallel:
        return {"pos": np.zeros((0, 3)), "mass": np.zeros(0), "support": np.zeros(0),
                "ids": np.zeros(0, dtype=np.asarray(ids).dtype)}
    from treesph.tree.api import DEFAULT_LEAF_SIZE
    from treesph.tree.hot import HashedOctTree

    local = HashedOctTree(pos3, mass, dim, np.zeros(3), size3, box3, DEFAULT_LEAF_SIZE, tiebreak=ids)
    order = local.order
    halo = Halo(comm.raw, local, local.groups(group_size), np.full(len(mass), r_cut), active[order])
    return halo.fetch({"pos": pos3[order], "mass": mass[order], "support": support[order], "ids": ids[order]})
