"""The tree of each force evaluation: when to rebuild it and when to refit the old one.

A rebuild sorts the particles by key again (and, under MPI, moves them to
their domains: `treesph/parallel/tree.py`); a refit keeps the cells and the
order and recomputes the boxes (and moments, when gravity asks) of the
drifted particles, which is enough while few particles move.  The run
rebuilds when at least REBUILD_ACTIVE_FRACTION of the particles are active
or REBUILD_AFTER_STEPS steps have passed since the last build.  Which tree
(a local one, or the distributed one) is chosen once, from the communicator.
"""
import numpy as np

from treesph.tree.api import DEFAULT_LEAF_SIZE, _root_box
from treesph.tree.hot import HashedOctTree

#: rebuild the tree (new keys, new order) when this fraction of particles is active,
#: or after this many steps; in between, refit the boxes and moments of the old one
REBUILD_ACTIVE_FRACTION = 0.05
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
        self.built_at_step = -1
        if comm.parallel:
            from treesph.parallel.decomposition import Domains

            self.domains = Domains(comm.size)

    def invalidate(self):
        """The particle set changed (accretion): rebuild next time."""
        self.hot = None

    def update(self, state, active_fraction):
        """Rebuild or refit the tree for this step; True if rebuilt (particles then reordered,
        and under MPI moved between ranks)."""
        p = state.particles
        if (self.hot is not None and active_fraction < REBUILD_ACTIVE_FRACTION
                and state.step_number - self.built_at_step < REBUILD_AFTER_STEPS):
            self.hot.refit(p.pos)
            if self.distributed is not None:
                self.distributed.moved(p.pos)
            return False
        self.built_at_step = state.step_number
        pos = p.pos[:, :self.dim]
        if self.comm.parallel:
            self._build_distributed(p, pos)
            return True
        lo, size = _root_box(pos, self.periods)
        tree = HashedOctTree(p.pos, p.mass, self.dim, lo, size, self.box3, DEFAULT_LEAF_SIZE, tiebreak=p.ids)
        order = tree.order
        if not np.array_equal(order, np.arange(p.n)):
            p.reorder(order)
        self.hot = tree
        return True

    def _build_distributed(self, p, pos):
        from treesph.parallel.tree import DistributedTree
        from treesph.particles import ParticleSet

        periods = np.where(np.isfinite(self.periods), self.periods, np.inf)
        dtree = DistributedTree(self.comm.raw, pos, p.mass, p.ids, box=list(periods), leaf_size=DEFAULT_LEAF_SIZE,
                                fields=p.fields(), work=p.work, domains=self.domains)
        fields = dict(dtree.fields)
        fields["pos"] = dtree.pos3
        p.replace(ParticleSet.from_fields(fields, self.dim))
        self.distributed = dtree
        self.hot = dtree.hot
