"""Hierarchical block time steps and the kick-drift-kick leapfrog on an integer timeline.

A particle in bin b has dt = dt_max / 2**b, and its steps start on multiples
of its dt, so all particles meet at every multiple of dt_max (outputs are
such multiples).  Time is counted in ticks, dt_max / 2**max_bins each, so
step boundaries are exact integers whatever the depth of the hierarchy.
The time variable is t (Newtonian runs) or tau = a^alpha - a_start^alpha
(comoving runs, `treesph/integrate/cosmology.py`), whose drift and kick
factors the timeline supplies.

One step (the orchestrator, `treesph/simulation.py`, calls these in order):
`next_time` (the earliest step end), `advance`, `drift` (every particle to it with its
mid-step velocity, predicting v and u of every particle and rho and h of the
inactive ones, as GADGET-2 does), the force evaluation, `kick_close` (the
second half kick of the steps that end), `assign_bins` (new bins: the
criteria of `timestep.py`, the Saitoh & Makino limiter, wake-ups of
neighbours whose steps are too long, alignment to the timeline) and
`kick_open` (the first half kick of the new steps).
"""
import numpy as np

from treesph.integrate.drift import drift_and_predict


def _rows(active):
    """The indices of a boolean mask: a step indexes a dozen arrays by its active set, and a mask
    costs a pass over all N each time, the indices only the active particles."""
    return np.flatnonzero(active) if active.dtype == bool else active


#: the kicks index, multiply and add in blocks of this many particles: their temporaries (the
#: active rows' velocities, accelerations, kick factors: ~100 B each) then never scale with N
KICK_BLOCK = 1 << 16


def _blocks(rows):
    return (slice(start, start + KICK_BLOCK) for start in range(0, rows.size, KICK_BLOCK))


class BlockStepper:
    """The timeline and the leapfrog of a run; `time_ticks` is where the run is."""

    def __init__(self, scene, timeline, time_ticks=0, hydro=False):
        integ, run = scene["integrator"], scene["run"]
        self.timeline = timeline
        # comoving runs kick gravity (int dt / a) and hydrodynamics (int dt) separately
        self.split_gravity = timeline.cosmological
        self.hydro = bool(hydro)
        self.gamma = scene["hydro"]["gamma"]
        self.max_bins = integ["max_bins"]
        self.global_steps = integ["timestep"] == "global"
        self.limiter = integ["limiter"]
        self.output_interval = run["output_interval"]
        self.n_outputs = int(round(run["end_time"] / self.output_interval))  # whole: checked in config
        # dt_max: the output interval halved until it is below integrator.max_timestep
        k = 0
        if integ["max_timestep"] > 0.0:
            while self.output_interval / 2 ** k > integ["max_timestep"]:
                k += 1
        self.dt_max = self.output_interval / 2 ** k
        self.ticks_per_dt_max = 2 ** self.max_bins
        self.ticks_per_output = self.ticks_per_dt_max * 2 ** k
        self.tick = self.dt_max / self.ticks_per_dt_max
        self.time_ticks = int(time_ticks)
        #: a component whose drift moves the particles along exact orbits (the Kepler split), or None
        self.orbit = None
        #: remove the internal forces' net impulse at synchronisations (set with the Kepler split)
        self.conserve_momentum = False
        #: the impulse sum(m a dt) the kicks gave since the last synchronisation (this rank's particles)
        self.impulse = np.zeros(3)

    # -- the clock ---------------------------------------------------------------------------
    def tau(self, ticks):
        return np.asarray(ticks, dtype=np.float64) * self.tick

    @property
    def time(self):
        return self.time_ticks * self.tick

    @property
    def end_ticks(self):
        return self.n_outputs * self.ticks_per_output

    @property
    def at_output(self):
        return self.time_ticks % self.ticks_per_output == 0

    @property
    def scale_factor(self):
        return float(self.timeline.a(float(self.tau(self.time_ticks))))

    @property
    def hubble(self):
        return self.timeline.hubble(float(self.tau(self.time_ticks)))

    def dt_ticks(self, bins):
        return np.left_shift(np.int64(1), (self.max_bins - bins.astype(np.int64)))

    def kicks(self, t1, t2):
        """Hydro and gravity kick factors (arrays) between tick times t1 and t2."""
        tau1, tau2 = self.tau(t1), self.tau(t2)
        if not self.timeline.cosmological:
            k = tau2 - tau1
            return k, k
        return self.timeline.kick_hydro(tau1, tau2), self.timeline.kick_gravity(tau1, tau2)

    def cooling(self, t1, t2):
        """The adiabatic cooling of the expansion between tick times t1 and t2, exactly:
        du/dt = -3 (gamma - 1) H u gives u2 / u1 = (a1 / a2)^(3 (gamma - 1)).  The SPH rate
        du/dt (compression, viscosity) is kicked on top of it; in comoving runs the SPH
        loops see the comoving density, so the expansion's part is this factor alone."""
        shape = np.broadcast(np.asarray(t1), np.asarray(t2)).shape
        if not self.timeline.cosmological or not self.hydro:
            return np.ones(shape)
        a1, a2 = self.timeline.a(self.tau(t1)), self.timeline.a(self.tau(t2))
        return np.broadcast_to((a1 / a2) ** (3.0 * (self.gamma - 1.0)), shape)

    # -- the step ------------------------------------------------------------------------------
    def next_time(self, state):
        """The earliest step end over all ranks (collective)."""
        t_next = int(state.particles.t_end.min(initial=np.iinfo(np.int64).max))
        return int(state.comm.allreduce(t_next, "min"))

    def advance(self, t_next):
        """Move the clock to t_next (ticks); returns the interval in the time variable."""
        dt = (t_next - self.time_ticks) * self.tick
        self.time_ticks = t_next
        return dt

    @property
    def momentum_hole(self):
        """The relativistic hole whose kicks act on the covariant momentum (its `kicked`), or None."""
        return self.orbit if hasattr(self.orbit, "kicked") else None

    def drift(self, state, dt):
        """Drift every particle over the last interval dt and predict v, u (and rho, h of the
        inactive ones) at the new time; returns the mask of the particles whose steps end now."""
        p = state.particles
        t_next = self.time_ticks
        active = p.t_end == t_next
        drift = float(self.timeline.drift(self.tau(t_next) - dt, self.tau(t_next)))
        if self.orbit is not None:
            self.orbit.drift(p, drift)
        if self.timeline.cosmological or self.momentum_hole is not None:
            mid = 0.5 * (p.t_begin + p.t_end)
            kh, kg = self.kicks(mid, np.full(p.n, t_next))
            factors = (np.ascontiguousarray(kh, dtype=np.float64), np.ascontiguousarray(kg, dtype=np.float64),
                       np.ascontiguousarray(self.cooling(mid, np.full(p.n, t_next)), dtype=np.float64))
        else:
            factors = (None, None, None)     # Newtonian: the kick factors are made in the drift's loop
        drift_and_predict(p.pos, p.vel, p.vel_half, p.acc, p.acc_grav if self.split_gravity else p.acc, p.u, p.u_half, p.du_dt, p.rho, p.h,
                          p.div_v, *factors, active.view(np.uint8), drift, state.box3, state.dim, self.hydro,
                          self.split_gravity, self.orbit is None, p.t_begin, p.t_end, t_next, self.tick)
        if self.momentum_hole is not None:
            # about a relativistic hole the kicks act on the momentum: the velocities the forces and
            # du/dt see are predicted the same way (a prediction in dx/dt is wrong by O(v^2 / c^2) of the kick)
            p.vel[:] = self._kicked(p, np.ones(p.n, dtype=bool), p.vel_half, kh, kg)
        return active

    def kick_open(self, p, active):
        """First half kick of the steps starting now."""
        for block in _blocks(rows := _rows(active)):
            active = rows[block]
            steps = self.dt_ticks(p.bin[active])
            p.t_begin[active] = self.time_ticks
            p.t_end[active] = self.time_ticks + steps
            kh, kg = self.kicks(np.full(steps.shape, self.time_ticks), self.time_ticks + 0.5 * steps)
            p.vel_half[active] = self._kicked(p, active, p.vel[active], kh, kg)
            p.u_half[active] = (p.u[active] * self.cooling(np.full(steps.shape, self.time_ticks),
                                                           self.time_ticks + 0.5 * steps) + p.du_dt[active] * kh)
            if self.conserve_momentum:
                self._count_impulse(p, active, kh, kg)

    def kick_close(self, p, active):
        """Second half kick of the steps ending now; returns their (t_begin, t_end) in ticks."""
        rows = _rows(active)
        t_begin, t_end = p.t_begin[rows], p.t_end[rows]
        for block in _blocks(rows):
            active, t_b, t_e = rows[block], t_begin[block], t_end[block]
            kh, kg = self.kicks(0.5 * (t_b + t_e), t_e)
            p.vel[active] = self._kicked(p, active, p.vel_half[active], kh, kg)
            p.u[active] = p.u_half[active] * self.cooling(0.5 * (t_b + t_e), t_e) + p.du_dt[active] * kh
            if self.conserve_momentum:
                self._count_impulse(p, active, kh, kg)
        return t_begin, t_end

    def _kicked(self, p, active, vel, kh, kg):
        """Velocities `vel` of the particles in `active` after their kicks: dv = a kh (+ a_grav kg),
        added to dx/dt, or to the covariant momentum about a relativistic hole (its `kicked`)."""
        if self.momentum_hole is not None:
            dv = p.acc[active] * kh[:, None]
            if self.split_gravity:
                dv += p.acc_grav[active] * kg[:, None]
            return self.momentum_hole.kicked(p.pos[active], vel, dv)
        out = vel + p.acc[active] * kh[:, None]       # (in this order, as drift_and_predict's prediction)
        if self.split_gravity:
            out += p.acc_grav[active] * kg[:, None]
        return out

    def _count_impulse(self, p, active, kh, kg):
        mass = p.mass[active]
        self.impulse += (mass * kh) @ p.acc[active]
        if self.split_gravity:
            self.impulse += (mass * kg) @ p.acc_grav[active]

    def remove_net_impulse(self, state):
        """At a synchronisation (every particle's step ends now; called after the closing kicks), shift
        every velocity by -P/M, P the net impulse of the kicks since the last one (collective).

        Self-gravity and pressure conserve momentum pair by pair, but with individual steps the two
        halves of a pair's impulse are applied at different times with different forces: the star's
        centre of mass gains a spurious dP, and in the hole's frame the orbital energy changes by
        V . dP, with V the orbital speed (~100 times the star's own speeds for a 1e6 M_sun hole),
        which dominates the energy error.  The shift is Galilean: the star's internal motion is
        untouched (the tidal field changes by dP/M across the star's size over the interval).  About
        a relativistic hole it is the same uniform shift of the covariant momenta (its `kicked`)."""
        if not self.conserve_momentum:
            return
        p = state.particles
        last = state.comm.allreduce(int(p.t_end.max(initial=-1)), "max")
        if last != self.time_ticks:
            return
        impulse = state.comm.sum(self.impulse)
        mass = state.comm.sum(float(p.mass.sum()))
        if mass > 0.0:
            if self.momentum_hole is not None:
                p.vel[:] = self.momentum_hole.kicked(p.pos, p.vel, np.broadcast_to(-impulse / mass, p.vel.shape))
            else:
                p.vel -= impulse / mass
        self.impulse[:] = 0.0

    def open_all_at_output(self, p):
        """At an output every particle is at a step boundary: record the steps about to open."""
        p.t_begin[:] = self.time_ticks
        p.t_end[:] = self.time_ticks + self.dt_ticks(p.bin)

    # -- bins ------------------------------------------------------------------------------
    def assign_bins(self, state, active, dt, hydro=None):
        """Bins of the particles whose steps start now (all in `active`) from their longest
        allowed steps dt (time variable, > 0; 0 marks a collapse), then global steps or the
        limiter and its wake-ups, and alignment to the timeline."""
        p = state.particles
        # the same operations as one expression, in place: two arrays of the active set's length, not six
        collapsed = ~(dt > 0.0)
        x = np.where(collapsed, 1.0, dt)
        np.divide(self.dt_max, x, out=x)
        np.log2(x, out=x)
        x -= 1e-12
        np.ceil(x, out=x)
        x[collapsed] = self.max_bins + 1
        bins = x.astype(np.int64)
        del x
        np.maximum(bins, 0, out=bins)
        message = None
        if bins.max(initial=0) > self.max_bins:
            i = np.flatnonzero(active)[int(np.argmax(bins))]
            message = (f"step {state.step_number}, t = {self.time:.6g}: particle ID {int(p.ids[i])} needs a time "
                       f"step {dt.min():.3g} below dt_max / 2**integrator.max_bins = "
                       f"{self.dt_max / 2 ** self.max_bins:.3g}; the time step collapsed")
        state.comm.raise_if_any(message)
        new = p.bin.copy()
        new[active] = bins
        if self.global_steps:
            top = int(new[active].max(initial=0))
            new[:] = state.comm.allreduce(top, "max")
        elif self.limiter and hydro is not None and hydro.has_lists:
            self.wake(p, hydro.limit_bins(active, new))
        # a step must start on a multiple of its length
        mine = new[active].astype(np.int64)
        while True:
            misaligned = self.time_ticks % np.left_shift(np.int64(1), self.max_bins - mine) != 0
            if not misaligned.any():
                break
            mine[misaligned] += 1
        if mine.max(initial=0) > self.max_bins:
            from treesph.errors import RunError

            raise RunError(f"step {state.step_number}: time bins exceed integrator.max_bins = {self.max_bins}")
        p.bin[active] = mine

    def wake(self, p, wake):
        """End the steps of inactive particles early (Durier & Dalla Vecchia 2012).

        The step [t_begin, t_end) of a woken particle is cut to end at the next
        boundary of its new bin; its mid-step velocity and energy (and the drift
        done so far) are corrected to what the shorter step would have given.
        """
        woken = wake >= 0
        if not woken.any():
            return
        dt_new = self.dt_ticks(wake[woken])
        t_end = (self.time_ticks // dt_new + 1) * dt_new
        t_end = np.minimum(t_end, p.t_end[woken])
        t_b = p.t_begin[woken]
        # the first half kick should have reached the middle of the shorter step
        mid_old = 0.5 * (t_b + p.t_end[woken])
        mid_new = 0.5 * (t_b + t_end)
        kh, kg = self.kicks(mid_old, mid_new)
        dv = p.acc[woken] * kh[:, None]
        if self.split_gravity:
            dv += p.acc_grav[woken] * kg[:, None]
        if self.conserve_momentum:
            self.impulse += p.mass[woken] @ dv        # (the momentum kick, as _count_impulse counts it)
        if self.momentum_hole is not None:
            # (the kick at the current position: the step's drift so far is corrected below in dx/dt)
            moved = self.momentum_hole.kicked(p.pos[woken], p.vel_half[woken], dv)
            dv = moved - p.vel_half[woken]
        p.vel_half[woken] += dv
        drifted = (self.timeline.drift(self.tau(t_b), self.tau(self.time_ticks)) if self.timeline.cosmological
                   else self.tau(self.time_ticks) - self.tau(t_b))
        p.pos[woken] += dv * np.asarray(drifted)[:, None]
        p.u_half[woken] = p.u_half[woken] * self.cooling(mid_old, mid_new) + p.du_dt[woken] * kh
        p.t_end[woken] = t_end
        p.bin[woken] = wake[woken]
