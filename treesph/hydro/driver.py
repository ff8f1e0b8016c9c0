"""The hydrodynamics component: a scheme (SPH, ASPH, tensor SPH) run over one rank or many.

The scheme (`scheme.py`, `anisotropic.py`) supplies physics only: the density
pass with its smoothing-length iteration, the force pass, the Courant step
and the end-of-step updates (switches, kernel shapes).  The driver runs them
over a *neighbourhood*, the particles whose kernels can reach this rank's:

* `LocalNeighbourhood` (one rank): the rank's own particles and tree, nothing
  copied;
* `HaloNeighbourhood` (MPI): the rank's particles plus halo copies of the
  other ranks' within reach (`treesph/parallel/halos.py`), merged in key order
  into one view with its own tree; results are copied back to the owners,
  and the limiter exchanges time bins over the same halo.

The driver's loop is the same for both -- a serial run is the parallel one
with zero ghosts and no copies -- and the neighbourhood is chosen once, when
the driver is built.
"""
from types import SimpleNamespace

import numpy as np

from treesph.particles import GAS, OPTIONAL_FIELDS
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
            converged = nb.keep_density(p, scheme, view, hydro_active, converged, conv)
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
        # the density pass's tree goes before the force pass (MPI: the force pass refreshes the
        # density pass's view of the rank's reach in place, so one view is alive at a time)
        del view, view_tree, view_act, radius, conv
        view, view_act = nb.force_view(p, scheme, hydro_active)
        scheme.forces(view, view_act)
        nb.keep_forces(p, view, hydro_active)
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

    def keep_density(self, p, scheme, view, active, converged, conv):
        return converged               # the loops wrote into the particles themselves

    def force_view(self, p, scheme, active):
        return p, active.view(np.uint8)

    def keep_forces(self, p, view, active):
        pass

    def release(self, scheme):
        # the tree may be rebuilt before the next compute: hold no reference to it (the lists
        # index the particles and stay, for analysis of the step)
        self.tree = None

    def limit(self, active, bins, scheme, comm):
        wake = np.empty(len(bins), dtype=np.int16)
        scheme.limit_bins(active.view(np.uint8), bins, wake)
        return wake


#: fields every view of local + ghost particles carries, and those the loops fill in
DENSITY_FIELDS = ("pos", "vel", "mass", "h", "ids", "ptype")
#: the view's fields no pass of a step changes (the force pass reuses them from the density view)
VIEW_FIXED = ("pos", "vel", "mass", "ids", "ptype")
FORCE_FIELDS = ("pos", "vel", "mass", "h", "rho", "omega", "pressure", "sound_speed", "u", "alpha", "ids", "ptype")
#: what the density pass fills in a view, and what the force pass fills (each pass's view holds
#: only its own: the force pass drops the density outputs it does not read, 56 B per view particle)
DENSITY_OUTPUTS = (("rho", ()), ("omega", ()), ("div_v", ()), ("neighbours", ()))
FORCE_OUTPUTS = (("acc", (3,)), ("du_dt", ()), ("v_signal", ()))


class HaloNeighbourhood:
    """MPI: the rank's particles that can interact with its active ones, and halo copies of the
    other ranks' within reach, in one key-ordered view with its own tree (collective).

    The view holds only what the step's active particles can touch -- the active themselves,
    the local particles within their reach (or whose own kernels reach them), and the ghosts --
    so with individual time steps its cost (copies, the view's tree, the argsorts of the
    keep-back) follows the active set, not the rank's particle count."""

    def __init__(self, comm, dim, box3):
        self.comm = comm
        self.dim = dim
        self.box3 = box3
        self.halo = None
        self.order = None

    def begin(self, p, tree):
        self.trees = tree
        # whether any rank has dark matter changes only with the particle set (a new tree); the
        # build count is the same on every rank, so every rank asks at the same steps
        built = tree.builds
        if getattr(self, "_mixed_for", None) != built:
            self.mixed = self.comm.any(np.any(p.ptype != GAS))
            self._mixed_for = built

    def density_view(self, p, scheme, active, list_radius, converged):
        from treesph.parallel.halos import Halo
        from treesph.tree.neighbors import particles_near_boxes

        dtree = self.trees.distributed
        self.view = None                  # a retry's old view goes before the new one is made
        self.halo = Halo(self.comm.raw, self.trees.hot, dtree.groups, list_radius, active)
        # the local particles the active ones can reach, and those whose kernels reach the active
        # (the symmetric search of the halo, applied to this rank's own active groups)
        box_lo, box_hi, reach = self.halo.own_boxes
        near = particles_near_boxes(self.trees.hot, list_radius, box_lo, box_hi, reach, True).view(bool)
        self.local_index = np.flatnonzero(near | active)
        ghosts = self.halo.fetch({name: getattr(p, name) for name in DENSITY_FIELDS + scheme.density_fields}
                                 | {"radius": list_radius})
        view, self.order, act = self._combined(p, scheme, ghosts, active, DENSITY_FIELDS + scheme.density_fields)
        # where each of the view's particles sits in it: the local ones (in the order of local_index),
        # then the ghosts; and each local particle's row (-1: not in the view)
        rows = np.argsort(self.order)
        self.local_rows, self.ghost_rows = rows[:self.local_index.size], rows[self.local_index.size:]
        self.row_of = np.full(p.n, -1, dtype=np.int64)
        self.row_of[self.local_index] = self.local_rows
        radius = self._merge(list_radius, ghosts["radius"])
        conv = self._merge(converged, np.ones(self.halo.n_ghost, dtype=np.uint8))
        # dark matter (local or ghost) is never an SPH neighbour
        scheme.candidates = (view.ptype == GAS).view(np.uint8) if self.mixed else None
        # the view is in the tree's key order already (the same keys and ID tie-break): the tree
        # reads the view's own positions and masses instead of copies (32 B per view particle)
        tree = HashedOctTree(view.pos, view.mass, self.dim, dtree.root_lo, dtree.root_size, self.box3,
                             DEFAULT_LEAF_SIZE, tiebreak=view.ids, share=True)
        self.view = view                      # the force pass refreshes this view (force_view)
        return view, tree, act, radius, conv

    def _merge(self, local_values, ghost_values):
        """A per-particle array of the view: the selected local rows, then the ghosts, in view order."""
        return np.concatenate([local_values[self.local_index], ghost_values])[self.order]

    def keep_density(self, p, scheme, view, active, converged, conv):
        done = np.flatnonzero(active & (converged == 0))   # the particles this round iterated
        rows = self.row_of[done]
        for name in ("h", "rho", "omega", "div_v", "neighbours") + tuple(scheme.density_results):
            getattr(p, name)[done] = getattr(view, name)[rows]
        out = converged.copy()
        out[self.local_index] = conv[self.local_rows]
        return out

    def force_view(self, p, scheme, active):
        """The density pass's view, its particles in the same rows, with what that pass changed
        refreshed: the local rows from the particles, the ghosts by a second exchange of those
        fields only (positions, velocities, masses, IDs and types are the density view's).  The
        outputs start from zero, as in a new view.  Refreshing in place instead of building a
        second view halves the copies and the exchange's volume."""
        view = self.view
        names = tuple(name for name in FORCE_FIELDS + scheme.force_fields if name not in VIEW_FIXED)
        ghosts = self.halo.fetch({name: getattr(p, name) for name in names})
        for name in names:
            local = getattr(p, name)[self.local_index]
            values = getattr(view, name, None)
            if values is None or values.shape[1:] != local.shape[1:] or values.dtype != local.dtype:
                values = np.empty((view.n,) + local.shape[1:], dtype=local.dtype)
                setattr(view, name, values)
            values[self.local_rows] = local
            values[self.ghost_rows] = ghosts[name]
        inputs = set(FORCE_FIELDS + scheme.force_fields)
        for name in [name for name, _ in DENSITY_OUTPUTS] + list(scheme.density_results):
            if name not in inputs and hasattr(view, name):
                delattr(view, name)       # back in the particles already; the force pass does not read it
        for name, shape in FORCE_OUTPUTS:
            setattr(view, name, np.zeros((view.n,) + shape))
        act = np.zeros(view.n, dtype=np.uint8)
        act[self.local_rows] = active[self.local_index]
        self.view = None                  # the caller holds it now: freed with the step
        return view, act

    def keep_forces(self, p, view, active):
        index = np.flatnonzero(active)
        rows = self.row_of[index]
        p.acc[index] += view.acc[rows]      # the loops add (gravity may be in acc already)
        p.du_dt[index] = view.du_dt[rows]
        p.v_signal[index] = view.v_signal[rows]

    def _combined(self, p, scheme, ghosts, active, names):
        """The selected local and the ghost particles in one key-ordered view for the SPH loops."""
        from treesph.tree.keys import positions_to_keys

        n_ghost = len(ghosts["ids"])
        n_all = self.local_index.size + n_ghost

        def joined(name):
            return np.concatenate([getattr(p, name)[self.local_index], ghosts.pop(name)])

        dtree = self.trees.distributed
        pos = joined("pos")
        ids = joined("ids")
        order = np.lexsort((ids, positions_to_keys(pos, dtree.root_lo, dtree.root_size, self.dim)))
        view = SimpleNamespace(n=n_all, pos=pos[order], ids=ids[order])
        del pos, ids
        # field by field (one joined copy at a time), each ghost array freed once placed
        for name in names:
            if not hasattr(view, name):
                setattr(view, name, joined(name)[order])
        for name, shape in DENSITY_OUTPUTS:
            if not hasattr(view, name):
                setattr(view, name, np.zeros((n_all,) + shape))
        for name in scheme.density_results:
            if not hasattr(view, name):
                components = OPTIONAL_FIELDS[name][0]
                setattr(view, name, np.zeros((n_all, components) if components else n_all))
        if "rho" not in names:
            # the density pass starts from the last density (it is only a guess for h)
            view.rho[:] = np.concatenate([p.rho[self.local_index], np.ones(n_ghost)])[order]
        act = np.concatenate([active[self.local_index], np.zeros(n_ghost, dtype=bool)])[order].view(np.uint8)
        return view, order, act

    def release(self, scheme):
        """After the limiter: the view's rows, the halo and lists that index the view's rows go, so
        they do not live through the next tree build and gravity walk (~300 B per view particle
        with lists held whole)."""
        scheme.release_lists()
        self.halo = self.order = self.view = None
        self.local_rows = self.ghost_rows = self.row_of = self.local_index = None

    def limit(self, active, bins, scheme, comm):
        """The limiter over local and ghost particles, exchanging ghost bins to the global fixed
        point (the same least fixed point the serial sweep reaches); wake-ups of ghosts go back
        to their owners.  Returns this rank's wake requests."""
        n_view = len(self.order)
        local_rows, ghost_rows = self.local_rows, self.ghost_rows
        act = np.zeros(n_view, dtype=np.uint8)
        act[local_rows] = active[self.local_index]
        combined = np.empty(n_view, dtype=np.int16)
        wake_c = np.empty(n_view, dtype=np.int16)
        while True:
            combined[local_rows] = bins[self.local_index]
            combined[ghost_rows] = self.halo.fetch({"bin": bins})["bin"]
            scheme.limit_bins(act, combined, wake_c)
            raised = combined[local_rows]
            changed = bool(np.any(raised != bins[self.local_index]))
            bins[self.local_index] = raised
            if not comm.any(changed):
                break
        # local particles outside the view are no active particle's neighbours: nothing wakes them
        wake = np.full(len(bins), -1, dtype=np.int16)
        wake[self.local_index] = wake_c[local_rows]
        return self.halo.send_back_max(wake_c[ghost_rows], wake)
