"""Restarts: a run continued from any of its snapshots.

Every snapshot carries the whole validated scene (`Parameters/scene_json`),
every particle field the run's physics needs, and in its Header the
integrator's state (`treesph_time_ticks`, `treesph_tick`, the output and
step numbers, the energy and momentum of t = 0).  A restart reads them back,
applies the overrides (`--set`) and validates the scene again; each rank
reads a block of rows (any rank count: the first tree build redistributes).
Settings that would change the timeline (the output interval, the maximum
step, the number of bins) are refused.
"""
import json
import math

import numpy as np

from treesph.io.snapshot import OPTIONAL_DATASETS, Snapshot
from treesph.particles import ParticleSet
from treesph.schema import apply_overrides


def read_restart(path, sets, overrides, comm):
    """(scene, particles, periods, snapshot, state) of snapshot `path` for this rank."""
    from treesph.config import validate_scene

    snap = Snapshot(path)
    raw = apply_overrides(json.loads(json.dumps(snap.scene)), sets, overrides)
    scene = validate_scene(raw, str(path), default_name=snap.scene["scene"]["name"])
    # each rank reads a block of rows of each type (the first tree build redistributes)
    particles = ParticleSet.from_fields(snap.particle_fields(comm.rank, comm.size), scene["scene"]["dimension"])
    h = snap.header
    periods = np.asarray(h["BoxLengths"][:particles.dim], dtype=np.float64)
    periods = np.where(periods > 0, periods, np.inf)
    if int(h["treesph_max_bins"]) != scene["integrator"]["max_bins"]:
        raise ValueError("integrator.max_bins cannot change on a restart (the timeline depends on it)")
    state = {"time_ticks": int(h["treesph_time_ticks"]), "output_number": int(h["treesph_output_number"]) + 1,
             "step_number": int(h["treesph_step"]),
             "reference": {"energy": float(h["treesph_reference_energy"]),
                           "momentum": np.asarray(h["treesph_reference_momentum"], dtype=np.float64)}}
    return scene, particles, periods, snap, state


def check_restart(sim, snap):
    """What the restarted run needs and the snapshot must hold, checked once the run is built."""
    datasets = sim.output.datasets(sim.components)
    for kind, columns in ((0, snap.raw), (1, snap.raw_dark_matter)):
        if not len(columns.get("ParticleIDs", ())):
            continue
        missing = [d for d in datasets[kind] if d not in columns and d not in OPTIONAL_DATASETS]
        if missing:
            raise ValueError(f"{snap.path}: PartType{kind} lacks {', '.join(missing)}, which a restart needs")
    if not math.isclose(sim.stepper.tick, float(snap.header["treesph_tick"]), rel_tol=1e-15):
        raise ValueError("the output interval or max time step changed since the snapshot was written; "
                         "a restart must keep the timeline (run.output_interval, integrator.max_timestep)")
    for component in sim.components:
        if hasattr(component, "restore"):
            component.restore(snap)

