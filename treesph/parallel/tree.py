"""The distributed hashed oct-tree: gravity with a locally essential tree, neighbours with halos.

Design (see the README's MPI section): ranks own whole groups of the global
tree (decomposition.py), so each rank's tree below the global top is the
serial tree's.  Every rank then assembles the same global top (moments pulled
from the children in the serial order; bmax, B3 and B4 summed rank after rank
in key order), and each rank sends every other rank the locally essential
part of its cells: it walks the other rank's groups with the same opening
criterion and ships the cells those walks visit (and the particles of the
leaves they open).  The receiving rank's walk then takes exactly the serial
walk's decisions on exactly the serial numbers, so forces equal the serial
code's to the last bit (the tests demand 1e-12).  We chose the locally
essential tree over requesting remote cells by key during the walk
(Warren & Salmon 1993) because it needs two bulk exchanges per force
evaluation instead of many small latency-bound requests, and mpi4py adds
Python overhead to every message.
"""
import numpy as np

from treesph import validate
from treesph.parallel import mpi
from treesph.parallel.decomposition import Domains, TopTree, cell_key_range, key_levels
from treesph.parallel.halos import group_boxes
from treesph.tree.api import (DEFAULT_GRAVITY_GROUP, DEFAULT_LEAF_SIZE, DEFAULT_NEIGHBOR_GROUP,
                              SPLINE_SUPPORT_PER_EPS, root_box_from_extent)
from treesph.tree.hot import HashedOctTree
from treesph.tree.keys import positions_to_keys

CELL_FIELDS = ("key", "count", "childmask", "lo", "hi", "mass", "com", "quad", "bmax", "b2", "b3", "b4", "delta",
               "hmax")


class DistributedTree:
    """A tree over particles spread across the ranks of `comm`.

    Each rank passes its particles (any subset; together they are the whole
    set).  The constructor moves them so each rank owns a contiguous range of
    Morton keys made of whole groups (particles travel with `fields`, a dict of
    per-particle arrays, and their `ids`); `self.ids`, `self.pos`, ... are the
    particles this rank owns afterwards, in key order.
    """

    def __init__(self, comm, pos, mass, ids, box=None, leaf_size=None, group_size=DEFAULT_GRAVITY_GROUP,
                 fields=None, work=None, domains=None, consume=False, dim=None):
        """consume: take `fields` (the particles' own arrays, released by their set) and free each
        as soon as its moved copy is made, so a rebuild holds one extra field at a time, not a
        second copy of the particles; pos, mass and ids may then be None (taken from `fields`,
        whose "pos" is (n, 3)); dim: the dimension when the positions carry padding columns."""
        self.comm = comm
        fields = fields if consume else dict(fields or {})
        pos = fields["pos"] if pos is None else pos
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        if pos.ndim != 2:
            raise ValueError(f"pos must have shape (N, d), got {pos.shape}")
        dim = int(comm.allreduce(pos.shape[1] if dim is None else dim, op=_max_op()))
        self.dim = dim
        self.periods = validate.box_lengths(box, dim)
        self.leaf_size = leaf_size or DEFAULT_LEAF_SIZE
        self.group_size = group_size
        self.domains = domains or Domains(comm.size)
        n = len(pos)
        work = np.ones(n) if work is None else np.asarray(work, dtype=np.float64)
        # `work` balances the domains; the particles' own "work" field (if given) travels unchanged
        fields.setdefault("work", work)
        fields.update({"pos": pos, BALANCE: work})
        if mass is not None:
            fields["mass"] = np.ascontiguousarray(mass, dtype=np.float64)
        if ids is not None:
            fields["ids"] = np.asarray(ids, dtype=np.int64)
        del mass, ids, work
        # the global root box and every particle's key (a 3D run's positions are read, not copied)
        big = np.full(dim, np.inf)
        pmin = mpi.allreduce(comm, pos[:, :dim].min(axis=0) if n else big, "min")
        pmax = mpi.allreduce(comm, pos[:, :dim].max(axis=0) if n else -big, "max")
        self.root_lo, self.root_size = root_box_from_extent(pmin, pmax, self.periods)
        self.box3 = np.zeros(3)
        self.box3[:dim] = np.where(np.isfinite(self.periods), self.periods, 0.0)
        pos3 = pos
        if pos.shape[1] != 3:
            pos3 = np.zeros((n, 3))
            pos3[:, :dim] = pos[:, :dim]
        keys = positions_to_keys(pos3, self.root_lo, self.root_size, dim)
        del pos, pos3
        order = np.lexsort((fields["ids"], keys))
        keys = keys[order]
        # the global top, the serial groups, and who owns them
        self.top = TopTree(comm, keys, fields.pop(BALANCE)[order], dim, group_size)
        starts = self.domains.assign(self.top)
        owner = self.domains.owner(keys)
        # only the particles changing rank travel; the others stay where they are.  One field at a
        # time (a message each: ~30 per rebuild, every few steps), each old field freed once moved
        stay = owner == comm.rank
        kept = order[stay]
        send = np.argsort(owner[~stay], kind="stable")     # by destination, each in key order
        send_counts = np.bincount(owner[~stay], minlength=comm.size).astype(np.int64)
        recv_counts = np.empty_like(send_counts)
        comm.Alltoall(send_counts, recv_counts)
        leaving = order[~stay][send]
        del order, owner

        def moved(rows):
            """This rank's leaving rows (by destination) sent, the arrivals returned."""
            return mpi.alltoallv_fields(comm, {"v": rows}, send_counts, recv_counts)["v"]

        # every rank takes part in every field's exchange whenever any rank sends (collectives)
        exchanging = bool(comm.allreduce(int(leaving.size)))
        keys_kept = keys[stay]
        arrived_keys = moved(keys[~stay][send]) if exchanging else keys_kept[:0]
        arrived_ids = moved(fields["ids"][leaving]) if exchanging else None
        n_stay, n_arrived = kept.size, arrived_keys.size
        row = None
        if n_arrived:
            # the kept rows are in key order already, the arrivals too: one merge, then a scatter
            merged_keys = np.concatenate([keys_kept, arrived_keys])
            merged_ids = np.concatenate([fields["ids"][kept], arrived_ids])
            final = np.lexsort((merged_ids, merged_keys))
            del merged_keys, merged_ids
            row = np.empty_like(final)
            row[final] = np.arange(final.size)
            del final
        # nothing moved or reordered: the handed-over arrays are kept as they are (a caller that did
        # not hand them over gets copies, as a tree must not read arrays its caller may change)
        identity = consume and n_arrived == 0 and n_stay == n and np.array_equal(kept, np.arange(n))

        def placed(kept_values, arrived):
            """The kept and the arrived rows of one field in the new key order."""
            if row is None:
                return kept_values
            out = np.empty((n_stay + n_arrived,) + kept_values.shape[1:], dtype=kept_values.dtype)
            out[row[:n_stay]] = kept_values
            out[row[n_stay:]] = arrived
            return out

        self.fields = {}
        for name in sorted(fields):           # the same order on every rank: one exchange per field
            values = fields.pop(name)
            arrived = moved(values[leaving]) if exchanging else None
            # nothing moved, nothing reordered: the handed-over array itself, no copy
            self.fields[name] = values if identity else placed(values[kept], arrived)
            del values, arrived
        self.fields["key"] = placed(keys_kept, arrived_keys)
        del keys, keys_kept, arrived_keys, arrived_ids
        row = None                            # its memory goes before the local tree is built
        self.keys = self.fields.pop("key")
        self.mass = self.fields["mass"]
        self.ids = self.fields["ids"]
        self.n = len(self.ids)
        self.group_range = (int(starts[comm.rank]), int(starts[comm.rank + 1]))
        # 3D positions (a 3D run's) are already 3-component: one array is then the particles',
        # this tree's and the local tree's, instead of three copies; (n, d < 3) ones are padded
        pos3 = np.ascontiguousarray(self.fields["pos"], dtype=np.float64)
        if pos3.shape[1] != 3:
            pos3 = np.zeros((self.n, 3))
            pos3[:, :dim] = self.fields["pos"]
        self.pos3 = pos3
        self.pos = pos3[:, :dim]
        # the particles are in key order with these keys: the local tree takes their keys,
        # positions and masses as they are (no copies) -- unless that order is broken
        self.hot = HashedOctTree(pos3, self.mass, dim, self.root_lo, self.root_size, self.box3, self.leaf_size,
                                 tiebreak=self.ids, split_keys=self.top.top_keys, keys=self.keys, share=True)
        if self.hot.pos is not pos3:
            raise AssertionError("the local tree did not take the particles' arrays (reordered, or not float64)")
        self._groups()

    def moved(self, pos3):
        """The particles drifted (same order, same ranks): new positions for groups and essential trees."""
        self.pos3 = pos3
        self.pos = pos3[:, :self.dim]

    # -- groups --------------------------------------------------------------------------
    def _groups(self):
        """This rank's groups' particle ranges, as the serial tree has them (their boxes follow the
        positions: `active_groups`)."""
        g0, g1 = self.group_range
        lo_key = self.top.group_lo_key[g0:g1]
        hi_key = self.top.group_hi_key[g0:g1]
        start = np.searchsorted(self.keys, lo_key, side="left")
        end = np.searchsorted(self.keys, hi_key, side="right")
        count = end - start
        if np.any(count != self.top.group_count[g0:g1]):
            raise AssertionError("a group is split across ranks; the decomposition is broken")
        self.group_start, self.group_count = start.astype(np.int64), count.astype(np.int64)

    @property
    def groups(self):
        """(start, count, lo, hi) of every group of this rank, boxes at the current positions."""
        return self.active_groups(None)

    def active_groups(self, active):
        """(start, count, lo, hi) of the groups holding a particle of `active` ((n,) bool; None:
        every group), their tight boxes at the current positions.  Costs what those groups hold,
        not the rank's particle count (individual time steps: a step's few active groups)."""
        start, count = self.group_start, self.group_count
        if active is not None and len(start):
            hit = np.zeros(len(start), dtype=bool)
            hit[np.searchsorted(start, np.flatnonzero(active), side="right") - 1] = True
            start, count = start[hit], count[hit]
        lo, hi = group_boxes(self.pos3, start, count)
        return start, count, lo, hi

    # -- gravity -------------------------------------------------------------------------
    def gravity(self, theta=0.5, softening=0.0, *, criterion="bh", tolerance=None, relative=True,
                reference_acceleration=None, G=1.0, active=None, out=None):
        """Accelerations (n, d) and potentials (n,) of this rank's particles (same rules as Tree.gravity).

        reference_acceleration: (n, d) accelerations or (n, 1) magnitudes, the relative "sw"
        tolerance's scale (None: a Barnes-Hut pre-pass).  active: (n,) bool or None (all).  Only the groups holding an active particle are walked, and
        only they are sent to the other ranks to mark what they need, so the essential trees and
        the walks shrink with the active set (individual time steps); rows of inactive particles
        are zero.  out: (acc (n, 3), pot, work) to add the accelerations and work to and set the
        potentials of the walked particles in (tree_gravity's `out`), instead of new arrays."""
        from treesph.gravity.walk import cell_support_max, group_parameters, mark_walks, tree_gravity

        comm = self.comm
        eps = validate.per_particle(softening, self.n, "softening", minimum=0.0) if self.n else np.zeros(0)
        support = SPLINE_SUPPORT_PER_EPS * eps
        del eps
        tol = 0.0
        ref = None
        if criterion == "sw":
            if tolerance is None:
                raise ValueError("criterion='sw' needs tolerance=")
            tol = float(tolerance)
            if relative:
                if reference_acceleration is None:
                    ref3, _ = self.gravity(theta=0.7, softening=softening, criterion="bh", G=G)
                else:
                    ref3 = np.asarray(reference_acceleration, dtype=np.float64)
                ref = np.ascontiguousarray(ref3)
                # only the rows' norms count: (n, 1) magnitudes (the gravity component's |a_grav|) or
                # (n, d) accelerations, padded to 3 columns
                if ref.shape[1] not in (1, 3):
                    ref = np.zeros((self.n, 3))
                    ref[:, :self.dim] = ref3
            theta = 0.0
        self.hot.build_moments()
        local_hmax = cell_support_max(self.hot, support) if self.n else np.zeros(self.hot.n_cells)
        base, own_mask = self._assemble_base(support, local_hmax)
        gstart, gcount, glo, ghi = self.active_groups(active)
        hs, gtol = group_parameters(support if self.n else np.zeros(1), ref, tol, gstart, gcount)
        del ref      # the groups' tolerances carry the reference acceleration from here on
        # locally essential trees: everyone walks everyone else's groups over its own cells
        # every rank's walked groups in one message: box, softening reach and tolerance
        groups, per_rank = mpi.allgather(comm, np.hstack([np.asarray(glo).reshape(-1, 3), np.asarray(ghi).reshape(-1, 3),
                                                          np.asarray(hs, dtype=np.float64).reshape(-1, 1),
                                                          np.asarray(gtol, dtype=np.float64).reshape(-1, 1)]),
                                         with_counts=True)
        all_lo, all_hi = np.ascontiguousarray(groups[:, :3]), np.ascontiguousarray(groups[:, 3:6])
        all_hs, all_tol = np.ascontiguousarray(groups[:, 6]), np.ascontiguousarray(groups[:, 7])
        del groups
        offsets = np.concatenate([[0], np.cumsum(per_rank)])
        base_tree = self._build(base)
        parts_out = []
        for r in range(comm.size):
            if r == comm.rank:
                parts_out.append(None)
                continue
            sl = slice(offsets[r], offsets[r + 1])
            visited, opened = mark_walks(base_tree, all_lo[sl], all_hi[sl], all_hs[sl], all_tol[sl],
                                         base["hmax"], G, theta, criterion)
            parts_out.append(self._essential(base, own_mask, visited, opened, support))
        n_base_cells = base_tree.n_cells
        base_tree = visited = opened = None   # shares the base's cells; the merged tree replaces both
        received = self._send_essential(parts_out)
        del parts_out
        tree, support_all, hmax_all = self._with_essential(base, received, support)
        # only this rank's particles get forces: outputs and the active mask cover just them
        acc, pot, work, (npp, npc, closed) = tree_gravity(tree, support_all, G, theta, criterion, tol, None,
                                                          self.group_size, groups=(gstart, gcount, glo, ghi),
                                                          cell_hmax=hmax_all, group_tolerance=gtol,
                                                          active=active, n_targets=self.n, out=out)
        if closed:
            raise AssertionError(f"rank {comm.rank}: {closed} walk(s) needed cells no rank sent")
        self.stats = {"particle_particle": npp, "particle_cell": npc, "work": work,
                      "essential_cells": tree.n_cells - n_base_cells,
                      "essential_particles": len(support_all) - self.n}
        return acc[:, :self.dim], pot

    #: the cell moments a step's walk needs afresh (the particles drifted); the rest of a cell --
    #: key, particle count, children -- stays as built until the next tree build
    MOMENT_FIELDS = (("lo", 3), ("hi", 3), ("mass", 1), ("com", 3), ("quad", 6), ("bmax", 1), ("b2", 1),
                     ("b3", 1), ("b4", 1), ("delta", 1), ("hmax", 1))

    def _base_plan(self):
        """What the base tree's cells are, fixed from one tree build to the next (the walks refit
        the moments, not the structure): worked out at the first gravity evaluation after a build
        and kept, so a step with few active particles does not pay the searches and the sorts
        over all cells again."""
        plan = getattr(self, "_plan", None)
        if plan is not None:
            return plan
        comm = self.comm
        hot = self.hot
        top_keys = self.top.top_keys
        ntop = top_keys.size
        nch = 1 << self.dim
        below_keys, _, _ = self.top.below_top
        idx = hot.find(below_keys)
        mine = idx >= 0
        below_idx = idx[mine]
        below = {"key": mpi.allgather(comm, hot.cell_key[below_idx]),
                 "childmask": mpi.allgather(comm, hot.cell_childmask[below_idx])}
        order = np.argsort(below["key"])
        nb = order.size
        childmask = np.zeros(ntop, dtype=np.uint8)
        if ntop:
            childmask = ((self.top.child_counts > 0) * (1 << np.arange(nch))[None, :]).sum(axis=1).astype(np.uint8)
        keys = np.concatenate([top_keys, below["key"][order]])
        count = np.zeros(ntop + nb, dtype=np.int64)       # the other ranks' cells: closed, no particles here
        if ntop:
            count[:ntop] = self.top.child_counts.sum(axis=1)
        own_below = np.isin(keys, below_keys[mine])
        own_idx = np.flatnonzero(own_below)
        start = np.zeros(ntop + nb, dtype=np.int64)
        lidx = hot.find(keys[own_idx])
        start[own_idx] = hot.cell_start[lidx]
        count[own_idx] = hot.cell_count[lidx]
        closed = np.ones(ntop + nb, dtype=np.uint8)
        closed[:ntop] = 0
        closed[own_idx] = 0
        local = np.flatnonzero(~np.isin(hot.cell_key, np.concatenate([top_keys, below_keys[mine]])))
        plan = {"ntop": ntop, "nb": nb, "below_idx": below_idx, "order": order,
                "top_childmask": childmask, "below_childmask": below["childmask"][order],
                "key": keys, "start": start, "count": count, "closed": closed, "local": local,
                "own": np.concatenate([own_below, np.ones(local.size, dtype=bool)])}
        if ntop:
            plan["key_range"] = cell_key_range(top_keys, self.dim)
        # what the merge with the essential cells reads of the base at every evaluation: the base's
        # keys in merge order's terms (first full-depth key, level), and its other ranks' cells
        # (the only ones a received cell can replace: the others' below-top placeholders)
        all_keys = np.concatenate([keys, hot.cell_key[local]])
        plan["first_key"], _ = cell_key_range(all_keys, self.dim)
        plan["level"] = key_levels(all_keys, self.dim)
        plan["placeholders"] = ntop + np.flatnonzero(~plan["own"][ntop:ntop + nb])
        self._plan = plan
        return plan

    def _assemble_base(self, support, local_hmax):
        """The global top (moments computed identically on every rank) + every cell just below
        the top (this rank's with their subtrees from the local tree, the others' closed)."""
        comm = self.comm
        hot = self.hot
        plan = self._base_plan()
        ntop, nb = plan["ntop"], plan["nb"]
        # the cells just below the top: each owner packs its own moments, all of them in one message
        mine = self._pack(plan["below_idx"], local_hmax)
        packed = np.hstack([mine[name].reshape(len(plan["below_idx"]), width) for name, width in self.MOMENT_FIELDS])
        gathered = mpi.allgather(comm, packed)[plan["order"]]
        del packed, mine
        # the top: boxes, softening and multipoles pulled from the children, in the serial order
        cells = {"key": plan["key"], "start": np.zeros(ntop + nb, dtype=np.int64),
                 "count": np.zeros(ntop + nb, dtype=np.int64),
                 "childmask": np.concatenate([plan["top_childmask"], plan["below_childmask"]])}
        column = 0
        for name, width in self.MOMENT_FIELDS:
            below = gathered[:, column:column + width] if width > 1 else gathered[:, column]
            cells[name] = np.concatenate([np.zeros((ntop,) + below.shape[1:]), below])
            column += width
        del gathered, below
        given = np.concatenate([np.zeros(ntop, dtype=np.uint8), np.ones(nb, dtype=np.uint8)])
        top_tree = HashedOctTree.assemble(self.dim, self.root_lo, self.root_size, self.box3, np.zeros((0, 3)),
                                          np.zeros(0), cells, given, given)
        base = {"key": plan["key"], "start": plan["start"], "count": plan["count"],
                "childmask": cells["childmask"], "lo": top_tree.cell_lo.copy(), "hi": top_tree.cell_hi.copy(),
                "hmax": top_tree.cell_hmax.copy(), "mass": top_tree.cell_mass.copy(),
                "com": top_tree.cell_com.copy(), "quad": top_tree.cell_quad.copy(),
                "bmax": top_tree.cell_bmax.copy(), "b2": top_tree.cell_b2.copy(), "b3": top_tree.cell_b3.copy(),
                "b4": top_tree.cell_b4.copy(),
                "delta": top_tree.cell_delta.copy()}
        if ntop:
            # bmax, B3, B4 of top cells: exact sums over their particles, rank after rank in key order
            lo_key, hi_key = plan["key_range"]
            moments = np.zeros((ntop, 4))
            if comm.rank > 0:
                comm.Recv(moments, source=comm.rank - 1, tag=71)
            if self.n:
                s = np.searchsorted(self.keys, lo_key, side="left")
                e = np.searchsorted(self.keys, hi_key, side="right")
                bmax, b2, b3, b4 = (moments[:, k].copy() for k in range(4))
                hot.partial_range_moments(s, e, base["com"][:ntop], bmax, b2, b3, b4)
                moments = np.ascontiguousarray(np.stack([bmax, b2, b3, b4], axis=1))
            if comm.rank < comm.size - 1:
                comm.Send(moments, dest=comm.rank + 1, tag=71)
            comm.Bcast(moments, root=comm.size - 1)
            base["bmax"][:ntop], base["b2"][:ntop], base["b3"][:ntop], base["b4"][:ntop] = moments.T
        # this rank's cells below the top: their subtrees from the local tree
        sub = self._pack(plan["local"], local_hmax, with_start=True)
        for k in base:
            # field by field, each part freed as it is appended: one copy of the cells at a time
            base[k] = np.concatenate([base[k], sub.pop(k)])
        base["closed"] = np.concatenate([plan["closed"], np.zeros(plan["local"].size, dtype=np.uint8)])
        return base, plan["own"]

    def _pack(self, idx, local_hmax, with_start=False):
        hot = self.hot
        out = {"key": hot.cell_key[idx], "count": hot.cell_count[idx], "childmask": hot.cell_childmask[idx],
               "lo": hot.cell_lo[idx], "hi": hot.cell_hi[idx], "mass": hot.cell_mass[idx],
               "com": hot.cell_com[idx], "quad": hot.cell_quad[idx], "bmax": hot.cell_bmax[idx],
               "b2": hot.cell_b2[idx], "b3": hot.cell_b3[idx], "b4": hot.cell_b4[idx],
               "delta": hot.cell_delta[idx],
               "hmax": local_hmax[idx]}
        if with_start:
            out["start"] = hot.cell_start[idx]
        return out

    def _build(self, cells, pos3=None, mass=None):
        pos3 = self.pos3 if pos3 is None else pos3
        mass = self.mass if mass is None else mass
        n = len(cells["key"])
        return HashedOctTree.assemble(self.dim, self.root_lo, self.root_size, self.box3, pos3, mass,
                                      cells, np.ones(n, dtype=np.uint8), cells["closed"])

    def _essential(self, base, own, visited, opened, support):
        """What another rank's walks need of this rank's cells: the visited ones (closed unless some
        walk opened them) and the particles of the leaves they opened."""
        send = np.flatnonzero(visited.astype(bool) & own)
        out = {k: base[k][send] for k in CELL_FIELDS}
        is_leaf = base["childmask"][send] == 0
        open_leaf = opened[send].astype(bool) & is_leaf
        out["childmask"] = np.where(opened[send].astype(bool), base["childmask"][send], 0).astype(np.uint8)
        out["closed"] = (~opened[send].astype(bool)).astype(np.uint8)
        starts = base["start"][send]
        counts = np.where(open_leaf, base["count"][send], 0)
        pidx = np.concatenate([np.arange(s, s + c) for s, c in zip(starts[open_leaf], counts[open_leaf])]) \
            if open_leaf.any() else np.zeros(0, dtype=np.int64)
        out["pcount"] = counts
        out["count"] = base["count"][send]
        particles = {"pos": self.pos3[pidx], "mass": self.mass[pidx], "support": support[pidx]}
        return out, particles

    def _send_essential(self, parts):
        comm = self.comm
        keys = list(CELL_FIELDS) + ["closed", "pcount"]
        # every field of the cells in one message per rank pair, then every field of the particles
        cells = {name: [parts[r][0][name] if parts[r] is not None else _empty_like_field(name)
                        for r in range(comm.size)] for name in keys}
        particles = {name: [parts[r][1][name] if parts[r] is not None else
                            (np.zeros((0, 3)) if name == "pos" else np.zeros(0)) for r in range(comm.size)]
                     for name in ("pos", "mass", "support")}
        received = []
        for group in (cells, particles):
            counts = [len(c) for c in next(iter(group.values()))]
            packed = {name: np.concatenate(chunks) for name, chunks in group.items()}
            received.append(mpi.alltoallv_fields(comm, packed, counts))
        return received[0], received[1]

    def _with_essential(self, base, received, support):
        """The merged tree: the base's cells with the received ones in place of their closed
        placeholders.  Consumes `base` (its fields go as the merged ones are made)."""
        cells, particles = received
        n0 = self.n
        # leaves that came with particles point into the appended particle block
        pstart = n0 + np.concatenate([[0], np.cumsum(cells["pcount"])[:-1]]) if len(cells["pcount"]) else \
            np.zeros(0, dtype=np.int64)
        incoming = {k: cells[k] for k in CELL_FIELDS}
        incoming["start"] = pstart.astype(np.int64)
        incoming["closed"] = cells["closed"]
        # a received cell replaces the closed placeholder of the same key in the base (another
        # rank's cell below the top: the only base cells another rank sends)
        plan = self._base_plan()
        keep = np.ones(len(base["key"]), dtype=bool)
        slots = plan["placeholders"]
        keep[slots[np.isin(base["key"][slots], incoming["key"])]] = False
        # the root first and every parent before its children: sort by (first key, level), the
        # base's own worked out once per tree build
        first_key, _ = cell_key_range(incoming["key"], self.dim)
        lo = np.concatenate([plan["first_key"][keep], first_key])
        level = np.concatenate([plan["level"][keep], key_levels(incoming["key"], self.dim)])
        order = np.lexsort((level, lo))
        del lo, level, first_key
        # field by field, each base field freed once merged: the cells are held once, not three times
        merged = {}
        for k in list(CELL_FIELDS) + ["start", "closed"]:
            merged[k] = np.concatenate([base.pop(k)[keep], incoming.pop(k)])[order]
        base.clear()
        pos3 = np.concatenate([self.pos3, particles["pos"]])
        mass = np.concatenate([self.mass, particles["mass"]])
        support_all = np.concatenate([support, particles["support"]])
        tree = self._build(merged, pos3, mass)
        return tree, support_all, merged["hmax"]

    # -- neighbours ------------------------------------------------------------------------
    def neighbors(self, radius, mode="gather"):
        """Neighbour lists of this rank's particles: CSR offsets and the neighbours' IDs.

        Halo particles within reach of this rank's groups come from the other
        ranks (symmetric mode: those whose own radius reaches in too); the
        search then runs over local plus halo particles."""
        from treesph.tree.neighbors import neighbor_search

        radius = validate.per_particle(radius, self.n, "radius", strictly_positive=True) if self.n else np.zeros(0)
        symmetric = mode == "symmetric"
        halo = self.halo(radius, symmetric)
        pos3 = np.concatenate([self.pos3, halo["pos3"]])
        r_all = np.concatenate([radius, halo["radius"]])
        ids_all = np.concatenate([self.ids, halo["ids"]])
        if len(pos3) == 0:
            return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        hot = HashedOctTree(pos3, np.ones(len(pos3)), self.dim, self.root_lo, self.root_size, self.box3,
                            self.leaf_size, tiebreak=ids_all)
        active = np.zeros(len(pos3), dtype=np.uint8)
        active[:self.n] = 1
        # rows in this rank's order (halo rows empty), indices into local + halo
        offsets, index, _ = neighbor_search(hot, r_all[hot.order], symmetric, DEFAULT_NEIGHBOR_GROUP, True,
                                            active[hot.order])
        return offsets[:self.n + 1].copy(), ids_all[index]

    def halo(self, radius, symmetric):
        """The other ranks' particles within reach of this rank's groups (positions, radius, ids, rank, index)."""
        from treesph.tree.neighbors import particles_near_boxes

        comm = self.comm
        gstart, gcount, glo, ghi = self.groups
        reach = np.maximum.reduceat(radius, gstart) if len(gstart) else np.zeros(0)
        all_lo = mpi.allgather(comm, glo)
        all_hi = mpi.allgather(comm, ghi)
        all_reach = mpi.allgather(comm, reach)
        per_rank = np.array(comm.allgather(len(gstart)), dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(per_rank)])
        send_idx, dest = [], []
        for r in range(comm.size):
            if r == comm.rank or self.n == 0:
                continue
            sl = slice(offsets[r], offsets[r + 1])
            if offsets[r + 1] == offsets[r]:
                continue
            mask = particles_near_boxes(self.hot, radius, all_lo[sl], all_hi[sl], all_reach[sl], symmetric)
            sel = np.flatnonzero(mask)
            send_idx.append(sel)
            dest.append(np.full(sel.size, r))
        send_idx = np.concatenate(send_idx) if send_idx else np.zeros(0, dtype=np.int64)
        dest = np.concatenate(dest) if dest else np.zeros(0, dtype=np.int64)
        out = mpi.exchange_fields(comm, {"pos3": self.pos3[send_idx], "radius": radius[send_idx],
                                         "ids": self.ids[send_idx], "index": send_idx,
                                         "rank": np.full(send_idx.size, comm.rank)}, dest)
        return out


#: the balancing weight's slot among the fields that travel with the particles
BALANCE = "_balance_weight"


def _empty_like_field(name):
    shapes = {"lo": (0, 3), "hi": (0, 3), "com": (0, 3), "quad": (0, 6)}
    dtypes = {"key": np.uint64, "count": np.int64, "childmask": np.uint8, "closed": np.uint8, "pcount": np.int64}
    return np.zeros(shapes.get(name, (0,)), dtype=dtypes.get(name, np.float64))


def _max_op():
    from mpi4py import MPI

    return MPI.MAX
