"""The run's snapshots: when the step loop reaches an output time, one GADGET-layout file.

The file holds what each component owns (`datasets`: the integrator's
positions, velocities and step bookkeeping, self-gravity's potential, the
hydro driver's gas state, the external potential's black hole as PartType5)
and, in its Header, the state a restart needs (`treesph_*`: the timeline,
the output and step numbers, the energy and momentum of t = 0).  Under MPI
rank 0 gathers the particles and writes one file; the others wait at a
barrier, so the file is complete before anyone reports it or restarts from it.
"""
import pathlib

import numpy as np

from treesph.io.snapshot import CORE_DATASETS, write_snapshot
from treesph.particles import DARK_MATTER, GAS


class SnapshotOutput:
    def __init__(self, scene, number, comm):
        self.scene = scene
        self.directory = pathlib.Path(scene["run"]["output_dir"])
        #: the number the next snapshot gets
        self.number = int(number)
        self.comm = comm

    def prepare(self):
        if self.comm.rank == 0:
            self.directory.mkdir(parents=True, exist_ok=True)

    def path(self, number=None):
        return self.directory / f"snapshot_{self.number if number is None else number:04d}.hdf5"

    @staticmethod
    def datasets(components):
        """{particle type: dataset names} the components of a run own."""
        gas, dark = list(CORE_DATASETS), list(CORE_DATASETS)
        for component in components:
            gas += getattr(component, "snapshot_datasets", ())
            dark += getattr(component, "snapshot_datasets_all_types", ())
            gas += getattr(component, "snapshot_datasets_all_types", ())
        return {GAS: gas, DARK_MATTER: dark}

    def write(self, sim):
        """Write the snapshot of this output time (collective); returns its path."""
        state, stepper = sim.state, sim.stepper
        p = state.particles
        stepper.open_all_at_output(p)
        path = self.path()
        header = {"time_ticks": stepper.time_ticks, "tick": stepper.tick, "output_number": self.number,
                  "step": state.step_number, "max_bins": stepper.max_bins,
                  "reference_energy": sim.reference["energy"],
                  "reference_momentum": np.asarray(sim.reference["momentum"], dtype=np.float64)}
        groups = {}
        for component in sim.components:
            if hasattr(component, "snapshot_groups"):
                groups.update(component.snapshot_groups())
        whole = self.comm.gather_particles(p)
        if self.comm.rank == 0:
            write_snapshot(path, whole, time=stepper.time, scene=self.scene, units=self.scene["units"],
                           periods=state.periods, state=header, datasets=self.datasets(sim.components),
                           support=sim.hydro.support if sim.hydro is not None else None,
                           cosmology=cosmology_header(stepper, self.scene), groups=groups)
        self.comm.barrier()  # the file is complete before anyone reports or restarts from it
        self.number += 1
        return path


def cosmology_header(stepper, scene):
    """What a comoving run's snapshot records of the background (None in Newtonian runs)."""
    timeline = stepper.timeline
    if not timeline.cosmological:
        return None
    background = timeline.background
    a = float(timeline.a(stepper.time))
    return {"a": a, "omega0": background.Om0, "omega_lambda": background.Ode0, "hubble_param": background.h,
            "age_gyr": float(background.age(1.0 / a - 1.0).to("Gyr").value), "gamma": scene["hydro"]["gamma"],
            "mu": scene["initial_conditions"].get("mu", 1.0), "units": timeline.units}
