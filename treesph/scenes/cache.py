"""Initial conditions made by a treesph run of their own (a relaxed star, a glass), made once and
kept in a cache directory by the hash of the run's scene.

Collective under MPI: every rank calls `cached_run`; rank 0 checks the cache, every rank runs the
making run, rank 0 copies its last snapshot into the cache by an atomic rename (a concurrent run
finds a whole file or none) and a damaged or foreign cache file is moved aside, never deleted.
"""
import hashlib
import json
import os
import pathlib
import shutil
import tempfile
import time

from treesph.errors import RunError
from treesph.schema import SceneError


def cache_path(cache, prefix, raw):
    """Where the product of making-run `raw` is kept: `prefix`_<hash of the scene>.hdf5."""
    key = hashlib.sha1(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return pathlib.Path(cache) / f"{prefix}_{key}.hdf5"


def cached_run(raw, path, problem, label, what, comm, announce=None):
    """`path`, running scene `raw` (unvalidated) into it first unless it is there already and
    `problem(path, raw)` finds nothing wrong with it (collective with comm).  label: the making
    run's name in errors; what: the product's ('star', 'glass'); announce: what rank 0 prints before
    making it (the run itself is quiet) and, with the wall time, after."""
    from treesph.config import validate_scene
    from treesph.simulation import Simulation

    path = pathlib.Path(path)
    work, error = None, None
    if comm.rank == 0:
        try:
            work = _claim(path, raw, problem, what)
        except Exception as exc:  # noqa: BLE001 - handed to every rank (the others wait in bcast)
            error = f"the {what} cache {path.parent} cannot be used: {type(exc).__name__}: {exc}"
    work, error = comm.bcast((work, error), root=0)
    if error is not None:
        raise RunError(error)
    if work is None:
        return path
    try:
        # a cached star or glass is one file, whatever the ranks that make it
        # (its progress every 15 s: a short line, not the main run's every 5)
        raw = dict(raw, run=dict(raw["run"], output_dir=work, files_per_snapshot=1, progress_interval=15.0))
        run, message = None, None
        try:                                  # per node (its free memory): every rank learns of a refusal
            run = validate_scene(raw, label)
        except SceneError as exc:
            message = str(exc)
        comm.raise_if_any(message, SceneError)
        started = time.perf_counter()
        if announce and comm.rank == 0:
            print(f"treesph: {announce}; cached as {path}", flush=True)
        sim = Simulation.from_config(run, quiet=True, comm=comm)
        if announce:
            sim.progress_label = f"the {what}"
        sim.run()
        if announce and comm.rank == 0:
            print(f"treesph: the {what} is ready ({time.perf_counter() - started:.0f} s)", flush=True)
        if comm.rank == 0:
            try:
                last = max(pathlib.Path(work).glob("snapshot_*.hdf5"))
                staged = pathlib.Path(work) / "made.hdf5"
                shutil.copyfile(last, staged)
                os.replace(staged, path)
            except (OSError, ValueError) as exc:
                message = f"writing {label} to {path} failed: {exc}"
        comm.raise_if_any(message)            # and every rank reads the cached file next
    finally:
        if comm.rank == 0:
            shutil.rmtree(work, ignore_errors=True)
    return path


def _claim(path, raw, problem, what):
    """None if `path` holds this product already, else a new scratch directory to make it in."""
    if path.exists():
        found = problem(path, raw)
        if found is None:
            return None
        aside = path.with_name(path.name + ".rejected")
        os.replace(path, aside)
        print(f"treesph: the cached {what} {path} {found}; moved it to {aside.name} and making it again", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkdtemp(dir=path.parent, prefix="tmp")


#: settings that say where things are kept, not what they are
LOCATIONS = ("star_cache",)


def settings_problem(path, raw, sections, count=None):
    """Why cache file `path` is not the product of `raw` (None if it is): unreadable, made with
    other settings in `sections` of its stored scene, or (count given) holding another number of
    particles."""
    from treesph.io import load

    try:
        snap = load(path)
        n = snap.n
    except (OSError, ValueError, KeyError) as exc:
        return f"cannot be read ({exc})"
    stored = snap.scene
    for section in sections:
        want = raw.get(section, {})
        have = stored.get(section, {})
        differ = sorted(k for k, v in want.items() if have.get(k) != v and k not in LOCATIONS)
        if differ:
            return f"was made for other settings ({section}.{differ[0]} = {have.get(differ[0])!r}, wanted {want[differ[0]]!r})"
    if count is not None and n != count:
        return f"holds {n} particles, not the {count} requested"
    return None
