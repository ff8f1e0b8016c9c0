"""The tree of each force evaluation: when to rebuild it and when to refit the old one.

A rebuild sorts the particles by key again (and, under MPI, moves them to
their domains: `treesph/parallel/tree.py`); a refit keeps the cells and the
order and recomputes the boxes (and moments, when gravity asks) of the
drifted particles, which is enough while few particles move.  The run
rebuilds when at least REBUILD_ACTIVE_FRACTION of the particles are active
or REBUILD_AFTER_STEPS steps have passed since the last build, and at the
first step after every output: a restart from that output (which has no tree)
then builds the tree the straight run builds, so restarts are exact at any
size.  Which tree (a local one, or the distributed one) is chosen once, from
the communicator; under MPI the domains' split keys and the particles' work
go into every snapshot, so a restart on the same ranks decomposes alike.
"""
import numpy as np

from treesph.tree.api import DEFAULT_LEAF_SIZE, _root_box
from treesph.tree.hot import HashedOctTree

#: rebuild the tree (new keys, new order) when this fraction of particles is active,
#: or after this many steps; in between, refit the boxes and moments of the old one
#: (0.25, not 0.05: on Sedov 3D 48^3 with individual steps a rebuild costs ~13 refits, and
#: 0.05 rebuilt on 114 of 414 steps for no gain in the neighbour search or the walk -- tree time
#: 4.5 s -> 2.4 s serial, 4.7 s -> 2.2 s per rank on 2, hydro unchanged; Sedov with gravity
#: 32^3: gravity 2.4 s -> 2.1 s)
REBUILD_ACTIVE_FRACTION = 0.25
REBUILD_AFTER_STEPS = 16


class TreeBuilder:
    """The tree of the current step: `hot` (this rank's HashedOctTree) and, under MPI,
    `distributed` (the DistributedTree the gravity walk and the halos use)."""

    def __init__(self, comm, dim, periods, box3):
        self.comm = comm
        self.dim = dim
        self.periods = periods
        self.box3 = box3
        self.hot = None
        self.distributed = None
        self.stale = True
        self.built_at_step = -1
        #: how many times the tree was built (a new particle set or order each time): the same on every rank
        self.builds = 0
        if comm.parallel:
            from treesph.parallel.decomposition import Domains

            self.domains = Domains(comm.size)

    def invalidate(self):
        """The particle set changed (accretion), or an output was written: rebuild next time (the old
        tree stays readable until then)."""
        self.stale = True

    def snapshot_header(self, checkpoint=False):
        """What a restart needs to continue as this run would: under MPI the domains' split keys; in a
        serial checkpoint between outputs, the current tree's root box and build step (its particles'
        build-time keys go in the TreesphTreeKey dataset), so the restart refits the same tree."""
        out = {}
        if self.comm.parallel and self.domains.split_keys is not None:
            out["split_keys"] = np.asarray(self.domains.split_keys, dtype=np.uint64)
        if checkpoint and not self.comm.parallel and not self.stale and self.hot is not None:
            out.update(tree_root_lo=self.root_lo, tree_root_size=self.root_size, tree_built_at=self.built_at_step)
        return out

    def build_keys(self):
        """Each particle's key at the tree's last build (a checkpoint's TreesphTreeKey)."""
        return self.hot.keys

    def restore(self, snapshot, state):
        h = snapshot.header
        keys = h.get("treesph_split_keys")
        if self.comm.parallel and keys is not None and len(keys) == self.comm.size - 1:
            self.domains.split_keys = np.asarray(keys, dtype=np.uint64)
        if not self.comm.parallel and "treesph_tree_root_lo" in h and "TreesphTreeKey" in snapshot.datasets[0]:
            # the tree the run was refitting: the cells of its build-time keys, the particles in its order
            p = state.particles
            by_id = np.argsort(np.asarray(snapshot.raw["ParticleIDs"]), kind="stable")
            position = np.searchsorted(np.asarray(snapshot.raw["ParticleIDs"])[by_id], p.ids)
            build_keys = np.asarray(snapshot.raw["TreesphTreeKey"])[by_id][position]
            self.root_lo = np.asarray(h["treesph_tree_root_lo"], dtype=np.float64)
            self.root_size = np.asarray(h["treesph_tree_root_size"], dtype=np.float64)
            tree = HashedOctTree(p.pos, p.mass, self.dim, self.root_lo, self.root_size, self.box3, DEFAULT_LEAF_SIZE,
                                 tiebreak=p.ids, keys=build_keys)
            self._adopt(p, tree)
            self.hot = tree
            self.built_at_step = int(h["treesph_tree_built_at"])
            self.stale = False
        state.particles.disable("tree_key")

    @staticmethod
    def _adopt(p, tree):
        """Put the particles in the new tree's key order, taking its permuted positions and masses as
        theirs, and let the tree share them: one copy of each instead of two (32 B/particle)."""
        if not np.array_equal(tree.order, np.arange(p.n)):
            p.reorder(tree.order, permuted={"pos": tree.pos, "mass": tree.mass})
        tree.adopt(p.pos, p.mass)

    def share(self, p):
        """The particles' positions or masses moved to new arrays with the same values (the SPH
        halo gave them room for ghost rows): the trees read those from now on, and the old arrays go."""
        self.hot.adopt(p.pos, p.mass)
        if self.distributed is not None:
            self.distributed.mass = p.mass
            self.distributed.moved(p.pos)

    def update(self, state, active_fraction):
        """Rebuild or refit the tree for this step; True if rebuilt (particles then reordered,
        and under MPI moved between ranks)."""
        p = state.particles
        if (not self.stale and active_fraction < REBUILD_ACTIVE_FRACTION
                and state.step_number - self.built_at_step < REBUILD_AFTER_STEPS):
            self.hot.refit(p.pos)
            if self.distributed is not None:
                self.distributed.moved(p.pos)
            return False
        self.built_at_step = state.step_number
        self.builds += 1
        self.stale = False
        if self.comm.parallel:
            # the old tree goes first: its cells and copies would otherwise add to the build's peak
            self.distributed = self.hot = None
            self._build_distributed(p)
            return True
        pos = p.pos[:, :self.dim]
        self.hot = None                # the old tree's cells go before the new tree's are made
        lo, size = _root_box(pos, self.periods)
        self.root_lo, self.root_size = lo, size
        tree = HashedOctTree(p.pos, p.mass, self.dim, lo, size, self.box3, DEFAULT_LEAF_SIZE, tiebreak=p.ids)
        self._adopt(p, tree)
        self.hot = tree
        return True

    def _build_distributed(self, p):
        from treesph.parallel.tree import DistributedTree
        from treesph.particles import ParticleSet

        periods = np.where(np.isfinite(self.periods), self.periods, np.inf)
        # balance the work of the whole step hierarchy, not of one step: a particle in bin b is
        # evaluated 2^b times per longest step (the weighting of GADGET-2's domain decomposition);
        # with global steps every weight is the same power of two, so the split is unchanged
        weight = np.ldexp(p.work, p.bin.astype(np.int64))
        # the particles hand their arrays over: each old field goes as soon as its moved copy exists
        # (a rebuild then holds one field twice, not the whole set: ~250 B/particle less at its peak)
        dtree = DistributedTree(self.comm.raw, None, None, None, box=list(periods), leaf_size=DEFAULT_LEAF_SIZE,
                                fields=p.release(), work=weight, domains=self.domains, consume=True, dim=self.dim)
        fields = dtree.fields
        fields["pos"] = dtree.pos3
        dtree.fields = None        # the particle set holds the arrays now; nothing else may keep old ones alive
        p.replace(ParticleSet.from_fields(fields, self.dim, adopt=True))
        del fields
        self.distributed = dtree
        self.hot = dtree.hot
