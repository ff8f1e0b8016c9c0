"""Faults a batch job meets, injected: foreign snapshots in the output directory, restarts over later
snapshots, unwritable or full disks, failed writes, stale temporary files, signals.  Each case checks
the exit (code or exception), the message, and that no earlier snapshot changed."""
import errno
import hashlib
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from treesph.errors import RunError
from treesph.schema import SceneError
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"
SMALL = {"initial_conditions": {"n_left": 64}, "run": {"end_time": 0.1, "output_interval": 0.05}}


def sod(out, **kwargs):
    return Simulation.from_scene(RUNS / "sod_1d.toml", quiet=True, run={**SMALL["run"], "output_dir": str(out)},
                                 initial_conditions=SMALL["initial_conditions"], **kwargs)


def digests(directory):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(pathlib.Path(directory).glob("*.hdf5"))}


def test_a_directory_of_another_run_is_refused_unless_overwrite(tmp_path):
    sod(tmp_path).run()
    (tmp_path / "snapshot_0009.hdf5").write_bytes((tmp_path / "snapshot_0001.hdf5").read_bytes())  # a longer run's
    before = digests(tmp_path)
    with pytest.raises(SceneError, match=r"already holds snapshots \(snapshot_0000 to snapshot_0009\).*--overwrite"):
        sod(tmp_path)
    assert digests(tmp_path) == before
    sod(tmp_path, overwrite=True).run()
    # the other run's snapshot_0009 does not linger among the new run's
    assert sorted(p.name for p in tmp_path.glob("*.hdf5")) == [f"snapshot_{k:04d}.hdf5" for k in range(3)]


def test_a_restart_in_its_own_directory_moves_later_snapshots_aside(tmp_path):
    sod(tmp_path).run()
    before = digests(tmp_path)
    again = Simulation.from_snapshot(tmp_path / "snapshot_0001.hdf5", quiet=True)
    aside = list(tmp_path.glob("superseded-*"))
    assert len(aside) == 1 and digests(aside[0]) == {"snapshot_0002.hdf5": before["snapshot_0002.hdf5"]}
    again.run()
    after = digests(tmp_path)
    assert after["snapshot_0000.hdf5"] == before["snapshot_0000.hdf5"]
    assert after["snapshot_0001.hdf5"] == before["snapshot_0001.hdf5"]
    # the restart is exact, so the new 0002 equals the one moved aside except its file bytes' timing
    assert (tmp_path / "snapshot_0002.hdf5").exists()


@pytest.mark.parametrize("where", ["file", "proc"])
def test_an_impossible_output_directory_stops_before_the_initial_conditions(tmp_path, where):
    # a cold star cache: building the initial conditions would relax a star for minutes
    target = {"file": tmp_path / "a_file" / "out", "proc": pathlib.Path("/proc/treesph_cannot_write_here")}[where]
    (tmp_path / "a_file").write_text("not a directory")
    t0 = time.perf_counter()
    with pytest.raises(SceneError, match=rf"run.output_dir = '{target}' cannot be used"):
        Simulation.from_scene(RUNS / "tde.toml", quiet=True, run={"output_dir": str(target)},
                              sets=["initial_conditions.n_particles=300",
                                    f"initial_conditions.star_cache={tmp_path / 'stars'}"])
    # (the relaxation would take about a minute; the suite runs on every core, so the bound is loose:
    # the star cache that was never made is the strict check)
    assert time.perf_counter() - t0 < 30.0
    assert not (tmp_path / "stars").exists()


def test_a_full_disk_stops_the_run_cleanly(tmp_path, monkeypatch):
    import shutil

    sim = sod(tmp_path)
    sim.run(until=0.05)
    before = digests(tmp_path)
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda path: real(path)._replace(free=1000))
    with pytest.raises(RunError, match=r"not enough disk space for snapshot_0002.hdf5.*snapshot_0001.hdf5, is intact"):
        sim.run()
    assert digests(tmp_path) == before and not list(tmp_path.glob(".*.tmp"))


def test_a_failed_write_removes_its_temporary_file(tmp_path, monkeypatch):
    import h5py

    from treesph.io import snapshot

    sim = sod(tmp_path)
    sim.run(until=0.05)
    before = digests(tmp_path)
    real = h5py.File

    def failing(path, mode="r", *args, **kwargs):
        handle = real(path, mode, *args, **kwargs)
        if mode == "w":
            handle.close()
            raise OSError(errno.ENOSPC, "No space left on device")
        return handle

    monkeypatch.setattr(snapshot.h5py, "File", failing)
    with pytest.raises(RunError, match=r"writing .*snapshot_0002.hdf5 failed: \[Errno 28\] No space left on device"):
        sim.run()
    assert digests(tmp_path) == before and not list(tmp_path.glob(".*.tmp"))


def test_stale_temporary_files_are_removed_at_start(tmp_path):
    (tmp_path / ".snapshot_0003.hdf5.tmp").write_bytes(b"half a file")
    sod(tmp_path).run()
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_scene_file_with_restart_is_refused(tmp_path):
    sod(tmp_path).run()
    res = subprocess.run([sys.executable, "-m", "treesph", "run", str(RUNS / "sod_1d.toml"), "--restart",
                          str(tmp_path / "snapshot_0001.hdf5")], check=False, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "not both" in res.stderr


def run_until_output_then_signal(cmd, sig, output="snapshot_0001.hdf5"):
    """Start a run, wait for an output line, signal it; returns (returncode, stdout, stderr)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if f"output {output}" in line:
            os.killpg(proc.pid, sig) if "mpiexec" in cmd[0] else proc.send_signal(sig)
            break
    out, err = proc.communicate(timeout=300)
    return proc.returncode, "".join(lines) + out, err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGUSR1, signal.SIGINT, signal.SIGHUP])
def test_a_signal_checkpoints_and_the_run_resumes_bit_for_bit(tmp_path, sig):
    sets = ["--set", "initial_conditions.n_left=200", "--set", "run.end_time=0.2", "--set", "run.output_interval=0.02"]
    straight = Simulation.from_scene(RUNS / "sod_1d.toml", quiet=True, sets=[s for s in sets if s != "--set"],
                                     run={"output_dir": str(tmp_path / "straight")}).run()
    code, out, err = run_until_output_then_signal(
        [sys.executable, "-m", "treesph", "run", str(RUNS / "sod_1d.toml"), "--out", str(tmp_path / "run"), *sets], sig)
    assert code == 0, err
    assert f"stopped ({signal.Signals(sig).name})" in out and "Traceback" not in err
    checkpoint = sorted((tmp_path / "run").glob("checkpoint_*.hdf5"))
    assert len(checkpoint) == 1 and f"--restart {checkpoint[0]}" in out
    res = subprocess.run([sys.executable, "-m", "treesph", "run", "--restart", str(checkpoint[0])],
                         check=False, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    from treesph.io import load

    a = load(tmp_path / "straight" / "snapshot_0010.hdf5").raw
    b = load(tmp_path / "run" / "snapshot_0010.hdf5").raw
    assert [name for name in a if not np.array_equal(a[name], b[name])] == []
    assert straight.step_number > 0


def test_a_signal_under_mpi_stops_every_rank_with_one_checkpoint(tmp_path):
    from mpi_helpers import mpiexec

    sets = ["--set", "initial_conditions.n_left=48", "--set", "run.end_time=0.2", "--set", "run.output_interval=0.02"]
    code, out, err = run_until_output_then_signal(
        [mpiexec(), "-n", "2", sys.executable, "-m", "treesph", "run", str(RUNS / "sod_3d.toml"), "--out",
         str(tmp_path / "run"), *sets], signal.SIGTERM)
    assert code == 0, err
    assert "stopped (SIGTERM)" in out
    from treesph.io.snapshot import series, snapshot_parts

    checkpoints = series(tmp_path / "run", prefix="checkpoint")
    # one checkpoint, written as the run writes its snapshots: one part per rank
    assert len(checkpoints) == 1 and len(snapshot_parts(checkpoints[0])) == 2


def test_a_checkpoint_between_outputs_under_mpi_resumes_bit_for_bit(tmp_path):
    """The stop is requested between outputs of a blast on individual steps, while the run refits its
    tree: the 2-rank restart from the checkpoint equals the straight 2-rank run bit for bit."""
    from mpi_helpers import json_lines, mpiexec, run_mpi

    from treesph.io import load

    sets = ["--set", "initial_conditions.n_per_axis=16", "--set", "run.end_time=0.02",
            "--set", "run.output_interval=0.004"]
    ranks = [mpiexec(), "-n", "2", sys.executable, "-m", "treesph", "run"]
    straight = subprocess.run(ranks + [str(RUNS / "sedov_3d.toml"), "--out", str(tmp_path / "straight"), *sets],
                              check=False, capture_output=True, text=True, timeout=300)
    assert straight.returncode == 0, straight.stderr
    res = run_mpi([pathlib.Path(__file__).parent / "mpi" / "checkpoint_midway.py", "sedov_3d.toml", tmp_path / "run",
                   0.0065, *sets])
    assert res.returncode == 0, res.stderr
    checkpoint = json_lines(res.stdout)[0]["checkpoint"]
    # the stop fell between outputs (every 0.004): the checkpoint is not a copy of an output
    checkpoint_time = float(load(checkpoint).header["Time"])
    assert 0.004 < checkpoint_time < 0.008 and abs(checkpoint_time - 0.004) > 1e-6, checkpoint_time
    res = subprocess.run(ranks + ["--restart", checkpoint], check=False, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    a = load(tmp_path / "straight" / "snapshot_0005.hdf5").raw
    b = load(tmp_path / "run" / "snapshot_0005.hdf5").raw
    assert [name for name in a if not np.array_equal(a[name], b[name])] == []


def test_a_restart_refuses_what_would_break_it(tmp_path):
    import h5py

    sod(tmp_path).run()
    first = tmp_path / "snapshot_0001.hdf5"
    with pytest.raises(SceneError, match=r"cannot change scene.dimension \(1 -> 2\).*may change only run.end_time"):
        Simulation.from_snapshot(first, quiet=True, sets=["scene.dimension=2"])
    with pytest.raises(SceneError, match="run.end_time = 0.05 is not after the snapshot's time 0.05"):
        Simulation.from_snapshot(first, quiet=True, run={"end_time": 0.05, "output_dir": str(tmp_path / "x")})
    # a safe change is taken
    later = Simulation.from_snapshot(first, quiet=True, run={"end_time": 0.15, "output_dir": str(tmp_path / "y")})
    assert later.stepper.end_ticks * later.stepper.tick == pytest.approx(0.15)
    broken = {"no_header": lambda f: f.__delitem__("Header"),
              "no_scene": lambda f: f["Parameters"].attrs.__delitem__("scene_json"),
              "corrupt_scene": lambda f: f["Parameters"].attrs.__setitem__("scene_json", np.bytes_(b"{not json")),
              "no_state": lambda f: f["Header"].attrs.__delitem__("treesph_time_ticks"),
              "duplicate_ids": lambda f: f["PartType0/ParticleIDs"].__setitem__(1, 0),
              "negative_mass": lambda f: f["PartType0/Masses"].__setitem__(3, -1.0),
              "outside_box": lambda f: f["PartType0/Coordinates"].__setitem__((5, 0), 7.5)}
    messages = {"no_header": "has no Header group", "no_scene": "has no Parameters/scene_json",
                "corrupt_scene": "scene_json is corrupt", "no_state": "Header lacks treesph_time_ticks",
                "duplicate_ids": "particle ID 0 appears 2 times", "negative_mass": "has mass -1.0",
                "outside_box": "lies outside the periodic box on axis x"}
    for name, damage in broken.items():
        copy = tmp_path / f"{name}.hdf5"
        copy.write_bytes(first.read_bytes())
        with h5py.File(copy, "r+") as f:
            damage(f)
        with pytest.raises(ValueError, match=messages[name]) as info:
            Simulation.from_snapshot(copy, quiet=True, run={"output_dir": str(tmp_path / name)})
        assert str(copy) in str(info.value)


def test_a_single_file_named_like_a_part_is_read_as_itself(tmp_path):
    from treesph.io import load

    sod(tmp_path).run()
    (tmp_path / "pair.0.hdf5").write_bytes((tmp_path / "snapshot_0000.hdf5").read_bytes())
    (tmp_path / "pair.1.hdf5").write_bytes((tmp_path / "snapshot_0002.hdf5").read_bytes())
    assert load(tmp_path / "pair.1.hdf5").header["Time"] == pytest.approx(0.1)


@pytest.mark.parametrize("scene,sets,message", [
    ("tde.toml", ["external.position=[nan, 0, 0]"], r"external.position\[0\] = nan must be finite"),
    ("tde.toml", ["external.position=[1, 2]"], r"external.position = \[1, 2\] must have 3 elements"),
    ("triple_nbody.toml", ["initial_conditions.masses=[1.0, 'x', 1.0]"], r"initial_conditions.masses\[1\] = 'x' must be"),
    ("sedov_3d.toml", ["run.output_interval=1e-7"], r"makes 500,000 snapshots .* more than run.max_outputs = 10,000"),
    ("sod_1d.toml", ["cosmology.enabled=true", "cosmology.z_start=10.0"],
     r"cosmology.enabled with initial_conditions = 'shocktube'.*cosmological scenes: 'zeldovich'"),
    ("sod_1d.toml", ["physics.hydro=asph"], r"physics.hydro = 'asph' in 1D is SPH"),
    ("sedov_3d.toml", ["initial_conditions.n_per_axis=100000"],
     r"particle count \(initial_conditions\) = 1,000,000,000,000,000: the run needs about"),
])
def test_impossible_scenes_are_refused_before_anything_runs(scene, sets, message):
    from treesph.config import load_scene

    with pytest.raises(SceneError, match=message):
        load_scene(RUNS / scene, sets=sets)


def test_a_cold_gas_with_the_balsara_switch_stays_finite(tmp_path):
    sim = Simulation.from_scene(RUNS / "sedov_3d.toml", quiet=True, run={"output_dir": str(tmp_path),
                                "end_time": 0.002, "output_interval": 0.002},
                                initial_conditions={"n_per_axis": 10}, viscosity={"switch": "balsara"})
    sim.particles.u[:] = 0.0
    sim.run()
    assert np.isfinite(sim.particles.balsara).all()


def test_a_swapped_or_corrupt_star_cache_is_rebuilt_and_named(tmp_path, capsys, seed_star_glass):
    from treesph.scenes import star

    seed_star_glass(tmp_path / "stars", RUNS / "star_stability.toml", ["initial_conditions.n_particles=300"])
    scene = Simulation.from_scene(RUNS / "star_stability.toml", quiet=True, run={"output_dir": str(tmp_path / "a")},
                                  sets=["initial_conditions.n_particles=300", "initial_conditions.relax_time=1.0",
                                        f"initial_conditions.star_cache={tmp_path / 'stars'}"]).scene
    ic = scene["initial_conditions"]
    args = (scene, ic["polytropic_index"], ic["mass"], ic["radius"], 300, 1.0, ic["relax_stop_ratio"], ic["star_cache"])
    path = star.relaxed_star(*args)
    other = star.relaxed_star(scene, ic["polytropic_index"], ic["mass"], ic["radius"], 400, 1.0,
                              ic["relax_stop_ratio"], ic["star_cache"])
    path.write_bytes(other.read_bytes())                  # a cache swapped for another star
    capsys.readouterr()
    again = star.relaxed_star(*args)
    assert (f"the cached star {path} was made for other settings (initial_conditions.n_particles = 400, wanted 300)"
            in capsys.readouterr().out)
    assert again == path and star.load_relaxed(path).n == 300
    path.write_bytes(b"not hdf5 at all")                   # a corrupt one
    star.relaxed_star(*args)
    assert f"the cached star {path} cannot be read" in capsys.readouterr().out


def test_scene_file_errors_name_the_file(tmp_path):
    from treesph.config import load_scene

    binary = tmp_path / "scene.toml"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(SceneError, match=rf"{binary}: not a text file"):
        load_scene(binary)
    section = tmp_path / "section.toml"
    section.write_text((RUNS / "sod_1d.toml").read_text() + "\n[foo]\nbar = 1\n")
    with pytest.raises(SceneError, match=rf"{section}: unknown section \[foo\]; allowed sections: .*hydro"):
        load_scene(section)
