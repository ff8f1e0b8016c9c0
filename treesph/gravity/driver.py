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
relative tolerance refers to each particle's last acceleration, which
`begin` records before the force evaluation overwrites it.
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
    """What every solver shares: settings, the reference acceleration, energy and potential."""

    timing = "gravity"
    #: the snapshot dataset self-gravity owns, for every particle type
    snapshot_datasets_all_types = ("Potential",)

    def __init__(self, scene, timeline):
        self.settings = scene["gravity"]
        self.split = timeline.cosmological    # comoving: gravity kicks separately (acc_grav)
        self.reference = None

    def begin(self, state, active):
        """Last step's accelerations: the scale of the relative Salmon-Warren tolerance."""
        p = state.particles
        if self.settings["criterion"] != "sw":
            return                              # only the relative criterion reads it (24 B/particle)
        self.reference = p.acc + p.acc_grav if self.split else p.acc.copy()

    def last_accelerations(self, state):
        """The relative Salmon-Warren tolerance's scale: last step's accelerations, once there are any
        (None: the first force evaluation, where a Barnes-Hut pre-pass supplies it)."""
        return self.reference if self.settings["criterion"] == "sw" and state.initialised else None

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


def _subset(active):
    """The active mask for a walk, or None when every particle is active (the walk then skips the test)."""
    return None if active is None or active.all() else active


class DirectGravity(SelfGravity):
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
        if g["criterion"] == "sw" and ref is None:
            ref, _, _, _ = tree_gravity(hot, support, g["G"], 0.7, "bh", 0.0, None, DEFAULT_GRAVITY_GROUP)
        # straight into the particles' arrays (the walk adds acc and work, sets phi of the active)
        tree_gravity(hot, support, g["G"], g["theta"], g["criterion"], g["tolerance"],
                     ref if g["criterion"] == "sw" else None, DEFAULT_GRAVITY_GROUP,
                     active=_subset(active), out=(p.acc, p.potential, p.work))
        self.reference = ref = None           # its memory goes before the next step's peak


class DistributedGravity(SelfGravity):
    def compute(self, state, tree, active):
        g = self.settings
        p = state.particles
        dim = state.dim
        ref = self.last_accelerations(state)
        tree.distributed.gravity(theta=g["theta"], softening=g["softening"], criterion=g["criterion"],
                                 tolerance=g["tolerance"], G=g["G"],
                                 reference_acceleration=None if ref is None else ref[:, :dim],
                                 active=_subset(active), out=(p.acc, p.potential, p.work))
        self.reference = ref = None


class MeshGravity(SelfGravity):
    """Periodic boxes: TreePM (tree + mesh) or PM; 1D: exact sheets."""

    def __init__(self, scene, timeline, comm, dim, periods):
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
        previous = p.acc_grav if self.split else self.reference
        acc, pot = self.solver.accelerations(p.pos, p.mass, active=active, ids=p.ids,
                                             reference=previous if state.initialised else None)
        self.reference = previous = None
        if self.solver.work is not None:
            p.work += self.solver.work
        if self.split:
            p.acc_grav[active] = acc[active]
            p.potential[active] = pot[active]
        else:
            self._add(p, active, acc, pot)

