"""The SPH scheme as the integrator sees it.

A hydro scheme provides `compute(particles, tree, active)` (density with the
smoothing-length iteration, then accelerations, du/dt and signal velocities of
the active particles) and `timestep(particles, active)` (Courant condition).
ASPH and tensor SPH provide the same two methods; parallelism and time
integration live elsewhere (the SWIFT layout).
"""
import time

import numpy as np

from treesph.errors import RunError

from treesph.hydro import sph
from treesph.hydro.eos import IdealGas, make_eos
from treesph.integrate.timesteps import limit_bins
from treesph.tree.api import DEFAULT_NEIGHBOR_GROUP
from treesph.tree.hot import HashedOctTree
from treesph.tree.neighbors import neighbor_search


#: conductivity.signal -> the mode of pair_terms.conduction_signal
CONDUCTION_SIGNALS = {"pressure": 0, "velocity": 1, "sphenix": 2}
#: the Saitoh & Makino (2009) limiter: neighbours' steps differ by at most 2**2
LIMITER_LOG2_RATIO = 2


class SPHScheme:
    name = "sph"

    def __init__(self, scene, box3):
        hydro = scene["hydro"]
        self.dim = scene["scene"]["dimension"]
        self.kernel = hydro["kernel"]
        self.eta = hydro["eta"]
        self.support = sph.support_factor(self.kernel)
        self.tolerance = hydro["h_tolerance"]
        self.max_iterations = hydro["h_max_iterations"]
        self.margin = hydro["list_margin"]
        #: neighbour lists are held for at most this many particles at once (0: no limit)
        self.list_chunk = hydro["list_chunk"]
        self.symmetrisation = hydro["symmetrisation"]
        self.fixed_h = hydro["smoothing"] == "fixed"
        self.eos = make_eos(hydro)
        visc = scene["viscosity"]
        self.switch = visc["switch"]
        self.cullen_dehnen = visc["switch"] == "cullen_dehnen"
        # SPHENIX multiplies the Cullen & Dehnen alpha by the Balsara factor (shear stays inviscid)
        self.use_balsara = visc["balsara"] or visc["switch"] in ("balsara", "cullen_dehnen")
        self.alpha0 = visc["alpha"]
        self.alpha_min = visc["alpha_min"]
        self.alpha_max = visc["alpha_max"]
        self.decay = visc["decay"]
        self.decay_length = visc["decay_length"]
        cond = scene["conductivity"]
        self.alpha_u = cond["alpha"]
        self.conductivity_switch = cond["switch"] == "price2008"
        self.alpha_u_min = cond["alpha_min"]
        self.alpha_u_max = cond["alpha_max"]
        self.conductivity_beta = cond["beta"]
        self.conduction_mode = CONDUCTION_SIGNALS[cond["signal"]]
        #: the fields the switches evolve (and a restart needs), and what their halos carry
        self.optional_fields = ((("div_v_previous",) if self.cullen_dehnen else ())
                                + (("alpha_u", "laplace_u", "alpha_neighbour_max") if self.conductivity_switch
                                   else ())
                                + (("curl_v", "balsara") if self.use_balsara else ()))
        self.snapshot_datasets = ((("TreesphVelocityDivergencePrevious",) if self.cullen_dehnen else ())
                                  + (("ConductivityAlpha",) if self.conductivity_switch else ())
                                  + (("VelocityCurl", "BalsaraFactor") if self.use_balsara else ()))
        if self.conductivity_switch:
            # the Laplacian of u and the neighbours' largest alpha come from the density pass
            self.density_fields = ("u", "alpha")
            self.density_results = ("laplace_u", "alpha_neighbour_max")
            self.force_fields = ("alpha_u",)
        self.smooth_momentum = scene["conservative_smoothing"]["momentum"]
        self.smooth_energy = scene["conservative_smoothing"]["energy"]
        self.stress_epsilon = scene["artificial_stress"]["epsilon"]
        self.stress_exponent = scene["artificial_stress"]["exponent"]
        self.courant = scene["integrator"]["courant"]
        self.box3 = np.ascontiguousarray(box3, dtype=np.float64)
        #: neighbour lists of the last compute (key order), for the time-step limiter; None when
        #: they were streamed by chunk (then _search_tree and _search_radius search them again)
        self.offsets = None
        self.index = None
        self._search_tree = self._search_radius = None
        #: comoving runs: the scale factor and Hubble rate of the current force evaluation
        self.scale_factor = 1.0
        self.hubble = 0.0
        #: (n,) uint8 mask of the particles SPH sees (gas), or None for all
        self.candidates = None
        self.list_rebuilds = 0
        #: a fixed-entropy relaxation: u from each particle's entropy and its new density
        self.fixed_entropy = False
        #: a relaxation's target u(pos) (relaxation.entropy = 'profile'), or None
        self.target_energy = None
        self.timings = {"neighbour search": 0.0, "density": 0.0, "forces": 0.0}
        self._balsara_fields()

    def _balsara_fields(self):
        """Balsara's factor (and the curl v it reads) only where a switch uses it: 32 B/particle
        and the curl's share of the density pass otherwise (the factor is then 1)."""
        if self.use_balsara:
            self.density_results = tuple(self.density_results) + ("curl_v",)
            self.force_fields = tuple(self.force_fields) + ("balsara",)

    def _balsara(self, p):
        return p.balsara if self.use_balsara else None

    def _curl(self, p):
        return p.curl_v if self.use_balsara else None

    #: fields beyond SPH's that the scheme's halos carry (density, force pass) and returns
    density_fields = ()
    density_results = ()
    force_fields = ()

    def attach(self, p):
        """Switch on the optional particle fields the scheme needs (SPH: only the switches')."""
        for name in self.optional_fields:
            p.enable(name)
        if not self.use_balsara:
            # a snapshot written with the Balsara factor (or by an older version) brings these
            for name in ("curl_v", "balsara"):
                p.disable(name)

    def list_radius(self, p):
        """Neighbour-list radius of every particle: the support R h plus the margin."""
        return self.support * p.h * (1.0 + self.margin)

    def support_problem(self, p, active):
        """Minimum-image pairs need every kernel support below half a periodic box side: a
        wider support would meet a neighbour twice (itself and its image) and count it once.
        Returns the message for the first particle that breaks it, or None (the caller raises,
        collectively under MPI)."""
        periodic = self.box3 > 0.0
        if not periodic.any() or not np.any(active):
            return None
        index = np.flatnonzero(active)
        reach = self.list_radius(p)[index] / (1.0 + self.margin)
        half = 0.5 * self.box3[periodic].min()
        suspects = index[reach >= half]
        if len(suspects) == 0:
            return None
        extent = self.axis_extent(p, suspects)                     # (k, 3) support along each axis
        over = extent[:, periodic] >= 0.5 * self.box3[periodic]
        if not over.any():
            return None
        row, column = np.argwhere(over)[0]
        axis = int(np.flatnonzero(periodic)[column])
        return (f"a kernel support reaches {extent[row, axis]:.4g} along {'xyz'[axis]} (particle ID "
                f"{int(p.ids[suspects[row]])}), half the periodic box there ({0.5 * self.box3[axis]:.4g}): "
                f"minimum-image pairs would miss the images; use more particles across the box (or a "
                f"smaller hydro.eta)")

    def axis_extent(self, p, index):
        """The kernel support's half-extent along x, y, z (isotropic: R h on every axis)."""
        return np.repeat((self.support * p.h[index])[:, None], 3, axis=1)

    def end_step(self, p, active, dt, drift):
        """State updates at the end of the active particles' steps (dt physical; drift: the
        comoving drift factor, dt outside cosmology)."""
        self.update_alpha(p, active, dt)

    def initialise(self, p):
        switched = self.switch in ("morris_monaghan", "cullen_dehnen")
        p.alpha[:] = min(max(self.alpha0, self.alpha_min), self.alpha_max) if switched else self.alpha0
        if self.conductivity_switch:
            p.alpha_u[:] = min(max(self.alpha_u, self.alpha_u_min), self.alpha_u_max)
        self.update_eos(p)

    def update_eos(self, p, mask=slice(None)):
        p.pressure[mask] = self.eos.pressure(p.rho[mask], p.u[mask])
        p.sound_speed[mask] = self.eos.sound_speed(p.rho[mask], p.u[mask])

    def update_eos_inactive(self, p, active):
        """Pressure and sound speed of the particles not in `active` (bool): an ideal gas in one
        C pass (every step, over nearly all N), any other equation of state through update_eos."""
        if type(self.eos) is IdealGas:
            sph.ideal_gas_eos(p.rho, p.u, p.pressure, p.sound_speed, active.view(np.uint8), False, self.eos.gamma)
        else:
            self.update_eos(p, ~active)

    def compute(self, p, tree, active):
        """Density, pressure and forces of the active particles (arrays in key order)."""
        act = active.view(np.uint8) if active.dtype == bool else active.astype(np.uint8)
        list_radius = self.list_radius(p)
        converged = np.zeros(p.n, dtype=np.uint8)
        for attempt in range(20):
            if self.density(p, tree, act, list_radius, converged) == 0:
                break
            # h outgrew the lists of some particles (or needs more iterations): longer
            # lists for those, then iterate them again from where they stopped
            self.grow_lists(p, act, list_radius, converged)
        else:
            self.not_converged(p, act, converged)
        self.finish_density(p, active)
        # alone (no integrator): no step behind the particles, so no time derivative for a switch
        self.update_switches(p, active, np.zeros(int(np.count_nonzero(active))))
        p.acc[act.view(bool)] = 0.0          # the force loops add to acc
        self.forces(p, act)

    def density(self, p, tree, act, list_radius, converged):
        """One round of neighbour lists (radius list_radius, symmetric) and the h iteration of the
        active, unconverged particles; returns how many need longer lists."""
        # the last round's lists go before the new ones are built (both at once: the memory peak)
        self.offsets = self.index = None
        self._search_tree, self._search_radius = tree, list_radius
        streamed = self.streams(act)
        rows = act
        if streamed:
            # a chunk's lists live only while its particles iterate; a new round searches only
            # the particles still iterating (the force pass searches all of them again)
            rows = (act.view(bool) & (converged == 0)).view(np.uint8)
        need = 0
        for chunk, offsets, index in self._lists(rows):
            t0 = time.perf_counter()
            need += self.density_pass(p, chunk, offsets, index, list_radius, converged)
            self.timings["density"] += time.perf_counter() - t0
            if not streamed:
                self.offsets, self.index = offsets, index     # kept for the force pass and the limiter
        if self.offsets is not None:
            # held lists need no tree to search them again (under MPI the view's tree goes with the view)
            self._search_tree = self._search_radius = None
        return need

    def density_pass(self, p, act, offsets, index, list_radius, converged):
        """The smoothing-length iteration of the active rows over their lists (offsets, index)."""
        return sph.density(p.pos, p.vel, p.mass, p.h, act, offsets, index, list_radius, self.box3,
                           self.dim, self.kernel, self.eta, self.tolerance, self.max_iterations, p.rho, p.omega,
                           p.div_v, self._curl(p), p.neighbours, converged, self.fixed_h,
                           **self._switch_inputs(p))

    def streams(self, act):
        """Whether the lists of these active particles are streamed by chunk rather than held whole."""
        return 0 < self.list_chunk < int(np.count_nonzero(act))

    def _lists(self, act):
        """(rows, offsets, index) over the active particles: the lists the density pass kept, or
        -- streamed -- searched again (with the density pass's tree and final radii, so the same
        lists in the same order) chunk by chunk, key-contiguous, at most list_chunk particles
        each: memory for one chunk's lists against one more search per pass."""
        if self.offsets is not None:
            yield act, self.offsets, self.index
            return
        index = np.flatnonzero(act)
        pieces = max(1, -(-index.size // self.list_chunk)) if self.list_chunk > 0 else 1
        for part in (np.array_split(index, pieces) if pieces > 1 else (None,)):
            if part is None:
                rows = act
            else:
                rows = np.zeros(act.shape[0], dtype=np.uint8)
                rows[part] = 1
            offsets, neighbours = self.search(self._search_tree, self._search_radius, rows)
            yield rows, offsets, neighbours
            offsets = neighbours = None

    def search(self, tree, radius, rows=None):
        """Symmetric SPH neighbour lists (CSR, key order) of `rows` (uint8 mask; None: all) within
        `radius`, among the gas (`candidates`), timed as the neighbour search."""
        t0 = time.perf_counter()
        if isinstance(tree, HashedOctTree):
            offsets, index, _ = neighbor_search(tree, radius, True, DEFAULT_NEIGHBOR_GROUP, False, rows,
                                                candidates=self.candidates)
        else:        # MPI: the rank's tree and its ghosts' (treesph.hydro.driver.HaloTrees)
            offsets, index = tree.search(radius, rows, self.candidates, DEFAULT_NEIGHBOR_GROUP)
        self.timings["neighbour search"] += time.perf_counter() - t0
        return offsets, index

    def release_lists(self):
        """Drop the lists and what searches them again (the particle set or the tree changed)."""
        self.offsets = self.index = None
        self._search_tree = self._search_radius = None

    @property
    def has_lists(self):
        """Lists of the last compute, held or to be searched again (the limiter needs them)."""
        return self.offsets is not None or self._search_tree is not None

    def release_search(self):
        """After the limiter: streamed lists are not searched again this step, so the tree they were
        searched in (under MPI the SPH view's, with the view's positions and masses) goes now rather
        than living into the next step's peak.  Lists held whole stay until the next density pass."""
        self._search_tree = self._search_radius = None

    def _switch_inputs(self, p):
        """What the density pass reads and fills for the conductivity switch (nothing without it)."""
        if not self.conductivity_switch:
            return {}
        return {"u": p.u, "alpha": p.alpha, "laplace_u": p.laplace_u, "alpha_neighbour_max": p.alpha_neighbour_max}

    def grow_lists(self, p, act, list_radius, converged):
        self.list_rebuilds += 1
        grow = act.astype(bool) & (converged == 0)
        list_radius[grow] = np.maximum(list_radius[grow], self.support * p.h[grow] * (1.0 + self.margin))

    def not_converged(self, p, act, converged):
        bad = np.flatnonzero(act.astype(bool) & (converged == 0))
        raise RunError(f"the smoothing-length iteration did not converge for {bad.size} particle(s), "
                       f"e.g. ID {int(p.ids[bad[0]])} (h = {p.h[bad[0]]:.4g})")

    def finish_density(self, p, mask):
        """Pressure, sound speed and switches of the particles whose density is new."""
        if self.target_energy is not None:
            # relax-o-matic (Lau et al. 2022): the entropy that gives the profile's u(r) at the
            # particle's place with its SPH density
            g = self.eos.gamma
            p.entropy[mask] = (g - 1.0) * self.target_energy(p.pos[mask]) / p.rho[mask] ** (g - 1.0)
        if self.fixed_entropy:
            # u = A rho^(gamma-1) / (gamma-1) at the new density; u_half too, so the closing kick
            # (u = u_half + du/dt dt/2 with du/dt = 0) keeps it
            g = self.eos.gamma
            p.u[mask] = p.entropy[mask] * p.rho[mask] ** (g - 1.0) / (g - 1.0)
            p.u_half[mask] = p.u[mask]
        self.update_eos(p, mask)
        if self.use_balsara:
            curl = np.linalg.norm(p.curl_v[mask], axis=1)
            div = np.abs(p.div_v[mask])
            denominator = div + curl + 1e-4 * p.sound_speed[mask] / p.h[mask]
            # a cold gas at rest has no flow to judge: the full viscosity (1), not 0/0
            with np.errstate(invalid="ignore", divide="ignore"):
                p.balsara[mask] = np.where(denominator > 0.0, div / denominator, 1.0)

    def forces(self, p, act):
        """Accelerations, du/dt and signal velocities of the active particles, over the last lists."""
        for chunk, offsets, index in self._lists(act):
            t0 = time.perf_counter()
            self.force_pass(p, chunk, offsets, index)
            self.timings["forces"] += time.perf_counter() - t0
        if not self.eos.evolves_energy:
            p.du_dt[act.astype(bool)] = 0.0

    def force_pass(self, p, act, offsets, index):
        sph.forces(p.pos, p.vel, p.mass, p.h, p.rho, p.omega, p.pressure, p.sound_speed, p.u, p.alpha,
                   self._balsara(p), act, offsets, index, self.box3, self.dim, self.kernel, self.symmetrisation,
                   self.alpha_u, p.acc, p.du_dt, p.v_signal, self.scale_factor, self.hubble,
                   self.smooth_momentum, self.smooth_energy, self.stress_epsilon, self.stress_exponent, self.eta,
                   p.alpha_u if self.conductivity_switch else None, self.conduction_mode)

    def limit_bins(self, act, bins, wake):
        """Saitoh & Makino's limiter over the lists (kept, or streamed chunk by chunk: rounds over
        the chunks until no active bin rises, the wake-ups those of the last round)."""
        if self.offsets is not None:
            limit_bins(act, bins, self.offsets, self.index, LIMITER_LOG2_RATIO, wake)
            return
        if self.candidates is not None:
            # rows for the active gas only, as the density pass had them (held lists leave dark
            # matter's rows empty; a new search would give an active dark-matter particle a row)
            act = (act.view(bool) & self.candidates.view(bool)).view(np.uint8)
        part = np.empty_like(wake)
        while True:
            before = bins.copy()
            wake[:] = -1
            for chunk, offsets, index in self._lists(act):
                limit_bins(chunk, bins, offsets, index, LIMITER_LOG2_RATIO, part)
                np.maximum(wake, part, out=wake)
            if np.array_equal(before, bins):
                return

    @property
    def needs_step_lengths(self):
        """Whether update_switches reads the length of the steps ending now."""
        return self.cullen_dehnen or self.conductivity_switch

    def update_switches(self, p, active, dt):
        """The switches of the particles whose density is new, before their forces (as SPHENIX,
        Borrow et al. 2022, sec. 2.4-2.5): dt (n_active,) the physical length of the step ending
        now (0 at the start: no time derivative yet).

        Cullen & Dehnen (2010): the shock indicator is the rate at which converging flow converges
        faster, S = H^2 max(-d(div v)/dt, 0) where div v < 0 (H = R h the support; d/dt by the
        difference over the particle's own step, so it works with individual steps), alpha_loc =
        alpha_max S / (c^2 + S); alpha jumps up to alpha_loc and otherwise relaxes to it on
        tau = H / (decay_length c), integrated implicitly (stable for any step; Price et al. 2018).

        Conductivity (Price 2008): d alpha_u/dt = beta H |lap u| / sqrt(u) - (alpha_u - alpha_min)
        v_sig / H, implicit in the decay; where viscosity switches on, alpha_u <= alpha_u,max (1 -
        max_neighbours alpha / alpha_max) so a shock's heat is not conducted away (SPHENIX)."""
        if not (self.cullen_dehnen or self.conductivity_switch):
            return
        rows = np.flatnonzero(active)
        a = self.scale_factor
        support = self.support * a * p.h[rows]                        # physical H
        sound = np.maximum(p.sound_speed[rows], 1e-300)
        if self.cullen_dehnen:
            # physical div v: the peculiar part (canonical momenta / a^2) plus the Hubble flow
            div = p.div_v[rows] / a ** 2 + self.dim * self.hubble
            with np.errstate(divide="ignore", invalid="ignore"):
                rate = np.where(dt > 0.0, (div - p.div_v_previous[rows]) / np.where(dt > 0.0, dt, 1.0), 0.0)
            source = np.where(div < 0.0, support ** 2 * np.maximum(-rate, 0.0), 0.0)
            alpha_loc = self.alpha_max * source / (sound ** 2 + source)
            alpha = p.alpha[rows]
            ratio = dt * self.decay_length * sound / support
            relaxed = (alpha + alpha_loc * ratio) / (1.0 + ratio)
            alpha = np.where(alpha_loc > alpha, alpha_loc, relaxed)
            p.alpha[rows] = np.clip(alpha, self.alpha_min, self.alpha_max)
            p.div_v_previous[rows] = div
        if self.conductivity_switch:
            source = (self.conductivity_beta * support * np.abs(p.laplace_u[rows]) / a ** 2
                      / np.sqrt(np.maximum(p.u[rows], 1e-300)))
            decay = p.v_signal[rows] / support
            alpha_u = ((p.alpha_u[rows] + dt * (source + self.alpha_u_min * decay)) / (1.0 + dt * decay))
            alpha_u = np.clip(alpha_u, self.alpha_u_min, self.alpha_u_max)
            if self.switch in ("morris_monaghan", "cullen_dehnen"):
                limit = self.alpha_u_max * (1.0 - p.alpha_neighbour_max[rows] / self.alpha_max)
                alpha_u = np.clip(alpha_u, 0.0, np.maximum(limit, 0.0))
            p.alpha_u[rows] = alpha_u

    def update_alpha(self, p, active, dt):
        """Morris & Monaghan (1997): d alpha/dt = max(-div v, 0) - (alpha - alpha_min) / tau,
        tau = h / (decay c), over the step just completed, clipped to [alpha_min, alpha_max]."""
        if self.switch != "morris_monaghan":
            return
        a = p.alpha[active]
        tau = self.scale_factor * p.h[active] / (self.decay * np.maximum(p.sound_speed[active], 1e-300))
        # physical peculiar divergence (velocities are canonical momenta p = a^2 dx/dt in comoving runs)
        source = np.maximum(-p.div_v[active] / self.scale_factor ** 2, 0.0)
        a = a + (source - (a - self.alpha_min) / tau) * dt
        p.alpha[active] = np.clip(a, self.alpha_min, self.alpha_max)

    def timestep(self, p, active):
        """Courant condition dt = C a h / v_signal (physical) for the active particles, and
        dt = C / |div v| (the density changes by at most ~C per step): a cold gas expanding or
        collapsing smoothly has a small signal speed but a short flow time (a homologous
        expansion at 20^3 lost 11% of its entropy in three Courant steps without it)."""
        courant = self.courant * self.scale_factor * p.h[active] / np.maximum(p.v_signal[active], 1e-300)
        divergence = np.abs(p.div_v[active]) / self.scale_factor ** 2     # physical, peculiar
        return np.minimum(courant, self.courant / np.maximum(divergence, 1e-300))
