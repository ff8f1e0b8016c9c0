"""The simulation loop: only the physics a scene switched on.

Kick-drift-kick leapfrog with hierarchical power-of-two block time steps
(individual time steps).  The timeline is integer: a particle in bin b has
dt = dt_max / 2**b, and its steps start on multiples of its dt, so all
particles meet at every multiple of dt_max (outputs are such multiples).

One step of the loop:
1. advance to the earliest step end, drifting every particle with its
   mid-step velocity; predict v and u of every particle at that time, and rho
   and h of inactive ones (drho/dt = -rho div v), as GADGET-2 does;
2. build one tree; compute density and forces of the active particles;
3. close their steps (second half kick), choose new bins (Courant, acceleration,
   Saitoh & Makino limiter, wake-up of neighbours whose steps are too long),
   write a snapshot if this is an output time, open the new steps (first half
   kick).
"""
import json
import math
import pathlib
import sys
import time as wallclock

import numpy as np

from treesph import validate
from treesph.config import load_scene, validate_scene
from treesph.errors import RunError
from treesph.hydro.scheme import SPHScheme
from treesph.integrate.drift import drift_and_predict
from treesph.integrate.timesteps import limit_bins
from treesph.io.snapshot import GAS_FIELDS, Snapshot, write_snapshot
from treesph.particles import ParticleSet
from treesph.tree.api import DEFAULT_LEAF_SIZE, DEFAULT_GRAVITY_GROUP, SPLINE_SUPPORT_PER_EPS, _root_box
from treesph.tree.hot import HashedOctTree


class Simulation:
    """A run of a scene.  `Simulation.from_scene(path)`, then `sim.run()`; `sim.particles` holds the arrays."""

    def __init__(self, scene, particles, periods, info=None, *, time_ticks=0, output_number=0,
                 step_number=0, reference=None, restarted=False, quiet=False):
        self.scene = scene
        self.particles = particles
        self.dim = scene["scene"]["dimension"]
        self.periods = np.asarray(periods, dtype=np.float64)
        self.info = info or {}
        self.quiet = quiet
        phys = scene["physics"]
        if phys["boundary"] == "open":
            self.periods[:] = np.inf
        self.box3 = np.zeros(3)
        self.box3[:self.dim] = np.where(np.isfinite(self.periods), self.periods, 0.0)
        self.hydro = SPHScheme(scene, self.box3) if phys["hydro"] == "sph" else None
        self.gravity = phys["gravity"] if phys["gravity"] != "none" else None
        integ = scene["integrator"]
        run = scene["run"]
        self.max_bins = integ["max_bins"]
        self.out_interval = run["output_interval"]
        self.n_outputs = int(round(run["end_time"] / self.out_interval))  # whole: checked in config
        # dt_max: the output interval halved until it is below integrator.max_timestep
        k = 0
        if integ["max_timestep"] > 0.0:
            while self.out_interval / 2 ** k > integ["max_timestep"]:
                k += 1
        self.dt_max = self.out_interval / 2 ** k
        self.ticks_per_dt_max = 2 ** self.max_bins
        self.ticks_per_output = self.ticks_per_dt_max * 2 ** k
        self.tick = self.dt_max / self.ticks_per_dt_max
        self.time_ticks = int(time_ticks)
        self.output_number = int(output_number)
        self.step_number = int(step_number)
        self.output_dir = pathlib.Path(run["output_dir"])
        self.reference = reference or {}
        self._restarted = restarted
        self._initialised = False
        self._tree = None
        self._tree_step = -1
        self.timings = {"tree": 0.0, "hydro": 0.0, "gravity": 0.0, "integrate": 0.0, "output": 0.0}
        self.updates = 0

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_scene(cls, path, sets=(), quiet=False, **overrides):
        """Read and validate a scene file, build its initial conditions.

        overrides: section=dict, e.g. ``run={"end_time": 0.1}``; sets: strings
        "section.key=value" as on the command line.
        """
        scene = load_scene(path, sets=sets, overrides=overrides)
        return cls.from_config(scene, quiet=quiet)

    @classmethod
    def from_config(cls, scene, quiet=False):
        from treesph.scenes import GENERATORS

        generator = GENERATORS[scene["scene"]["initial_conditions"]]
        particles, periods, info = generator.build(scene)
        return cls(scene, particles, periods, info, quiet=quiet)

    @classmethod
    def from_snapshot(cls, path, sets=(), quiet=False, **overrides):
        """Continue a run from any of its snapshots (overrides as in `from_scene`)."""
        from treesph.config import apply_override, parse_set

        snap = Snapshot(path)
        scene = snap.scene
        raw = json.loads(json.dumps(scene))
        for expression in sets:
            keys, value = parse_set(expression)
            apply_override(raw, keys, value)
        for section, values in overrides.items():
            for key, value in values.items():
                apply_override(raw, [section, key], value)
        scene = validate_scene(raw, str(path), default_name=scene["scene"]["name"])
        p = ParticleSet(snap.n, scene["scene"]["dimension"])
        for dataset, field in GAS_FIELDS.items():
            values = snap.raw[dataset]
            getattr(p, field)[...] = values.reshape(getattr(p, field).shape)
        h = snap.header
        periods = np.asarray(h["BoxLengths"][:p.dim], dtype=np.float64)
        periods = np.where(periods > 0, periods, np.inf)
        if int(h["treesph_max_bins"]) != scene["integrator"]["max_bins"]:
            raise ValueError("integrator.max_bins cannot change on a restart (the timeline depends on it)")
        reference = {"energy": float(h["treesph_reference_energy"]),
                     "momentum": np.asarray(h["treesph_reference_momentum"], dtype=np.float64)}
        sim = cls(scene, p, periods, time_ticks=int(h["treesph_time_ticks"]),
                  output_number=int(h["treesph_output_number"]) + 1, step_number=int(h["treesph_step"]),
                  reference=reference, restarted=True, quiet=quiet)
        if not math.isclose(sim.tick, float(h["treesph_tick"]), rel_tol=1e-15):
            raise ValueError("the output interval or max time step changed since the snapshot was written; "
                             "a restart must keep the timeline (run.output_interval, integrator.max_timestep)")
        return sim

    # -- properties ----------------------------------------------------------------------
    @property
    def time(self):
        return self.time_ticks * self.tick

    @property
    def end_ticks(self):
        return self.n_outputs * self.ticks_per_output

    def dt_ticks(self, bins):
        return np.left_shift(np.int64(1), (self.max_bins - bins.astype(np.int64)))

    # -- the physics of one force evaluation -----------------------------------------------
    #: rebuild the tree (new keys, new order) when this fraction of particles is active,
    #: or after this many steps; in between, refit the boxes and moments of the old one
    REBUILD_ACTIVE_FRACTION = 0.05
    REBUILD_AFTER_STEPS = 16

    def _build_tree(self, active_fraction=1.0):
        """The tree of this step and whether it was rebuilt (particles then reordered)."""
        t0 = wallclock.perf_counter()
        p = self.particles
        pos = p.pos[:, :self.dim]
        if not np.isfinite(p.pos).all():
            self._fail("position", ~np.isfinite(pos).all(axis=1))
        if (self._tree is not None and active_fraction < self.REBUILD_ACTIVE_FRACTION
                and self.step_number - self._tree_step < self.REBUILD_AFTER_STEPS):
            self._tree.refit(p.pos)
            self.timings["tree"] += wallclock.perf_counter() - t0
            return self._tree, False
        self._tree_step = self.step_number
        lo, size = _root_box(pos, self.periods)
        tree = HashedOctTree(p.pos, p.mass, self.dim, lo, size, self.box3, DEFAULT_LEAF_SIZE, tiebreak=p.ids)
        order = tree.order
        if not np.array_equal(order, np.arange(p.n)):
            p.reorder(order)
        self._tree = tree
        self.timings["tree"] += wallclock.perf_counter() - t0
        return tree, True

    def _compute(self, active):
        """Density, forces and gravity of the active particles; every particle's state is current."""
        p = self.particles
        fraction = 1.0 if active is None else active.mean()
        tree, rebuilt = self._build_tree(fraction)
        if active is None:
            active = np.ones(p.n, dtype=bool)
        elif rebuilt:
            active = active[tree.order]  # the particles were put in the new key order
        p.acc[active] = 0.0
        if self.hydro is not None:
            t0 = wallclock.perf_counter()
            self.hydro.compute(p, tree, active)
            self.timings["hydro"] += wallclock.perf_counter() - t0
        else:
            p.du_dt[active] = 0.0
        if self.gravity is not None:
            t0 = wallclock.perf_counter()
            self._gravity(tree, active)
            self.timings["gravity"] += wallclock.perf_counter() - t0
        self.updates += int(active.sum())
        self._check_finite(active)
        return active

    def _gravity(self, tree, active):
        g = self.scene["gravity"]
        p = self.particles
        support = np.full(p.n, SPLINE_SUPPORT_PER_EPS * g["softening"])
        if self.gravity == "tree":
            from treesph.gravity.walk import tree_gravity

            ref = p.acc.copy() if g["criterion"] == "sw" and self._initialised else None
            if g["criterion"] == "sw" and ref is None:
                ref, _, _, _ = tree_gravity(tree, support, g["G"], 0.7, "bh", 0.0, None, DEFAULT_GRAVITY_GROUP)
            acc, pot, _, _ = tree_gravity(tree, support, g["G"], g["theta"], g["criterion"], g["tolerance"],
                                          ref if g["criterion"] == "sw" else None, DEFAULT_GRAVITY_GROUP)
        else:
            from treesph.gravity.direct import direct_sum

            targets = np.flatnonzero(active).astype(np.int64)
            acc_t, pot_t = direct_sum(p.pos, p.mass, support, targets, g["G"])
            acc = np.zeros((p.n, 3))
            pot = np.zeros(p.n)
            acc[targets], pot[targets] = acc_t, pot_t
        p.acc[active] += acc[active]
        p.potential[active] = pot[active]

    def _check_finite(self, active):
        """Stop on the first non-finite quantity, in the order a NaN spreads (a particle's own
        state first, then what its neighbours computed from it), so the origin is named."""
        p = self.particles
        for name in ("u", "vel", "rho", "h", "pressure", "acc", "du_dt"):
            values = getattr(p, name)
            if np.isfinite(values).all():  # the common case, without a per-particle mask
                continue
            bad = ~np.isfinite(values.reshape(p.n, -1)).all(axis=1)
            if name not in ("u", "vel"):
                bad &= active  # inactive particles keep last step's values; they are checked when active
            if bad.any():
                self._fail(name, bad)

    def _fail(self, quantity, bad):
        p = self.particles
        i = int(np.flatnonzero(bad)[0])
        value = getattr(p, quantity if quantity != "position" else "pos")[i]
        last = self.output_number - 1
        raise RunError(f"step {self.step_number}, t = {self.time:.6g}: particle ID {int(p.ids[i])} has a non-finite "
                       f"{quantity} ({np.array2string(np.atleast_1d(value), precision=4)}); "
                       f"{int(bad.sum())} particle(s) affected.  The last good snapshot is "
                       f"{self.output_dir / f'snapshot_{last:04d}.hdf5' if last >= 0 else 'none'}")

    # -- time steps ------------------------------------------------------------------------
    def _new_bins(self, active):
        """Bins for the particles whose steps start now (they are all in `active`)."""
        p = self.particles
        integ = self.scene["integrator"]
        dt = np.full(int(active.sum()), self.dt_max)
        if self.hydro is not None:
            dt = np.minimum(dt, self.hydro.timestep(p, active))
        amag = np.linalg.norm(p.acc[active], axis=1)
        length = p.h[active] if self.hydro is not None else np.full(dt.size, max(
            SPLINE_SUPPORT_PER_EPS * self.scene["gravity"]["softening"], 1e-300))
        with np.errstate(divide="ignore"):
            dt = np.minimum(dt, integ["acceleration_factor"] * np.sqrt(length / amag))
        bins = np.ceil(np.log2(self.dt_max / dt) - 1e-12).astype(np.int64)
        bins = np.maximum(bins, 0)
        if bins.max(initial=0) > self.max_bins:
            i = np.flatnonzero(active)[int(np.argmax(bins))]
            raise RunError(f"step {self.step_number}, t = {self.time:.6g}: particle ID {int(p.ids[i])} needs a time "
                           f"step {dt.min():.3g} below dt_max / 2**integrator.max_bins = "
                           f"{self.dt_max / 2 ** self.max_bins:.3g}; the time step collapsed")
        new = p.bin.copy()
        new[active] = bins
        if integ["timestep"] == "global":
            new[:] = new[active].max()
        elif integ["limiter"] and self.hydro is not None and self.hydro.offsets is not None:
            wake = np.empty(p.n, dtype=np.int16)
            limit_bins(active.view(np.uint8), new, self.hydro.offsets, self.hydro.index, 2, wake)
            self._wake(active, wake)
        # a step must start on a multiple of its length
        mine = new[active].astype(np.int64)
        while True:
            misaligned = self.time_ticks % np.left_shift(np.int64(1), self.max_bins - mine) != 0
            if not misaligned.any():
                break
            mine[misaligned] += 1
        if mine.max(initial=0) > self.max_bins:
            raise RunError(f"step {self.step_number}: time bins exceed integrator.max_bins = {self.max_bins}")
        p.bin[active] = mine

    def _wake(self, active, wake):
        """End the steps of inactive particles early (Durier & Dalla Vecchia 2012).

        The step [t_begin, t_end) of a woken particle is cut to end at the next
        boundary of its new bin; its mid-step velocity and energy (and the drift
        done so far) are corrected to what the shorter step would have given.
        """
        p = self.particles
        woken = wake >= 0
        if not woken.any():
            return
        dt_new = self.dt_ticks(wake[woken])
        t_end = (self.time_ticks // dt_new + 1) * dt_new
        t_end = np.minimum(t_end, p.t_end[woken])
        old = (p.t_end[woken] - p.t_begin[woken]) * self.tick
        new = (t_end - p.t_begin[woken]) * self.tick
        elapsed = (self.time_ticks - p.t_begin[woken]) * self.tick
        dv = p.acc[woken] * (0.5 * (new - old))[:, None]
        p.vel_half[woken] += dv
        p.pos[woken] += dv * elapsed[:, None]
        du = p.du_dt[woken] * 0.5 * (new - old)
        p.u_half[woken] += du
        p.t_end[woken] = t_end
        p.bin[woken] = wake[woken]

    # -- the loop ----------------------------------------------------------------------------
    def _kick_open(self, active):
        """First half kick of the steps starting now."""
        p = self.particles
        dt = self.dt_ticks(p.bin[active]) * self.tick
        p.t_begin[active] = self.time_ticks
        p.t_end[active] = self.time_ticks + self.dt_ticks(p.bin[active])
        p.vel_half[active] = p.vel[active] + p.acc[active] * (0.5 * dt)[:, None]
        p.u_half[active] = p.u[active] + p.du_dt[active] * 0.5 * dt

    def _kick_close(self, active):
        """Second half kick of the steps ending now."""
        p = self.particles
        dt = (p.t_end[active] - p.t_begin[active]) * self.tick
        p.vel[active] = p.vel_half[active] + p.acc[active] * (0.5 * dt)[:, None]
        p.u[active] = p.u_half[active] + p.du_dt[active] * 0.5 * dt
        if self.hydro is not None:
            self.hydro.update_alpha(p, active, dt)

    def _initialise(self):
        p = self.particles
        self.output_dir.mkdir(parents=True, exist_ok=True)
        if self.hydro is not None and not self._restarted:
            self.hydro.initialise(p)
        if not self._restarted:
            active = self._compute(None)
            self._new_bins(active)
            self.reference = {"energy": self.total_energy(), "momentum": self.total_momentum()}
            self._output()
        else:
            active = np.ones(p.n, dtype=bool)
        self._kick_open(active)
        self._initialised = True
        self._wall_start = wallclock.perf_counter()
        self._last_progress = self._wall_start
        self._steps_at_start = self.step_number

    def step(self):
        """Advance to the next step end of the earliest particles."""
        p = self.particles
        t0 = wallclock.perf_counter()
        t_next = int(p.t_end.min())
        dt = (t_next - self.time_ticks) * self.tick
        self.time_ticks = t_next
        self.step_number += 1
        active = p.t_end == t_next
        # drift everyone; predict v and u of everyone, rho and h of the inactive, at the new time
        drift_and_predict(p.pos, p.vel, p.vel_half, p.acc, p.u, p.u_half, p.du_dt, p.rho, p.h, p.div_v,
                          p.t_begin, p.t_end, active.view(np.uint8), t_next, self.tick, dt, self.box3, self.dim,
                          self.hydro is not None)
        if self.hydro is not None:
            self.hydro.update_eos(p, ~active)  # the active get theirs after the density pass
        self.timings["integrate"] += wallclock.perf_counter() - t0
        active = self._compute(active)
        t0 = wallclock.perf_counter()
        self._kick_close(active)
        self._new_bins(active)
        self.timings["integrate"] += wallclock.perf_counter() - t0
        if self.time_ticks % self.ticks_per_output == 0:
            self._output()
        self._kick_open(active)
        self._progress()

    def run(self, until=None):
        """Run to `until` (default: run.end_time); returns self."""
        if not self._initialised:
            self._initialise()
        end = self.end_ticks if until is None else min(self.end_ticks, int(round(until / self.tick)))
        while self.time_ticks < end:
            self.step()
        if not self.quiet:
            self._summary()
        return self

    # -- diagnostics and output -------------------------------------------------------------
    def total_energy(self):
        p = self.particles
        e = np.sum(p.mass * (0.5 * np.einsum("ij,ij->i", p.vel, p.vel) + p.u))
        if self.gravity is not None:
            e += 0.5 * np.sum(p.mass * p.potential)
        return float(e)

    def total_momentum(self):
        p = self.particles
        return (p.mass[:, None] * p.vel).sum(axis=0)

    def conservation(self):
        """Relative energy error and momentum error (relative to sum m |v|) against t = 0."""
        p = self.particles
        e0 = self.reference.get("energy", self.total_energy())
        de = (self.total_energy() - e0) / abs(e0) if e0 != 0 else 0.0
        scale = np.sum(p.mass * np.linalg.norm(p.vel, axis=1)) or 1.0
        dp = np.linalg.norm(self.total_momentum() - self.reference.get("momentum", 0.0)) / scale
        return de, float(dp)

    def _output(self):
        t0 = wallclock.perf_counter()
        p = self.particles
        # every particle is at a step boundary: record the steps about to open
        p.t_begin[:] = self.time_ticks
        p.t_end[:] = self.time_ticks + self.dt_ticks(p.bin)
        path = self.output_dir / f"snapshot_{self.output_number:04d}.hdf5"
        units = self.scene["units"]
        state = {"time_ticks": self.time_ticks, "tick": self.tick, "output_number": self.output_number,
                 "step": self.step_number, "max_bins": self.max_bins,
                 "reference_energy": self.reference["energy"],
                 "reference_momentum": np.asarray(self.reference["momentum"], dtype=np.float64)}
        support = self.hydro.support if self.hydro is not None else 1.0
        write_snapshot(path, p, time=self.time, scene=self.scene, units=units, support=support,
                       periods=self.periods, state=state)
        self.output_number += 1
        self.timings["output"] += wallclock.perf_counter() - t0
        if not self.quiet:
            de, dp = self.conservation()
            bins = p.bin
            print(f"output {path.name}: t = {self.time:.5g}, step {self.step_number}, dt = "
                  f"[{self.dt_max / 2 ** int(bins.max()):.3g}, {self.dt_max / 2 ** int(bins.min()):.3g}], "
                  f"dE/E = {de:.2e}, dp = {dp:.2e}", flush=True)

    def _progress(self):
        if self.quiet:
            return
        now = wallclock.perf_counter()
        if now - self._last_progress < self.scene["run"]["progress_interval"]:
            return
        self._last_progress = now
        wall = now - self._wall_start
        steps = self.step_number - self._steps_at_start
        de, _ = self.conservation()
        p = self.particles
        print(f"  t = {self.time:.5g} / {self.end_ticks * self.tick:.5g}, step {self.step_number}, "
              f"dt = [{self.dt_max / 2 ** int(p.bin.max()):.3g}, {self.dt_max / 2 ** int(p.bin.min()):.3g}], "
              f"{steps / wall:.1f} steps/s, {self.updates / wall:.3g} updates/s, wall {wall:.1f} s, "
              f"dE/E ~ {de:.1e} (predicted velocities)", flush=True)

    def _summary(self):
        wall = wallclock.perf_counter() - self._wall_start if self._initialised else 0.0
        de, dp = self.conservation()
        parts = ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())
        print(f"done: t = {self.time:.5g}, {self.step_number} steps, {self.updates} particle updates in "
              f"{wall:.1f} s ({self.updates / max(wall, 1e-9):.3g} updates/s); dE/E = {de:.2e}, dp = {dp:.2e}; "
              f"{parts}", file=sys.stdout, flush=True)
