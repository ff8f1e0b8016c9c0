"""What a run reports and checks: energies, momentum, the virial ratio, progress lines, the
summary, and the stop on the first non-finite quantity.

Every sum here is collective (a `Communicator` sum: the value itself on one
rank).  The total energy is kinetic + thermal + the potential energy of each
component that has one (self-gravity's 1/2 sum m phi, an external
potential's sum m phi); the errors are relative to the energy and momentum
at t = 0 (restarts carry that reference in their snapshot).
"""
import functools
import time as wallclock

import numpy as np

from treesph.errors import RunError


class Diagnostics:
    def __init__(self, sim):
        self.sim = sim
        self.potentials = [c for c in sim.components if hasattr(c, "energy")]

    @property
    def state(self):
        return self.sim.state

    # -- conserved quantities ----------------------------------------------------------------
    def total_energy(self):
        p = self.state.particles
        e = np.sum(p.mass * (0.5 * np.einsum("ij,ij->i", p.vel, p.vel) + p.u))
        for component in self.potentials:
            e += component.energy(p)
        return float(self.state.comm.sum(e))

    def virial_ratio(self):
        """E_kin / |E_grav| (self-gravity and any external potential; collective)."""
        p = self.state.particles
        comm = self.state.comm
        kinetic = float(comm.sum(0.5 * np.sum(p.mass * np.einsum("ij,ij->i", p.vel, p.vel))))
        grav = 0.0
        for component in self.potentials:
            grav += component.energy(p)
        grav = float(comm.sum(grav))
        return kinetic / abs(grav) if grav != 0.0 else float("inf")

    def total_momentum(self):
        p = self.state.particles
        return np.asarray(self.state.comm.sum((p.mass[:, None] * p.vel).sum(axis=0)))

    def conservation(self, reference):
        """Relative energy error and momentum error (relative to sum m |v|) against t = 0 (collective)."""
        p = self.state.particles
        e0 = reference.get("energy", None)
        e = self.total_energy()
        e0 = e if e0 is None else e0
        de = (e - e0) / abs(e0) if e0 != 0 else 0.0
        scale = float(self.state.comm.sum(np.sum(p.mass * np.linalg.norm(p.vel, axis=1)))) or 1.0
        dp = np.linalg.norm(self.total_momentum() - reference.get("momentum", 0.0)) / scale
        return de, float(dp)

    def bin_range(self):
        p = self.state.particles
        comm = self.state.comm
        lo, hi = int(p.bin.min(initial=99)), int(p.bin.max(initial=-1))
        return int(comm.allreduce(lo, "min")), int(comm.allreduce(hi, "max"))

    # -- lines -----------------------------------------------------------------------------
    def clock(self, tau=None):
        stepper = self.sim.stepper
        tau = stepper.time if tau is None else tau
        if stepper.timeline.cosmological:
            a = float(stepper.timeline.a(tau))
            return f"a = {a:.5g} (z = {1.0 / a - 1.0:.4g})"
        physical = self.physical_time(tau)
        return f"t = {tau:.5g}" + (f" = {physical}" if physical else "")

    #: the units a physical time is shown in, each up to the first time it is worth the next
    #: (unit, the end time below which it is used), the seconds from astropy (yr: the Julian year)
    TIME_UNITS = (("s", "2 min"), ("min", "2 h"), ("h", "2 d"), ("d", "1 yr"), ("yr", "1 Myr"), ("Myr", "1 Gyr"),
                  ("Gyr", None))

    def physical_time(self, tau):
        """Code time `tau` in the unit that suits the run's end time ('1.47 h'), or None when the
        scene's units are not physical ones (then code time is all there is)."""
        unit = self._time_unit
        if unit is None:
            return None
        seconds, name, scale = unit
        return f"{tau * seconds / scale:.4g} {name}"

    @functools.cached_property
    def _time_unit(self):
        """(seconds per code time unit, the shown unit's name, its seconds) when the scene's units are
        physical ones, else None."""
        from treesph.io.snapshot import physical_units

        scene = self.sim.scene
        if not physical_units(scene):
            return None
        units = scene["units"]
        seconds = float(units["length_in_cm"]) / float(units["velocity_in_cm_per_s"])
        end = float(self.sim.stepper.end_ticks * self.sim.stepper.tick) * seconds
        import astropy.units as u

        name = next(unit for unit, below in self.TIME_UNITS if below is None or end < u.Quantity(below).to_value(u.s))
        return seconds, name, u.Unit(name).to(u.s)

    def errors(self, de, dp):
        # the energy of a comoving run is not conserved (no Layzer-Irvine term is tracked)
        parts = [] if self.sim.stepper.timeline.cosmological else [f"dE/E = {de:.2e}"]
        if dp is not None and self.sim.external is None:   # an external potential takes momentum
            parts.append(f"dp = {dp:.2e}")
        return ", ".join(parts)

    def step_range(self):
        """(shortest, longest) time step in use (collective)."""
        lo, hi = self.bin_range()
        dt_max = self.sim.stepper.dt_max
        return dt_max / 2 ** hi, dt_max / 2 ** lo

    def _steps(self):
        return "dt = [{:.3g}, {:.3g}]".format(*self.step_range())

    def output_line(self, path):
        de, dp = self.sim.conservation()
        files = self.sim.output.files
        # a multi-file set by its base name, which load, --restart and info accept
        name = path.name if files == 1 else f"{path.name.removesuffix('.0.hdf5')}.hdf5 ({files} files)"
        return f"output {name}: {self.clock()}, step {self.sim.step_number}, {self._steps()}, {self.errors(de, dp)}"

    #: printed once at the start: what the progress lines' columns are
    LEGEND = ("progress lines: simulated time (code units, and physical where the scene has them; % of the end "
              "time), step count, dt = [shortest, longest] "
              "time step in use, rates since the start, wall time, ETA from the last interval's rate (the step "
              "varies: a guide, not a promise), dE/E = (E - E0) / |E0|, the total energy (kinetic + thermal + "
              "potential) against t = 0, with velocities predicted to the current time between kicks")

    def progress_record(self, wall, steps, eta):
        """The numbers of a progress line (a dict; also the --log record)."""
        sim = self.sim
        stepper = sim.stepper
        de, _ = sim.conservation()
        updates = float(self.state.comm.sum(float(sim.updates)))
        dt_min, dt_max = self.step_range()
        record = {"step": sim.step_number, "time": float(stepper.time),
                  "end_time": float(stepper.end_ticks * stepper.tick),
                  "fraction": stepper.time_ticks / max(stepper.end_ticks, 1), "wall_s": wall,
                  "steps_per_s": steps / max(wall, 1e-9), "updates": int(updates),
                  "updates_per_s": updates / max(wall, 1e-9), "eta_s": eta,
                  "dt_min": dt_min, "dt_max": dt_max}
        if stepper.timeline.cosmological:
            record["scale_factor"] = float(stepper.timeline.a(float(stepper.time)))
        else:
            record["energy_error"] = de
            if self._time_unit is not None:
                record["time_seconds"] = record["time"] * self._time_unit[0]
        return record

    def brief_progress(self, label, record):
        """The one-line progress of a quiet preparatory run (a star's relaxation, a glass): how far,
        how long still (at most: such a run may stop early, once it has settled)."""
        eta = record["eta_s"]
        return (f"treesph:   {label}: {100.0 * record['fraction']:.0f}% of its end time, step {record['step']}, "
                f"wall {_duration(record['wall_s'])}" + ("" if eta is None else f", at most {_duration(eta)} to go"))

    def progress(self, record):
        eta = record["eta_s"]
        eta = "ETA --" if eta is None else f"ETA {_duration(eta)}"
        return (f"  {self.clock()} ({100.0 * record['fraction']:.1f}% of end "
                f"{self.clock(record['end_time'])}), step {record['step']}, "
                f"dt = [{record['dt_min']:.3g}, {record['dt_max']:.3g}], {record['steps_per_s']:.1f} steps/s, "
                f"{record['updates_per_s']:.3g} updates/s, wall {_duration(record['wall_s'])}, {eta}, "
                f"{self.errors(record.get('energy_error', 0.0), None)}")

    def summary(self, wall):
        sim = self.sim
        de, dp = sim.conservation()
        updates = int(self.state.comm.sum(float(sim.updates)))
        parts = ", ".join(f"{k} {v:.2f} s" for k, v in sim.timings.items())
        comm = self.state.comm
        ranks = f" on {comm.size} ranks (rank 0's split)" if comm.parallel else ""
        return (f"done: {self.clock()}, {sim.step_number} steps, {updates} particle updates in "
                f"{wall:.1f} s ({updates / max(wall, 1e-9):.3g} updates/s){ranks}; {self.errors(de, dp)}; {parts}")


def _duration(seconds):
    """12.3 s, 4 min 05 s, 2 h 03 min."""
    seconds = max(float(seconds), 0.0)
    if seconds < 60.0:
        return f"{seconds:.1f} s"
    if seconds < 3600.0:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class RunLog:
    """`treesph run --log FILE`: one JSON object per line (rank 0 writes), for batch jobs and
    scripts -- events "start", "progress", "output", "checkpoint", "done", "error".  The file is
    appended to (a restart continues its run's log); each line is flushed as it is written."""

    def __init__(self, path, comm):
        import json

        self._json = json
        self.path = path
        self.file = open(path, "a", encoding="utf-8") if comm.rank == 0 else None

    def write(self, event, **fields):
        if self.file is None:
            return
        record = {"event": event, "unix_time": wallclock.time()} | fields
        self.file.write(self._json.dumps(record, default=float) + "\n")
        self.file.flush()

    def close(self):
        if self.file is not None:
            self.file.close()
            self.file = None


class Health:
    """Stop on the first non-finite quantity, naming the step, the particle, the quantity and
    the last good snapshot (collective: every rank stops together)."""

    #: in the order a NaN spreads: a particle's own state first, then what its neighbours computed from it
    QUANTITIES = ("u", "vel", "rho", "h", "pressure", "sound_speed", "alpha", "balsara", "acc", "du_dt")

    def __init__(self, sim):
        self.sim = sim

    def check_positions(self):
        p = self.sim.state.particles
        pos = p.pos[:, :p.dim]
        bad = ~np.isfinite(pos).all(axis=1) if not np.isfinite(p.pos).all() else None
        self._collective_fail("position", bad)

    def check(self, active):
        """Every quantity of QUANTITIES, then one collective for all of them (a step with
        individual time steps is short: ten collectives per step would cost more than the check)."""
        p = self.sim.state.particles
        message = None
        rows = np.flatnonzero(active)
        for name in self.QUANTITIES:
            values = getattr(p, name, None)
            if values is None:
                continue        # an optional field this scene does not model (balsara)
            # u and v are predicted for every particle, the rest computed for the active ones only
            # (indices, not a mask: a step with individual time steps touches few of the N)
            if np.isfinite(values if name in ("u", "vel") else values[rows]).all():
                continue        # the common case needs no per-particle mask
            bad = ~np.isfinite(values.reshape(p.n, -1)).all(axis=1)
            if name not in ("u", "vel"):
                bad &= active  # inactive particles keep last step's values; checked when active
            if bad.any():
                message = self._message(name, bad)
                break
        self.sim.state.comm.raise_if_any(message)

    def _collective_fail(self, quantity, bad):
        message = None
        if bad is not None:
            message = self._message(quantity, bad)
        self.sim.state.comm.raise_if_any(message)

    def _message(self, quantity, bad):
        sim = self.sim
        p = sim.state.particles
        i = int(np.flatnonzero(bad)[0])
        value = getattr(p, quantity if quantity != "position" else "pos")[i]
        last = sim.output.number - 1
        return (f"step {sim.step_number}, t = {sim.time:.6g}: particle ID {int(p.ids[i])} has a non-finite "
                f"{quantity} ({np.array2string(np.atleast_1d(value), precision=4)}); "
                f"{int(bad.sum())} particle(s) affected.  The last good snapshot is "
                f"{sim.output.path(last) if last >= 0 else 'none'}")


class Clock:
    """Wall-clock bookkeeping of a run's loop."""

    def __init__(self):
        self.start = self.last_progress = wallclock.perf_counter()

    def due(self, interval):
        now = wallclock.perf_counter()
        return now - self.last_progress >= interval

    def mark(self):
        now = wallclock.perf_counter()
        self.last_progress = now
        return now - self.start


__all__ = ["Diagnostics", "Health", "RunError", "RunLog"]
