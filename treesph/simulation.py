"""The simulation loop: a list of components, only the physics a scene switched on.

`Simulation` owns the particles (`state.py`), the timeline (`integrate/stepper.py`:
kick-drift-kick leapfrog with hierarchical power-of-two block steps) and the
components built once from the scene -- the hydro driver (`hydro/driver.py`),
self-gravity (`gravity/driver.py`), an external potential (`gravity/external.py`),
a relaxation (`integrate/relaxation.py`).  The loop calls whatever each offers of
the small protocol in docs/architecture.md (`compute`, `timestep`, `end_step`,
`energy`, ...), so new physics is a new component, not a branch here.

One step: advance to the earliest step end, let components remove particles
(accretion), drift and predict everyone; rebuild or refit the tree
(`tree/policy.py`) and let the components compute the active particles' forces;
close their steps, choose new bins (`integrate/timestep.py` combines every
component's criterion), write a snapshot at output times, open the new steps.
"""
import pathlib
import time as wallclock

import numpy as np

from treesph.config import load_scene
from treesph.diagnostics import Clock, Diagnostics, Health
from treesph.errors import RunError
from treesph.integrate.cosmology import make_timeline
from treesph.integrate.stepper import BlockStepper
from treesph.integrate.timestep import TimestepCriteria
from treesph.io.output import SnapshotOutput, prepare_directory
from treesph.parallel.comm import communicator
from treesph.state import State
from treesph.tree.policy import TreeBuilder


class Simulation:
    """A run of a scene: `Simulation.from_scene(path)`, then `sim.run()`.

    `sim.particles` is the run's ParticleSet: a struct of arrays in the tree's key
    order (not the input order: use `ids` for identity), holding this rank's share
    under MPI.  The set object stays the same for the whole run, but its arrays are
    replaced when the tree is rebuilt (reordered), particles move between ranks or
    are accreted: keep `sim.particles`, not `sim.particles.rho`, across steps."""

    def __init__(self, scene, particles, periods, info=None, *, time_ticks=0, output_number=0,
                 step_number=0, reference=None, restarted=False, quiet=False, comm=None, overwrite=False,
                 output_checked=False, checkpoint=False):
        self.comm = communicator(comm)
        self.scene = scene
        self.quiet = quiet
        #: a quiet run with a label still prints one short progress line per progress interval
        #: (a star's relaxation before the main run: minutes that would otherwise be silent)
        self.progress_label = None
        #: a RunLog (treesph run --log FILE), or None
        self.log = None
        if not output_checked:
            self._notes(prepare_directory(scene, self.comm, overwrite=overwrite))
        self.dim = scene["scene"]["dimension"]
        self.periods = np.asarray(periods, dtype=np.float64)
        if scene["physics"]["boundary"] == "open":
            self.periods[:] = np.inf
        self.info = info or {}
        self.timeline = make_timeline(scene)
        has_hydro = scene["physics"]["hydro"] != "none"
        self.stepper = BlockStepper(scene, self.timeline, time_ticks, hydro=has_hydro)
        if self.stepper.split_gravity:
            particles.enable("acc_grav")       # comoving runs kick gravity apart (24 B/particle)
        self.state = State(particles, self.comm, self.dim, self.periods, self.stepper, step_number)
        self.hydro = self.gravity = self.external = self.relaxation = None
        if has_hydro:
            from treesph.hydro.driver import HydroDriver

            self.hydro = HydroDriver(scene, self.state.box3, self.comm, self.dim)
            self.hydro.attach(particles)
        from treesph.gravity.driver import make_gravity

        self.gravity = make_gravity(scene, self.timeline, self.comm, self.dim, self.periods)
        if hasattr(self.gravity, "attach"):
            self.gravity.attach(particles, restarted)
        if scene["external"]["kind"] != "none":
            from treesph.gravity.external import make_external

            self.external = make_external(scene)
            if self.external.orbit_in_drift:
                self.stepper.orbit = self.external
                self.stepper.conserve_momentum = scene["integrator"]["conserve_momentum"]
        if scene["relaxation"]["enabled"]:
            from treesph.integrate.relaxation import Relaxation

            self.relaxation = Relaxation(scene, self.info, self.hydro)
        # gravity before hydrodynamics: the walk's merged essential tree is then not alive beside the
        # SPH view's tree, which the limiter needs after both (each pass adds to acc, so the order
        # changes no bit: a + b = b + a); and the relative Salmon-Warren tolerance reads |a_grav|
        # off the rows compute() has just zeroed, before any other component adds to them
        self.components = [c for c in (self.gravity, self.hydro, self.external, self.relaxation) if c is not None]
        self.tree = TreeBuilder(self.comm, self.dim, self.periods, self.state.box3)
        self.criteria = TimestepCriteria(scene, self.components, self.stepper, self.periods, self.dim, has_hydro)
        self.output = SnapshotOutput(scene, output_number, self.comm)
        self.diagnostics = Diagnostics(self)
        self.health = Health(self)
        self.reference = reference or {}
        self._restarted = restarted
        self._open_steps = checkpoint        # a checkpoint's steps are open: no first half kick
        self._initialised = False
        #: set (to a signal's name) to stop at the end of the current step with a checkpoint
        self.stop_request = None
        #: the checkpoint the run stopped with, or None
        self.checkpoint_path = None
        #: set when the last particle has been accreted (the run stops)
        self.emptied = False
        self.timings = {"tree": 0.0, "hydro": 0.0, "gravity": 0.0, "integrate": 0.0, "output": 0.0}
        self.updates = 0

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_scene(cls, path, sets=(), quiet=False, comm=None, overwrite=False, **overrides):
        """Read and validate a scene file, build its initial conditions.

        overrides: section=dict, e.g. ``run={"end_time": 0.1}``; sets: strings
        "section.key=value" as on the command line; comm: an MPI communicator;
        overwrite: replace snapshots already in run.output_dir (else they are refused).
        """
        return cls.from_config(load_scene(path, sets=sets, overrides=overrides), quiet=quiet, comm=comm,
                               overwrite=overwrite)

    @classmethod
    def from_config(cls, scene, quiet=False, comm=None, overwrite=False):
        """A run of a validated scene (`treesph.config.validate_scene`)."""
        from treesph.scenes import GENERATORS

        comm = communicator(comm)
        notes = prepare_directory(scene, comm, overwrite=overwrite)    # before any initial condition is built
        generator = GENERATORS[scene["scene"]["initial_conditions"]]
        if hasattr(generator, "prepare"):
            generator.prepare(scene, comm)      # one-off work the build needs (a relaxed star), collective
        if getattr(generator, "DISTRIBUTED", False):
            # each rank builds only its own share (the first tree build moves them to their domains);
            # a collective build (a random field's distributed FFT) is handed the communicator
            extra = {"comm": comm} if getattr(generator, "BUILD_TAKES_COMM", False) else {}
            particles, periods, info = generator.build(scene, share=(comm.rank, comm.size), **extra)
        else:
            particles, periods, info = generator.build(scene)
            particles = comm.share(particles)
        sim = cls(scene, particles, periods, info, quiet=quiet, comm=comm, output_checked=True)
        sim._notes(notes)
        return sim

    @classmethod
    def from_snapshot(cls, path, sets=(), quiet=False, comm=None, overwrite=False, **overrides):
        """Continue a run from any of its snapshots (overrides as in `from_scene`).  It continues in
        the snapshot's own directory by default, where the snapshots after it are moved aside."""
        from treesph.io.restart import check_restart, read_restart

        comm = communicator(comm)
        scene, particles, periods, snap, state = read_restart(path, sets, overrides, comm)
        notes = prepare_directory(scene, comm, restart=(pathlib.Path(path).parent, state["output_number"] - 1),
                                  overwrite=overwrite)
        sim = cls(scene, particles, periods, restarted=True, quiet=quiet, comm=comm, output_checked=True, **state)
        sim._notes(notes)
        check_restart(sim, snap)
        return sim

    def _notes(self, notes):
        for note in notes:
            self.say(f"output: {note}")

    # -- properties ----------------------------------------------------------------------
    particles = property(lambda self: self.state.particles, doc="the run's ParticleSet (see the class docstring)")
    time = property(lambda self: self.stepper.time, doc="the time variable (t, or a^alpha - a_start^alpha)")
    time_ticks = property(lambda self: self.stepper.time_ticks)
    step_number = property(lambda self: self.state.step_number)
    output_dir = property(lambda self: self.output.directory)
    box3 = property(lambda self: self.state.box3, doc="period per axis, 0 where open")
    damping_time = property(lambda self: self.relaxation.damping_time if self.relaxation is not None else 0.0)

    def total_energy(self):
        return self.diagnostics.total_energy()

    def total_momentum(self):
        return self.diagnostics.total_momentum()

    def virial_ratio(self):
        return self.diagnostics.virial_ratio()

    def conservation(self):
        """Relative energy error and momentum error (relative to sum m |v|) against t = 0 (collective)."""
        return self.diagnostics.conservation(self.reference)

    # -- one force evaluation ---------------------------------------------------------------
    def compute(self, active=None):
        """Density, forces and gravity of the active particles (all if None); every particle's
        state is current.  Returns the active mask (in the particles' new order after a rebuild)."""
        state = self.state
        t0 = wallclock.perf_counter()
        self.health.check_positions()
        rebuilt = self.tree.update(state, 1.0 if active is None else self.comm.mean(active))
        self.timings["tree"] += wallclock.perf_counter() - t0
        p = state.particles
        if active is None:
            active = np.ones(p.n, dtype=bool)
        elif rebuilt:
            # the particles were put in the new key order (and moved between ranks)
            active = p.t_end == self.stepper.time_ticks
        for component in self.components:
            if hasattr(component, "begin"):
                component.begin(state, active)
        rows = np.flatnonzero(active)      # (indices: a mask would cost a pass over all N per array)
        p.acc[rows] = 0.0
        p.work[rows] = 0.0
        p.du_dt[rows] = 0.0
        for component in self.components:
            if hasattr(component, "compute"):
                t0 = wallclock.perf_counter()
                component.compute(state, self.tree, active)
                self.timings[component.timing] += wallclock.perf_counter() - t0
        self.updates += rows.size
        self.health.check(active)
        return active

    def _new_bins(self, active):
        self.stepper.assign_bins(self.state, active, self.criteria(self.state, active), self.hydro)
        if self.hydro is not None:
            self.hydro.bins_assigned()

    def _end_steps(self, active):
        p = self.state.particles
        t_begin, t_end = self.stepper.kick_close(p, active)
        self.stepper.remove_net_impulse(self.state)
        for component in self.components:
            if hasattr(component, "end_step"):
                component.end_step(self.state, active, t_begin, t_end)

    # -- the loop ---------------------------------------------------------------------------
    def initialise(self):
        """Forces, bins and the first snapshot at t = 0 (a restart takes them from its
        snapshot), then the first half kick; `run` and `step` call this when needed."""
        state = self.state
        for component in self.components:
            if hasattr(component, "start"):
                component.start(state, self._restarted)
        if not self._restarted:
            active = self.compute(None)
            self._new_bins(active)
            self.reference = {"energy": self.total_energy(), "momentum": self.total_momentum()}
            self._output()
        else:
            active = np.ones(state.particles.n, dtype=bool)
        if not self._open_steps:
            self.stepper.kick_open(state.particles, active)
        self._initialised = state.initialised = True
        self._clock = Clock()
        self._steps_at_start = state.step_number
        self._ticks_at_progress = self.stepper.time_ticks

    def step(self):
        """Advance to the next step end of the earliest particles."""
        if not self._initialised:
            self.initialise()
        state, stepper = self.state, self.stepper
        t0 = wallclock.perf_counter()
        t_next = stepper.next_time(state)
        dt = stepper.advance(t_next)
        state.step_number += 1
        changed = False
        for component in self.components:
            if hasattr(component, "before_step"):
                changed |= bool(component.before_step(state))
        if changed:
            # the particle set changed: a new tree (and new lists) next
            self.tree.invalidate()
            for component in self.components:
                if hasattr(component, "invalidate"):
                    component.invalidate()
            if self.comm.sum(state.particles.n) == 0:
                # everything has fallen into the hole: the hole's record is the last snapshot
                self.emptied = True
                self._output()
                self.say(f"every particle has been accreted by t = {self.time:.6g}: the run stops")
                return
        active = stepper.drift(state, dt)
        for component in self.components:
            if hasattr(component, "after_drift"):
                component.after_drift(state, active)
        self.timings["integrate"] += wallclock.perf_counter() - t0
        active = self.compute(active)
        t0 = wallclock.perf_counter()
        self._end_steps(active)
        self._new_bins(active)
        self.timings["integrate"] += wallclock.perf_counter() - t0
        if stepper.at_output:
            self._output()
        stepper.kick_open(state.particles, active)
        self._progress()

    @property
    def finished(self):
        """A component asked the run to stop (a relaxation that has converged)."""
        return self.emptied or any(getattr(component, "done", False) for component in self.components)

    def run(self, until=None):
        """Run to `until` (default: run.end_time); returns self."""
        if not self._initialised:
            self.initialise()
        stepper = self.stepper
        end = stepper.end_ticks if until is None else min(stepper.end_ticks, int(round(until / stepper.tick)))
        while stepper.time_ticks < end and not self.finished:
            self.step()
            if self.comm.any(self.stop_request is not None):      # every rank stops at the same step
                self.checkpoint_path = self.output.write(self, checkpoint=True)
                self.say(f"stopped ({self.stop_request or 'another rank was signalled'}) at {self.diagnostics.clock()}, "
                         f"step {self.step_number}: checkpoint {self.checkpoint_path}")
                break
        wall = wallclock.perf_counter() - self._clock.start
        self.summary_line = self.diagnostics.summary(wall)
        self.say(self.summary_line)
        if self.log is not None:
            de, dp = self.conservation()
            self.log.write("checkpoint" if self.checkpoint_path is not None else "done", step=self.step_number,
                           time=float(self.stepper.time), wall_s=wall, energy_error=de, momentum_error=dp,
                           updates=int(self.comm.sum(float(self.updates))), summary=self.summary_line,
                           checkpoint=None if self.checkpoint_path is None else str(self.checkpoint_path))
        return self

    # -- output and progress ---------------------------------------------------------------
    def say(self, text):
        if not self.quiet and self.comm.rank == 0:
            print(text, flush=True)

    def _output(self):
        t0 = wallclock.perf_counter()
        path = self.output.write(self)
        self.tree.invalidate()         # a restart from this snapshot builds a fresh tree: so does this run
        self.timings["output"] += wallclock.perf_counter() - t0
        if self.relaxation is not None:
            self.relaxation.after_output(self)
        if not self.quiet:
            self.say(self.diagnostics.output_line(path))
        if self.log is not None:
            self.log.write("output", path=str(path), step=self.step_number, time=float(self.stepper.time))

    def _progress(self):
        if self.quiet and self.log is None and self.progress_label is None:
            return
        # rank 0's clock decides: the diagnostics are collective
        if not self.comm.bcast(self._clock.due(self.scene["run"]["progress_interval"]), root=0):
            return
        last_wall, last_ticks = self._clock.last_progress - self._clock.start, self._ticks_at_progress
        wall = self._clock.mark()
        ticks = self.stepper.time_ticks
        # the ETA extrapolates the last interval's rate of simulated time (the whole run's average
        # is wrong by the ratio of the steps at the start and now, up to 2^bins)
        rate = (ticks - last_ticks) / max(wall - last_wall, 1e-9)
        eta = (self.stepper.end_ticks - ticks) / rate if rate > 0 else None
        self._ticks_at_progress = ticks
        record = self.diagnostics.progress_record(wall, self.state.step_number - self._steps_at_start, eta)
        if self.progress_label is not None and self.comm.rank == 0:
            print(self.diagnostics.brief_progress(self.progress_label, record), flush=True)
        else:
            self.say(self.diagnostics.progress(record))
        if self.log is not None:
            self.log.write("progress", **record)


__all__ = ["Simulation", "RunError"]
