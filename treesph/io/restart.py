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
from treesph.schema import SceneError, apply_overrides


#: what a restart may change: when and where the run ends and writes, how it reports, and the accuracy
#: knobs the time steps and the tree walk re-read every step; everything else is the run's physics or
#: its timeline, and a restart that changed it would be a different run from a state that is not its own
SAFE_TO_CHANGE = ("run.end_time", "run.output_dir", "run.progress_interval", "run.files_per_snapshot",
                  "cosmology.z_end", "integrator.courant", "integrator.acceleration_factor", "integrator.orbit_factor",
                  "integrator.kepler_orbit_factor", "integrator.limiter", "gravity.theta", "gravity.tolerance",
                  "relaxation.stop_ratio")


def _flatten(table, prefix=""):
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def read_restart(path, sets, overrides, comm):
    """(scene, particles, periods, snapshot, state) of snapshot `path` for this rank."""
    from treesph.config import validate_scene

    snap = Snapshot(path)
    needed = [f"treesph_{k}" for k in ("time_ticks", "tick", "output_number", "step", "max_bins",
                                      "reference_energy", "reference_momentum")]
    missing = [k for k in needed if k not in snap.header]
    if missing:
        raise ValueError(f"{path}: Header lacks {', '.join(missing)}: a restart needs a snapshot treesph wrote")
    stored = json.loads(json.dumps(snap.scene))
    if "conserve_momentum" not in stored.get("integrator", {}):
        # written before the Kepler split's momentum bookkeeping existed: continue without it
        stored.setdefault("integrator", {})["conserve_momentum"] = False
    raw = apply_overrides(stored, sets, overrides)
    scene = validate_scene(raw, str(path), default_name=snap.scene["scene"]["name"])
    before, after = _flatten(snap.scene), _flatten(scene)
    changed = sorted(key for key in before if key in after and before[key] != after[key]
                     and key not in SAFE_TO_CHANGE and not key.startswith("run.output_interval"))
    if changed:
        key = changed[0]
        raise SceneError(f"{path}: a restart cannot change {key} ({before[key]!r} -> {after[key]!r})"
                         + (f" nor {', '.join(changed[1:])}" if len(changed) > 1 else "")
                         + f"; a restart may change only {', '.join(SAFE_TO_CHANGE)}")
    time = float(snap.header["treesph_time_ticks"]) * float(snap.header["treesph_tick"])
    if scene["run"]["end_time"] <= time * (1.0 + 1e-12):
        raise SceneError(f"{path}: run.end_time = {scene['run']['end_time']:g} is not after the snapshot's time "
                         f"{time:g}; give a later run.end_time to continue")
    # each rank reads only its block of rows of each type (the first tree build redistributes)
    fields = snap.particle_fields(comm.rank, comm.size)
    comm.raise_if_any(particles_problem(fields, snap, path, comm), ValueError)
    particles = ParticleSet.from_fields(fields, scene["scene"]["dimension"])
    h = snap.header
    periods = np.asarray(h["BoxLengths"][:particles.dim], dtype=np.float64)
    periods = np.where(periods > 0, periods, np.inf)
    if int(h["treesph_max_bins"]) != scene["integrator"]["max_bins"]:
        raise ValueError("integrator.max_bins cannot change on a restart (the timeline depends on it)")
    state = {"time_ticks": int(h["treesph_time_ticks"]), "output_number": int(h["treesph_output_number"]) + 1,
             "checkpoint": bool(h.get("treesph_checkpoint", 0)),
             "step_number": int(h["treesph_step"]),
             "reference": {"energy": float(h["treesph_reference_energy"]),
                           "momentum": np.asarray(h["treesph_reference_momentum"], dtype=np.float64)}}
    return scene, particles, periods, snap, state


def particles_problem(fields, snap, path, comm):
    """What a restart would silently mis-run, in this rank's share of the particles: a duplicate ID
    (checked across ranks: each ID goes to rank ID mod ranks), a non-positive mass, a position
    outside a periodic box.  The message naming the particle, or None (collective)."""
    ids = np.asarray(fields.get("ids", np.zeros(0, dtype=np.int64)), dtype=np.int64)
    if comm.parallel:
        from treesph.parallel.mpi import exchange_fields

        owner = (ids % comm.size).astype(np.int64)
        gathered = exchange_fields(comm.raw, {"ids": ids}, owner)["ids"]
    else:
        gathered = ids
    unique, counts = np.unique(gathered, return_counts=True)
    if np.any(counts > 1):
        return (f"{path}: particle ID {int(unique[np.argmax(counts > 1)])} appears {int(counts.max())} times; IDs "
                "must be unique")
    if not ids.size:
        return None
    mass = np.asarray(fields["mass"])
    if np.any(~(mass > 0)):
        i = int(np.flatnonzero(~(mass > 0))[0])
        return f"{path}: particle ID {int(ids[i])} has mass {float(mass[i])!r}; masses must be > 0"
    box = np.asarray(snap.header.get("BoxLengths", np.zeros(3)), dtype=np.float64)
    x = np.asarray(fields["pos"])
    for a in np.flatnonzero(box > 0):
        outside = (x[:, a] < 0.0) | (x[:, a] > box[a])
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            return (f"{path}: particle ID {int(ids[i])} lies outside the periodic box on axis {'xyz'[a]} "
                    f"({float(x[i, a])!r} not in [0, {box[a]:g}])")
    return None


def check_restart(sim, snap):
    """What the restarted run needs and the snapshot must hold, checked once the run is built."""
    datasets = sim.output.datasets(sim.components)
    for kind, count in ((0, snap.n), (1, snap.n_dark_matter)):
        if not count:
            continue
        missing = [d for d in datasets[kind] if d not in snap.datasets[kind] and d not in OPTIONAL_DATASETS]
        if missing:
            raise ValueError(f"{snap.path}: PartType{kind} lacks {', '.join(missing)}, which a restart needs")
    if not math.isclose(sim.stepper.tick, float(snap.header["treesph_tick"]), rel_tol=1e-15):
        raise ValueError("the output interval or max time step changed since the snapshot was written; "
                         "a restart must keep the timeline (run.output_interval, integrator.max_timestep)")
    sim.tree.restore(snap, sim.state)
    if "treesph_open_impulse" in snap.header:
        # a checkpoint's open impulse of the momentum bookkeeping, a row per rank: each rank its own
        # on as many ranks as wrote it (bit for bit), else the whole sum on rank 0
        rows = np.asarray(snap.header["treesph_open_impulse"], dtype=np.float64).reshape(-1, 3)
        if len(rows) == sim.comm.size:
            sim.stepper.impulse[:] = rows[sim.comm.rank]
        elif sim.comm.rank == 0:
            sim.stepper.impulse[:] = rows.sum(axis=0)
    for component in sim.components:
        if hasattr(component, "restore"):
            component.restore(snap)

