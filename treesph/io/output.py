"""The run's snapshots: when the step loop reaches an output time, GADGET-layout HDF5 (one file,
or one per rank or group of ranks: `run.files_per_snapshot`).

The file holds what each component owns (`datasets`: the integrator's
positions, velocities and step bookkeeping, self-gravity's potential, the
hydro driver's gas state, the external potential's black hole as PartType5)
and, in its Header, the state a restart needs (`treesph_*`: the timeline,
the output and step numbers, the energy and momentum of t = 0).  Under MPI
with one file, rank 0 gathers the particles and writes it; with several, each
group of ranks writes its part (`SnapshotOutput`).  Every rank learns that the
snapshot is complete before anyone reports it or restarts from it.
"""
import datetime
import os
import pathlib
import re
import shutil

import numpy as np

from treesph.io.snapshot import CHECKPOINT_DATASETS, CORE_DATASETS, write_snapshot
from treesph.particles import DARK_MATTER, GAS
from treesph.schema import SceneError

SNAPSHOT = re.compile(r"snapshot_(\d{4,})(\.\d+)?\.hdf5$")


def _snapshots(directory):
    """{number: [paths]} of the snapshots in a directory (single and multi-file)."""
    found = {}
    for path in pathlib.Path(directory).glob("snapshot_*.hdf5"):
        match = SNAPSHOT.match(path.name)
        if match:
            found.setdefault(int(match.group(1)), []).append(path)
    return found


def prepare_directory(scene, comm, restart=None, overwrite=False):
    """Check and prepare run.output_dir before any initial conditions are built (collective; the
    work is rank 0's, its verdict everyone's).

    The directory must be creatable and writable.  Stale temporary files of interrupted writes are
    removed.  A directory holding snapshots is refused unless `overwrite` (then they are removed
    first), or unless this run is a restart continuing in its source's own directory: snapshots
    after the restart point are then moved aside into `superseded-<time>/`, never overwritten.
    `restart`: (source directory, source snapshot number) of a restart, or None."""
    directory = pathlib.Path(scene["run"]["output_dir"])
    files_per_snapshot(scene, comm)     # more files than ranks: refused before anything is built
    message = None
    notes = []
    if comm.rank == 0:
        try:
            message = _prepare(directory, restart, overwrite, notes)
        except OSError as exc:
            message = (f"run.output_dir = {str(directory)!r} cannot be used: {exc.strerror or exc} "
                       f"({type(exc).__name__}); give a directory that can be created and written (--out)")
    comm.raise_if_any(message, SceneError)
    return notes


def _prepare(directory, restart, overwrite, notes):
    if directory.exists() and not directory.is_dir():
        return f"run.output_dir = {str(directory)!r} is a file, not a directory; give another --out"
    directory.mkdir(parents=True, exist_ok=True)
    probe = directory / f".treesph_write_probe_{os.getpid()}"
    probe.write_bytes(b"")
    probe.unlink()
    for stale in [*directory.glob(".snapshot_*.hdf5.tmp"), *directory.glob(".checkpoint_*.hdf5.tmp")]:
        stale.unlink()
        notes.append(f"removed {stale.name}, the remains of an interrupted write")
    found = _snapshots(directory)
    if restart is not None and pathlib.Path(restart[0]).resolve() == directory.resolve():
        later = sorted(k for k in found if k > restart[1])
        if later and overwrite:
            for k in later:
                for path in found[k]:
                    path.unlink()
            notes.append(f"removed snapshots {later[0]:04d}-{later[-1]:04d} after the restart point (--overwrite)")
        elif later:
            aside = directory / f"superseded-{datetime.datetime.now().strftime('%Y%m%dT%H%M%S')}"
            aside.mkdir()
            for k in later:
                for path in found[k]:
                    path.rename(aside / path.name)
            notes.append(f"moved snapshots {later[0]:04d}-{later[-1]:04d}, written after the restart point, "
                         f"aside to {aside}")
        return None
    if found and not overwrite:
        numbers = sorted(found)
        return (f"run.output_dir = {str(directory)!r} already holds snapshots (snapshot_{numbers[0]:04d} to "
                f"snapshot_{numbers[-1]:04d}) of another run; give another --out (run.output_dir), or --overwrite "
                "to replace them")
    if found:
        for paths in found.values():
            for path in paths:
                path.unlink()
        notes.append(f"removed {len(found)} earlier snapshot(s) (--overwrite)")
    return None


def files_per_snapshot(scene, comm):
    """How many files a snapshot of this run has (run.files_per_snapshot, 0 = one per rank); a
    SceneError if more than there are ranks to write them."""
    asked = int(scene["run"].get("files_per_snapshot", 0))
    if asked > comm.size:
        raise SceneError(f"run.files_per_snapshot = {asked}, but the run has {comm.size} rank(s): each file is "
                         f"written by one group of ranks, so at most {comm.size} (0 = one per rank)")
    return comm.size if asked == 0 else asked


class SnapshotOutput:
    """Snapshots and checkpoints.  Under MPI with several files per snapshot the ranks form as many
    groups (consecutive ranks); each group gathers its particles to its first rank, which writes its
    part, snapshot_NNNN.G.hdf5.  A set appears atomically: every part is written under a temporary
    name, then the parts 1.. are renamed, and part 0 -- the file users and restarts open -- last, so
    part 0 exists only when the whole set does."""

    def __init__(self, scene, number, comm):
        self.scene = scene
        self.directory = pathlib.Path(scene["run"]["output_dir"])
        #: the number the next snapshot gets
        self.number = int(number)
        self.comm = comm
        self.files = files_per_snapshot(scene, comm)
        self._group = None

    def _name(self, stem, part=0):
        return self.directory / (f"{stem}.hdf5" if self.files == 1 else f"{stem}.{part}.hdf5")

    def path(self, number=None):
        """The file to open for snapshot `number` (part 0 of a multi-file set)."""
        return self._name(f"snapshot_{self.number if number is None else number:04d}")

    def group(self):
        """(this rank's file index, the Communicator of its group of ranks)."""
        if self._group is None:
            from treesph.parallel.comm import Communicator

            index = self.comm.rank * self.files // self.comm.size
            sub = self.comm.raw.Split(index, self.comm.rank) if self.comm.parallel and self.files > 1 else None
            self._group = (index, Communicator(sub) if sub is not None else self.comm)
        return self._group

    @staticmethod
    def datasets(components):
        """{particle type: dataset names} the components of a run own."""
        gas, dark = list(CORE_DATASETS), list(CORE_DATASETS)
        for component in components:
            gas += getattr(component, "snapshot_datasets", ())
            dark += getattr(component, "snapshot_datasets_all_types", ())
            gas += getattr(component, "snapshot_datasets_all_types", ())
        return {GAS: gas, DARK_MATTER: dark}

    def write(self, sim, checkpoint=False):
        """Write the snapshot of this output time, or (checkpoint) a restart point between outputs,
        checkpoint_STEP.hdf5, that carries the open steps' mid-step velocities and energies (collective);
        returns its path."""
        state, stepper = sim.state, sim.stepper
        p = state.particles
        if checkpoint:
            stem = f"checkpoint_{state.step_number:08d}"
            number = self.number - 1            # the last regular output: a restart continues their numbering
        else:
            stepper.open_all_at_output(p)
            stem, number = f"snapshot_{self.number:04d}", self.number
        path = self._name(stem)
        header = {"time_ticks": stepper.time_ticks, "tick": stepper.tick, "output_number": number,
                  "step": state.step_number, "max_bins": stepper.max_bins, "checkpoint": int(checkpoint),
                  "reference_energy": sim.reference["energy"],
                  "reference_momentum": np.asarray(sim.reference["momentum"], dtype=np.float64)}
        header.update(sim.tree.snapshot_header(checkpoint))
        if checkpoint and stepper.conserve_momentum:
            # each rank's impulse of the kicks since the last synchronisation (an output is one: zero
            # there), row by rank, so a restart on as many ranks sums in the straight run's order
            header["open_impulse"] = np.asarray(self.comm.allgather(stepper.impulse.copy()), dtype=np.float64)
        if "tree_root_lo" in header:
            p.enable("tree_key")
            p.tree_key[:] = sim.tree.build_keys()
        groups = {}
        for component in sim.components:
            if hasattr(component, "snapshot_groups"):
                groups.update(component.snapshot_groups())
        if self.files == 1:
            whole = self.comm.gather_particles(p)
            message = None
            if self.comm.rank == 0:
                message = self._write(path, whole, stepper, state, header, groups, sim, checkpoint)
            # every rank learns whether the file is complete before anyone reports or restarts from it
            self.comm.raise_if_any(message)
        else:
            self._write_parts(stem, p, stepper, state, header, groups, sim, checkpoint)
        if not checkpoint:
            self.number += 1
        return path

    def _write_parts(self, stem, p, stepper, state, header, groups, sim, checkpoint):
        """A multi-file snapshot (collective): each group's first rank writes its part."""
        from treesph.io.snapshot import finish_snapshot, temporary_name

        index, group = self.group()
        # the whole set's NumPart_Total: the particles of every rank, and each one-row group (the black
        # hole, written in part 0) once
        counts = np.zeros(6, dtype=np.int64)
        for kind in (GAS, DARK_MATTER):
            counts[kind] = int(np.count_nonzero(p.ptype == kind))
        total = np.asarray(self.comm.allreduce(counts))
        for kind in groups:
            total[kind] = 1
        whole = group.gather_particles(p)
        path = self._name(stem, index)
        message = None
        if group.rank == 0:
            message = self._write(path, whole, stepper, state, header, groups if index == 0 else {}, sim,
                                  checkpoint, part=(index, self.files, total), rename=False)
        if self.comm.any(message is not None) and group.rank == 0:
            # one part failed: no part of this set may stay behind
            temporary_name(path).unlink(missing_ok=True)
        self.comm.raise_if_any(message)
        # every part is on disk under its temporary name: rename them, part 0 last
        for last in (False, True):
            message = None
            if group.rank == 0 and (index == 0) == last:
                try:
                    finish_snapshot(path)
                except OSError as exc:
                    message = f"renaming {temporary_name(path).name} to {path.name} failed: {exc}"
            self.comm.raise_if_any(message)

    def _write(self, path, whole, stepper, state, header, groups, sim, checkpoint, part=None, rename=True):
        """Write one snapshot (or one part of a set); the error message (the temporary file removed)
        or None."""
        datasets = self.datasets(sim.components)
        if checkpoint:
            extra = list(CHECKPOINT_DATASETS) + (["TreesphTreeKey"] if "tree_root_lo" in header else [])
            datasets = {kind: list(names) + extra for kind, names in datasets.items()}
        need = 1.2 * sum(getattr(whole, name).nbytes for name in whole.names) + 2 ** 20
        try:
            free = shutil.disk_usage(self.directory).free
        except OSError:
            free = None
        last = self.path(self.number - 1) if self.number > 0 else None
        kept = f"; the last snapshot written, {last}, is intact" if last is not None else ""
        if free is not None and free < need:
            return (f"not enough disk space for {path.name} in {self.directory}: it needs about "
                    f"{need / 2 ** 20:.1f} MB, {free / 2 ** 20:.1f} MB are free{kept}")
        try:
            write_snapshot(path, whole, time=stepper.time, scene=self.scene, units=self.scene["units"],
                           periods=state.periods, state=header, datasets=datasets,
                           support=sim.hydro.support if sim.hydro is not None else None,
                           cosmology=cosmology_header(stepper), groups=groups, part=part,
                           rename=rename)
        except (OSError, RuntimeError) as exc:
            tmp = path.with_name("." + path.name + ".tmp")
            try:
                tmp.unlink()
            except OSError:
                pass
            return f"writing {path} failed: {exc}{kept}"
        return None


def cosmology_header(stepper):
    """What a comoving run's snapshot records of the background (None in Newtonian runs)."""
    timeline = stepper.timeline
    if not timeline.cosmological:
        return None
    background = timeline.background
    a = float(timeline.a(stepper.time))
    return {"a": a, "omega0": background.Om0, "omega_lambda": background.Ode0, "hubble_param": background.h,
            "age_gyr": float(background.age(1.0 / a - 1.0).to("Gyr").value)}
