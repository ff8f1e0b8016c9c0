"""Self-gravity as a component of the step loop, its solver chosen once, when the run is built.

`physics.gravity` and the communicator pick one of

* `DirectGravity`      direct summation (one rank), the reference;
* `TreeGravity`        the multipole walk over this rank's tree (walk.pyx);
* `DistributedGravity` the same walk over a locally essential tree (MPI,
                       `treesph/parallel/tree.py`; forces equal the serial ones);
* `MeshGravity`        periodic boxes: TreePM or PM (`periodic.py`), 1D sheets;
                       the solver (its mesh, Green's function settings) is built
                       once and reused by every force evaluation.

Each adds -grad(phi) of the active particles to their acceleration (to
`acc_grav` in comoving runs, which kick gravity by int dt / a) and stores phi
(the potential energy is 1/2 sum m phi).  The Salmon-Warren criterion's
relative tolerance refers to each particle's last *self-gravity* acceleration
|a_grav| (GADGET-2's OldAcc), kept in the particle field `acc_grav_norm`, not to
its total acceleration: in a star in hydrostatic equilibrium pressure cancels
gravity, and the relaxed 2e4-particle star's total is 0.55% of its gravity (median),
so a tolerance relative to it opened 6x as many cells (11,900 interactions per
particle against 2,000, p99 force error 2e-5 against 1.1e-3 for tolerance 1e-3).
"""
import numpy as np

from treesph.schema import SceneError
from treesph.tree.api import DEFAULT_GRAVITY_GROUP, SPLINE_SUPPORT_PER_EPS


def make_gravity(scene, timeline, comm, dim, periods):
    """The gravity component of a scene, or None when physics.gravity = 'none'."""
    kind = scene["physics"]["gravity"]
    if kind == "none":
        return None
    if kind in ("pm", "treepm"):
        return MeshGravity(scene, timeline, comm, dim, periods)
    if kind == "direct":
        if comm.parallel:
            raise SceneError("physics.gravity = 'direct' runs on one rank only; use 'tree' under MPI")
        return DirectGravity(scene, timeline)
    return DistributedGravity(scene, timeline) if comm.parallel else TreeGravity(scene, timeline)


class SelfGravity:
    """What every solver shares: settings, the relative tolerance's scale, energy and potential."""

    timing = "gravity"

    def __init__(self, scene, timeline):
        self.settings = scene["gravity"]
        self.split = timeline.cosmological    # comoving: gravity kicks separately (acc_grav)
        #: the relative Salmon-Warren criterion of a tree walk keeps each particle's last |a_grav|
        #: (8 B/particle; direct summation and a mesh alone have no tolerance)
        self.relative = self.settings["criterion"] == "sw" and self.walks
        #: whether every particle has an |a_grav| yet (a fresh run: after its first evaluation)
        self.scale_ready = False

    #: whether the solver walks a tree (with an opening criterion)
    walks = True

    @property
    def snapshot_datasets_all_types(self):
        """The snapshot datasets self-gravity owns, for every particle type."""
        return ("Potential",) + (("TreesphGravityAccelerationNorm",) if self.relative else ())

    def attach(self, p, restarted=False):
        """The relative criterion's field: a restart's snapshot brings it (TreesphGravityAccelerationNorm),
        so the restarted walk opens what the straight run's opens; a fresh run's first evaluation (of
        every particle) takes its scale from a Barnes-Hut pre-pass.  A restart from a snapshot written
        before the field existed starts from the snapshot's |acc| (the scale those runs used), each row
        replaced by its own |a_grav| at its next evaluation, not from zeros (a group's tolerance is its
        smallest scale: a zero would make its walk a direct sum)."""
        if self.relative:
            have = "acc_grav_norm" in p.names
            p.enable("acc_grav_norm")
            if restarted and not have:
                p.acc_grav_norm[:] = _row_norms(p.acc)
                have = True
            self.scale_ready = have

    def last_accelerations(self, state):
        """The relative Salmon-Warren tolerance's scale, (n, 1): each particle's last |a_grav| (a view,
        no copy), once there are any (None: a Barnes-Hut pre-pass supplies it)."""
        return state.particles.acc_grav_norm[:, None] if self.relative and self.scale_ready else None

    def keep_scale(self, p, active, acc):
        """Record |a_grav| of the evaluated rows (active: (n,) bool, None: all) for the next evaluations'
        relative tolerance; acc (n, 3): a solver's own accelerations, or p.acc right after a walk that
        added straight into it (the simulation runs gravity first, on rows it has just zeroed, so
        those rows are their self-gravity alone)."""
        if self.relative:
            rows = slice(None) if active is None else np.flatnonzero(active)
            p.acc_grav_norm[rows] = _row_norms(acc[rows])
            self.scale_ready = True

    def energy(self, p):
        """The local part of 1/2 sum m phi."""
        return 0.5 * np.sum(p.mass * p.potential)

    def potential(self, p, active):
        return p.potential[active]

    def _add(self, p, active, acc, pot):
        if active.all():
            # every particle (global steps): in place, without the copies a mask index makes
            p.acc += acc
            p.potential[...] = pot
            return
        p.acc[active] += acc[active]
        p.potential[active] = pot[active]


def _row_norms(acc):
    """|a| of every row of an (n, 3) array."""
    return np.sqrt(np.einsum("ij,ij->i", acc, acc))


def _subset(active):
    """The active mask for a walk, or None when every particle is active (the walk then skips the test)."""
    return None if active is None or active.all() else active


class DirectGravity(SelfGravity):
    walks = False

    def compute(self, state, tree, active):
        from treesph.gravity.direct import direct_sum

        g = self.settings
        p = state.particles
        support = np.full(p.n, SPLINE_SUPPORT_PER_EPS * g["softening"])
        targets = np.flatnonzero(active).astype(np.int64)
        acc_t, pot_t = direct_sum(p.pos, p.mass, support, targets, g["G"])
        acc = np.zeros((p.n, 3))
        pot = np.zeros(p.n)
        acc[targets], pot[targets] = acc_t, pot_t
        self._add(p, active, acc, pot)


class TreeGravity(SelfGravity):
    def compute(self, state, tree, active):
        from treesph.gravity.walk import tree_gravity

        g = self.settings
        p = state.particles
        hot = tree.hot
        support = np.full(p.n, SPLINE_SUPPORT_PER_EPS * g["softening"])
        ref = self.last_accelerations(state)
        if self.relative and ref is None:
            ref, _, _, _ = tree_gravity(hot, support, g["G"], 0.7, "bh", 0.0, None, DEFAULT_GRAVITY_GROUP)
        # straight into the particles' arrays (the walk adds acc and work, sets phi of the active)
        tree_gravity(hot, support, g["G"], g["theta"], g["criterion"], g["tolerance"],
                     ref if self.relative else None, DEFAULT_GRAVITY_GROUP,
                     active=_subset(active), out=(p.acc, p.potential, p.work))
        self.keep_scale(p, _subset(active), p.acc)


class DistributedGravity(SelfGravity):
    def compute(self, state, tree, active):
        g = self.settings
        p = state.particles
        ref = self.last_accelerations(state)
        tree.distributed.gravity(theta=g["theta"], softening=g["softening"], criterion=g["criterion"],
                                 tolerance=g["tolerance"], G=g["G"], reference_acceleration=ref,
                                 active=_subset(active), out=(p.acc, p.potential, p.work))
        self.keep_scale(p, _subset(active), p.acc)


class MeshGravity(SelfGravity):
    """Periodic boxes: TreePM (tree + mesh) or PM; 1D: exact sheets."""

    def __init__(self, scene, timeline, comm, dim, periods):
        # only TreePM's short-range part walks a tree (PM and 1D sheets are exact sums)
        self.walks = scene["physics"]["gravity"] == "treepm" and dim > 1
        super().__init__(scene, timeline)
        from treesph.gravity.periodic import PeriodicGravity

        g = self.settings
        G = timeline.units.G if timeline.cosmological else g["G"]
        self.solver = PeriodicGravity(dim, periods, G, g["mesh"] or None, comm, method=scene["physics"]["gravity"],
                                      split_cells=g["split"], cut=g["cut"], criterion=g["criterion"],
                                      theta=g["theta"], tolerance=g["tolerance"], softening=g["softening"],
                                      assignment=g["assignment"], interlace=g["interlace"])

    def compute(self, state, tree, active):
        p = state.particles
        acc, pot = self.solver.accelerations(p.pos, p.mass, active=active, ids=p.ids,
                                             reference=self.last_accelerations(state))
        if self.solver.work is not None:
            p.work += self.solver.work
        self.keep_scale(p, active, acc)
        if self.split:
            p.acc_grav[active] = acc[active]
            p.potential[active] = pot[active]
        else:
            self._add(p, active, acc, pot)

