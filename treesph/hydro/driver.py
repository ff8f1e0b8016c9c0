"""The hydrodynamics component: a scheme (SPH, ASPH, tensor SPH) run over one rank or many.

The scheme (`scheme.py`, `anisotropic.py`) supplies physics only: the density
pass with its smoothing-length iteration, the force pass, the Courant step
and the end-of-step updates (switches, kernel shapes).  The driver runs them
over a *neighbourhood*, the particles whose kernels can reach this rank's:

* `LocalNeighbourhood` (one rank): the rank's own particles and tree, nothing
  copied;
* `HaloNeighbourhood` (MPI): the rank's particles plus halo copies of the
  other ranks' within reach (`treesph/parallel/halos.py`), written into spare
  rows after the rank's own in the particles' arrays, with a tree of the
  ghosts alone beside the rank's (`HaloTrees`); the loops write the results
  into the particles themselves, and the limiter exchanges time bins over the
  same halo.

The driver's loop is the same for both -- a serial run is the parallel one
with zero ghosts -- and the neighbourhood is chosen once, when the driver is
built.
"""
from types import SimpleNamespace

import numpy as np

from treesph.particles import GAS
from treesph.tree.api import DEFAULT_LEAF_SIZE
from treesph.tree.hot import HashedOctTree

#: the PartType0 datasets the hydrodynamics owns in a snapshot (all schemes; names and fields in
#: treesph/io/snapshot.py's DATASETS)
SNAPSHOT_DATASETS = ("InternalEnergy", "Density", "Pressure", "SmoothingLengthH", "InternalEnergyRate", "GradHTerm",
                     "SoundSpeed", "VelocityDivergence", "ViscosityAlpha", "SignalVelocity", "NumberOfNeighbours")
#: what ASPH and tensor SPH add (the metric and the velocity gradient the suppressed viscosity reads)
ANISOTROPIC_SNAPSHOT_DATASETS = ("SmoothingMetric", "VelocityGradient")

def make_scheme(scene, box3):
    physics = scene["physics"]["hydro"]
    if physics == "sph":
        from treesph.hydro.scheme import SPHScheme

        return SPHScheme(scene, box3)
    from treesph.hydro.anisotropic import ASPHScheme

    return ASPHScheme(scene, box3, physics)


class HydroDriver:
    """`physics.hydro = "sph" | "asph" | "tensor"` as a component of the step loop."""

    timing = "hydro"

    def __init__(self, scene, box3, comm, dim):
        self.scheme = make_scheme(scene, box3)
        self.comm = comm
        self.dim = dim
        self.box3 = box3
        self.neighbourhood = HaloNeighbourhood(comm, dim, box3) if comm.parallel else LocalNeighbourhood()
        self.snapshot_datasets = (SNAPSHOT_DATASETS + (ANISOTROPIC_SNAPSHOT_DATASETS if self.scheme.name != "sph"
                                                       else ()) + self.scheme.snapshot_datasets)

    # -- what the integrator and the output read -------------------------------------------
    @property
    def support(self):
        """Kernel support in units of h (snapshots store the support radius)."""
        return self.scheme.support

    @property
    def fixed_entropy(self):
        return self.scheme.fixed_entropy

    @fixed_entropy.setter
    def fixed_entropy(self, value):
        self.scheme.fixed_entropy = value

    @property
    def has_lists(self):
        """Whether the last force evaluation left neighbour lists, kept or to be searched again
        (the limiter needs them)."""
        return self.scheme.has_lists

    def attach(self, p):
        """Switch on the optional particle fields the scheme needs (ASPH: the kernel shapes)."""
        self.scheme.attach(p)

    def initialise(self, p):
        """Viscosity coefficients and the equation of state at t = 0."""
        self.scheme.initialise(p)

    def start(self, state, restarted):
        """Before the first step: a fresh run initialises (a restart has its snapshot's state)."""
        if not restarted:
            self.initialise(state.particles)

    def update_eos(self, p, mask):
        self.scheme.update_eos(p, mask)

    def after_drift(self, state, active):
        """Pressure and sound speed of the inactive particles at their predicted rho and u (the
        active get theirs after the density pass)."""
        self.scheme.update_eos_inactive(state.particles, active)

    def invalidate(self):
        """The particle set changed (accretion): no lists until the next force evaluation."""
        self.scheme.release_lists()

    # -- the force evaluation ---------------------------------------------------------------
    def compute(self, state, tree, active):
        """Density, pressure and forces of the active gas particles (collective under MPI)."""
        p = state.particles
        scheme = self.scheme
        gas = p.ptype == GAS
        hydro_active = active & gas
        scheme.scale_factor = state.scale_factor
        scheme.hubble = state.hubble
        scheme.candidates = None if gas.all() else gas.view(np.uint8)
        nb = self.neighbourhood
        nb.begin(p, tree)
        act = hydro_active.view(np.uint8)
        list_radius = scheme.list_radius(p)
        converged = np.zeros(p.n, dtype=np.uint8)
        for attempt in range(20):
            view, view_tree, view_act, radius, conv = nb.density_view(p, scheme, hydro_active, list_radius,
                                                                      converged)
            need = scheme.density(view, view_tree, view_act, radius, conv)
            converged = conv[:p.n]     # the loops wrote into the particles' own rows (MPI: ghosts after them)
            if int(self.comm.allreduce(int(need))) == 0:
                break
            # h outgrew the lists of some particles (or needs more iterations): longer
            # lists for those, then iterate them again from where they stopped
            scheme.grow_lists(p, act, list_radius, converged)
            view = view_tree = view_act = radius = conv = None     # not alive while the next view is made
            scheme.release_search()
        else:
            scheme.not_converged(p, act, converged)
        scheme.finish_density(p, hydro_active)
        if scheme.needs_step_lengths:
            scheme.update_switches(p, hydro_active, self._step_lengths(state, hydro_active))
        # the density pass's tree goes before the force pass (MPI: the force pass reuses the density
        # pass's ghost rows, refreshing what that pass changed)
        del view, view_tree, view_act, radius, conv
        view, view_act = nb.force_view(p, scheme, hydro_active)
        scheme.forces(view, view_act)
        p.work[hydro_active] += p.neighbours[hydro_active]
        self.comm.raise_if_any(scheme.support_problem(p, hydro_active))
        if scheme.fixed_entropy:
            p.du_dt[hydro_active] = 0.0

    @staticmethod
    def _step_lengths(state, active):
        """The physical length of the steps ending now (0 at the start, before any step)."""
        p = state.particles
        tau_b, tau_e = state.clock.tau(p.t_begin[active]), state.clock.tau(p.t_end[active])
        return np.asarray(state.clock.timeline.kick_hydro(tau_b, tau_e), dtype=np.float64)

    def timestep(self, state, active):
        """The Courant and flow-time limits of the active gas particles (inf for the others)."""
        p = state.particles
        dt = np.full(int(active.sum()), np.inf)
        gas = p.ptype[active] == GAS
        dt[gas] = self.scheme.timestep(p, active)[gas]
        return dt

    def limit_bins(self, active, bins):
        """Saitoh & Makino's limiter on the new bins of the active particles (in place); returns the
        bins each inactive particle must be woken to (-1: none)."""
        return self.neighbourhood.limit(active, bins, self.scheme, self.comm)

    def bins_assigned(self):
        """The step's bins are set (the limiter, if any, has run): what only it needed goes."""
        self.scheme.release_search()
        self.neighbourhood.release(self.scheme)

    def end_step(self, state, active, t_begin, t_end):
        """Switches and kernel shapes of the particles whose steps ended (t_begin, t_end in ticks)."""
        timeline = state.clock.timeline
        tau_b, tau_e = state.clock.tau(t_begin), state.clock.tau(t_end)
        dt = timeline.kick_hydro(tau_b, tau_e)  # physical time of the step
        drift = timeline.drift(tau_b, tau_e) if timeline.cosmological else tau_e - tau_b
        self.scheme.end_step(state.particles, active, dt, drift)

    @property
    def timings(self):
        """Seconds in the neighbour search, the density pass and the force pass."""
        return self.scheme.timings

    @property
    def offsets(self):
        """The last force evaluation's neighbour lists (CSR, key order), or None."""
        return self.scheme.offsets

    @property
    def index(self):
        return self.scheme.index


class LocalNeighbourhood:
    """One rank: the rank's particles and tree are the whole neighbourhood (no ghosts, no copies)."""

    def begin(self, p, tree):
        self.tree = tree.hot

    def density_view(self, p, scheme, active, list_radius, converged):
        return p, self.tree, active.view(np.uint8), list_radius, converged

    def force_view(self, p, scheme, active):
        return p, active.view(np.uint8)

    def release(self, scheme):
        # the tree may be rebuilt before the next compute: hold no reference to it (the lists
        # index the particles and stay, for analysis of the step)
        self.tree = None

    def limit(self, active, bins, scheme, comm):
        wake = np.empty(len(bins), dtype=np.int16)
        scheme.limit_bins(active.view(np.uint8), bins, wake)
        return wake


#: what the SPH loops read of every particle in a pass (their own and their neighbours'), and what
#: they fill in for the active ones; the scheme adds its own (kernel shapes, switches)
DENSITY_INPUTS = ("pos", "vel", "mass", "h")
DENSITY_OUTPUTS = ("rho", "omega", "div_v", "neighbours")
FORCE_INPUTS = ("pos", "vel", "mass", "h", "rho", "omega", "pressure", "sound_speed", "u", "alpha")
FORCE_OUTPUTS = ("acc", "du_dt", "v_signal")
#: the inputs no pass of a step changes: the force pass reads the ghosts' from the density pass
VIEW_FIXED = ("pos", "vel", "mass")


class HaloTrees:
    """Under MPI, where the SPH loops find neighbours: the rank's own tree over rows 0..n-1 of the
    particles' arrays and a tree of the ghosts, which the halo writes into rows n.. of the same
    arrays (in that tree's key order).  A search lists a row's own neighbours, then its ghosts
    (treesph.tree.neighbors.cross_neighbor_search): no tree over both, no copy of the rank's
    particles."""

    def __init__(self, local, ghosts, n):
        self.local, self.ghosts, self.n = local, ghosts, n

    def search(self, radius, rows, candidates, group_size):
        from treesph.tree.neighbors import cross_neighbor_search, neighbor_search

        n = self.n
        own_rows = rows[:n] if rows is not None else np.ones(n, dtype=np.uint8)
        own_candidates = candidates[:n] if candidates is not None else None
        offsets, index, _ = neighbor_search(self.local, radius[:n], True, group_size, False, own_rows,
                                            candidates=own_candidates)
        return cross_neighbor_search(self.local, radius[:n], own_rows, self.ghosts, radius[n:], offsets, index, n,
                                     len(radius), None if candidates is None else candidates[n:])


class HaloNeighbourhood:
    """MPI: the rank's particles and halo copies of the other ranks' within reach of its active ones
    (collective).  The ghosts are written into rows after the rank's own in the particles' arrays
    (each field given room for them: its first n rows stay the particles' own memory), so the SPH
    loops run on the particles themselves exactly as on one rank -- they write the active particles'
    results in place -- with the ghosts as extra neighbours, found in a tree of the ghosts alone
    (`HaloTrees`).  What a step costs beyond one rank's is the halo: its exchange, the ghosts' tree,
    the search among them; nothing sized by the rank's particle count but the search masks."""

    def __init__(self, comm, dim, box3):
        self.comm = comm
        self.dim = dim
        self.box3 = box3
        self.halo = None
        self.view = None
        #: field -> weak reference to the particles' array that is the head of a buffer with room
        #: for ghosts (a field replaced since -- a tree build, accretion -- gets a new buffer)
        self._heads = {}

    def begin(self, p, tree):
        self.trees = tree
        # whether any rank has dark matter changes only with the particle set (a new tree); the
        # build count is the same on every rank, so every rank asks at the same steps
        built = tree.builds
        if getattr(self, "_mixed_for", None) != built:
            self.mixed = self.comm.any(np.any(p.ptype != GAS))
            self._mixed_for = built

    def _room(self, p, names, total):
        """Each field of `names` with `total` rows: rows 0..n-1 are the particles' own array (the
        same memory), the rest free for ghosts.  A field without a large enough buffer gets one
        (its values copied once, with room for half as many ghosts again, so a growing halo
        reallocates rarely); returns (name -> rows, the names given new buffers)."""
        import weakref

        rows, renewed = {}, []
        for name in names:
            values = getattr(p, name)
            ref = self._heads.get(name)
            head = ref() if ref is not None else None
            if head is not values or values.base.shape[0] < total:
                capacity = total + (total - p.n) // 2 + 64
                buffer = np.empty((capacity,) + values.shape[1:], dtype=values.dtype)
                buffer[:p.n] = values
                values = buffer[:p.n]
                setattr(p, name, values)
                self._heads[name] = weakref.ref(values)
                renewed.append(name)
            rows[name] = values.base[:total]
        if "pos" in renewed or "mass" in renewed:
            self.trees.share(p)        # the trees read the particles' new arrays, not the old ones
        return rows, renewed

    def _padded(self, values, fill):
        """A per-particle array of the rank's rows followed by `fill` in every ghost row."""
        return np.concatenate([values, np.full(self.halo.n_ghost, fill, dtype=values.dtype)])

    def _place(self, rows, ghosts, n):
        """Write the fetched ghost values (arrival order) into their rows (the ghost tree's order)."""
        for name, values in ghosts.items():
            if name in rows:
                rows[name][n:] = values[self.ghost_order]

    def density_view(self, p, scheme, active, list_radius, converged):
        from treesph.parallel.halos import Halo
        from treesph.tree.keys import positions_to_keys

        dtree = self.trees.distributed
        self.view = None
        self.halo = Halo(self.comm.raw, self.trees.hot, dtree.active_groups(active), list_radius, active)
        n, n_ghost = p.n, self.halo.n_ghost
        total = n + n_ghost
        inputs = DENSITY_INPUTS + tuple(scheme.density_fields)
        ghosts = self.halo.fetch({name: getattr(p, name) for name in inputs + ("ids", "ptype")}
                                 | {"radius": list_radius})
        # the ghosts in their own tree's key order (the same keys and ID tie-break as the owner's)
        keys = positions_to_keys(ghosts["pos"], dtree.root_lo, dtree.root_size, self.dim)
        self.ghost_order = np.lexsort((ghosts["ids"], keys))
        rows, _ = self._room(p, inputs + DENSITY_OUTPUTS + tuple(scheme.density_results), total)
        self._place(rows, ghosts, n)
        for name in DENSITY_OUTPUTS + tuple(scheme.density_results):
            rows[name][n:] = 0.0                         # never read: the loops fill active rows only
        view = SimpleNamespace(n=total, **rows)
        radius = np.concatenate([list_radius, ghosts["radius"][self.ghost_order]])
        conv = self._padded(converged, 1)
        act = self._padded(active, False).view(np.uint8)
        # dark matter (local or ghost) is never an SPH neighbour
        scheme.candidates = (np.concatenate([p.ptype, ghosts["ptype"][self.ghost_order]]) == GAS).view(np.uint8) \
            if self.mixed else None
        ghost_tree = HashedOctTree(view.pos[n:], view.mass[n:], self.dim, dtree.root_lo, dtree.root_size, self.box3,
                                   DEFAULT_LEAF_SIZE, keys=keys[self.ghost_order], share=True)
        self.view = view                      # the force pass adds to this view (force_view)
        return view, HaloTrees(self.trees.hot, ghost_tree, n), act, radius, conv

    def force_view(self, p, scheme, active):
        """The density pass's view with what that pass changed: the rank's rows are the particles'
        own, the ghosts' by a second exchange of those fields only (their positions, velocities and
        masses are the density view's, unless a field had to move to a larger buffer)."""
        n = p.n
        view = self.view
        total = view.n
        inputs = FORCE_INPUTS + tuple(scheme.force_fields)
        rows, renewed = self._room(p, inputs + FORCE_OUTPUTS, total)
        fetch = [name for name in inputs if name not in VIEW_FIXED or name in renewed]
        self._place(rows, self.halo.fetch({name: getattr(p, name) for name in fetch}), n)
        for name in FORCE_OUTPUTS:
            rows[name][n:] = 0.0
        for name, values in rows.items():
            setattr(view, name, values)
        act = self._padded(active, False).view(np.uint8)
        self.view = None                  # the caller holds it now: freed with the step
        return view, act

    def release(self, scheme):
        """After the limiter: the lists (which index the ghosts' rows) and the halo go, so they do
        not live through the next tree build and gravity walk."""
        scheme.release_lists()
        self.halo = self.view = self.ghost_order = None

    def limit(self, active, bins, scheme, comm):
        """The limiter over local and ghost particles, exchanging ghost bins to the global fixed
        point (the same least fixed point the serial sweep reaches); wake-ups of ghosts go back
        to their owners.  Returns this rank's wake requests."""
        n = len(bins)
        n_ghost = self.halo.n_ghost
        act = self._padded(active, False).view(np.uint8)
        combined = np.empty(n + n_ghost, dtype=np.int16)
        wake_c = np.empty(n + n_ghost, dtype=np.int16)
        while True:
            combined[:n] = bins
            combined[n:] = self.halo.fetch({"bin": bins})["bin"][self.ghost_order]
            scheme.limit_bins(act, combined, wake_c)
            changed = bool(np.any(combined[:n] != bins))
            bins[:] = combined[:n]
            if not comm.any(changed):
                break
        ghost_wake = np.empty(n_ghost, dtype=np.int16)
        ghost_wake[self.ghost_order] = wake_c[n:]
        return self.halo.send_back_max(ghost_wake, wake_c[:n].copy())
