"""Snapshots: round trip, the field's readers (yt, pynbody), restarts, failures."""
import pathlib
import subprocess
import sys

import h5py
import numpy as np
import pytest

from treesph.errors import RunError
from treesph.io import load, load_yt
from treesph.io.snapshot import DATASETS, write_snapshot
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"


def small_sod(tmp_path, **overrides):
    overrides.setdefault("run", {})
    overrides["run"] = {"output_dir": str(tmp_path), **overrides["run"]}
    overrides.setdefault("initial_conditions", {"n_left": 100})
    return Simulation.from_scene(RUNS / "sod_1d.toml", quiet=True, **overrides)


def by_id(particles):
    order = np.argsort(particles.ids)
    return {field: getattr(particles, field)[order] for field in DATASETS.values() if field in particles.names}


def test_round_trip_is_identical(tmp_path):
    sim = small_sod(tmp_path).run(until=0.05)
    path = tmp_path / "copy.hdf5"
    write_snapshot(path, sim.particles, time=sim.time, scene=sim.scene, units=sim.scene["units"], support=2.0,
                   periods=sim.periods, state={"time_ticks": sim.time_ticks})
    snap = load(path)
    state = by_id(sim.particles)
    for dataset, field in DATASETS.items():
        if field not in state:
            continue
        assert np.array_equal(snap.raw[dataset].reshape(state[field].shape), state[field]), dataset
    # the run's own snapshots hold what its physics owns: hydrodynamics, no potential without gravity
    with h5py.File(tmp_path / "snapshot_0001.hdf5") as f:
        assert "Density" in f["PartType0"] and "Potential" not in f["PartType0"]
    assert snap.time.value == pytest.approx(0.05)
    assert snap.gas["Density"].unit.is_equivalent("g/cm")  # 1D density: mass per length
    assert snap.raw["Coordinates"].shape == (sim.particles.n, 3)
    assert np.allclose(snap.raw["SmoothingLength"], 2.0 * snap.raw["SmoothingLengthH"])  # support, M4
    with h5py.File(tmp_path / "snapshot_0001.hdf5") as f:
        header = f["Header"].attrs
        for key in ("NumPart_ThisFile", "NumPart_Total", "NumPart_Total_HighWord", "MassTable", "Time",
                    "Redshift", "BoxSize", "NumFilesPerSnapshot", "Flag_Sfr", "Flag_Cooling", "Dimension"):
            assert key in header
        assert isinstance(header["Code"], np.bytes_)
        assert "Units" not in f and "Constants" not in f
        assert f["Parameters"].attrs["hydro.kernel"] == b"m4"


def test_yt_and_pynbody_read_snapshots(tmp_path):
    import pynbody
    import yt

    yt.set_log_level(40)
    sim = Simulation.from_scene(RUNS / "sedov_3d.toml", quiet=True, run={"output_dir": str(tmp_path), "end_time": 0.01,
                                "output_interval": 0.01}, initial_conditions={"n_per_axis": 12})
    sim.run()
    path = tmp_path / "snapshot_0001.hdf5"
    mine = load(path)
    ids = mine.raw["ParticleIDs"]
    ds = load_yt(path)
    ad = ds.all_data()
    assert ad["PartType0", "particle_position"].shape == (mine.n, 3)
    yt_ids = np.asarray(ad["PartType0", "ParticleIDs"])
    k = np.argsort(yt_ids)
    assert np.allclose(np.asarray(ad["PartType0", "particle_position"].to("cm"))[k], mine.raw["Coordinates"][np.argsort(ids)])
    assert np.allclose(np.asarray(ad["PartType0", "Masses"].to("g")), mine.raw["Masses"][0])
    assert float(ds.current_time.to("s")) == pytest.approx(0.01)
    snap = pynbody.load(str(path))
    assert len(snap.gas) == mine.n
    assert np.allclose(np.asarray(snap.gas["pos"].in_units("cm")), mine.raw["Coordinates"])
    assert np.allclose(np.asarray(snap.gas["mass"].in_units("g")), mine.raw["Masses"])
    assert float(snap.properties["time"].in_units("s")) == pytest.approx(0.01, rel=1e-6)


@pytest.mark.parametrize("hydro", ["sph", "asph", "tensor", "suppressed", "switches"])
def test_restart_is_bit_for_bit(tmp_path, hydro):
    # ASPH and tensor SPH: a 2D tube, whose kernels deform (1D kernels cannot); the suppressed
    # viscosity reads the neighbours' velocity gradients, which the snapshot must carry; the
    # Cullen-Dehnen and conductivity switches, their last div v and alpha_u
    extra = {} if hydro in ("sph", "switches") else {"physics": {"hydro": "asph" if hydro == "suppressed" else hydro},
                                       "scene": {"dimension": 2},
                                       "initial_conditions": {"n_left": 40, "transverse_left": 16}}
    if hydro == "suppressed":
        extra["viscosity"] = {"suppressed": True}
    if hydro == "switches":
        extra.update(viscosity={"switch": "cullen_dehnen", "alpha_min": 0.0}, conductivity={"switch": "price2008"})
    straight = small_sod(tmp_path / "a", **extra).run()
    first = small_sod(tmp_path / "b", **extra).run(until=0.1)
    assert first.time == pytest.approx(0.1)
    restarted = Simulation.from_snapshot(tmp_path / "b" / "snapshot_0002.hdf5", quiet=True).run()
    assert restarted.time == straight.time
    a, b = by_id(straight.particles), by_id(restarted.particles)
    for field in a:
        assert np.array_equal(a[field], b[field]), field
    assert (tmp_path / "b" / "snapshot_0004.hdf5").exists()


@pytest.mark.slow     # CI time: 34 s; the smaller bit-for-bit restart tests stay
def test_restarts_in_a_row_are_bit_for_bit_at_32_cubed(tmp_path):
    # the shipped 3D Sedov blast (32^3, individual steps, the tree refit between rebuilds): a restart
    # from the first output and a second restart from the third end exactly as the straight run
    straight = Simulation.from_scene(RUNS / "sedov_3d.toml", quiet=True, run={"output_dir": str(tmp_path / "a")}).run()
    once = Simulation.from_snapshot(tmp_path / "a" / "snapshot_0001.hdf5", quiet=True,
                                    run={"output_dir": str(tmp_path / "b")}).run()
    twice = Simulation.from_snapshot(tmp_path / "b" / "snapshot_0003.hdf5", quiet=True,
                                     run={"output_dir": str(tmp_path / "c")}).run()
    a = by_id(straight.particles)
    for other in (once, twice):
        b = by_id(other.particles)
        assert [field for field in a if not np.array_equal(a[field], b[field])] == []


def test_non_finite_values_stop_the_run_and_keep_the_last_snapshot(tmp_path):
    sim = small_sod(tmp_path).run(until=0.05)
    sim.particles.u_half[17] = np.nan
    bad_id = int(sim.particles.ids[17])
    with pytest.raises(RunError, match=rf"step \d+, t = .*particle ID {bad_id} has a non-finite") as info:
        sim.run()
    assert "snapshot_0001.hdf5" in str(info.value)
    assert load(tmp_path / "snapshot_0001.hdf5").n == sim.particles.n


def test_cli_run_info_and_restart(tmp_path):
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "treesph", "run", str(RUNS / "sod_1d.toml"), "--out", str(out),
           "--set", "initial_conditions.n_left=64", "--set", "run.end_time=0.1", "--set", "run.output_interval=0.05"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "output snapshot_0002.hdf5: t = 0.1" in res.stdout and "done:" in res.stdout
    info = subprocess.run([sys.executable, "-m", "treesph", "info", str(out / "snapshot_0002.hdf5")],
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "Density" in info.stdout and "Header/Time = 0.1" in info.stdout
    res = subprocess.run([sys.executable, "-m", "treesph", "run", "--restart", str(out / "snapshot_0001.hdf5"),
                          "--set", "run.end_time=0.15"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert load(out / "snapshot_0003.hdf5").header["Time"] == pytest.approx(0.15)


def test_multi_file_snapshots_are_read_whole(tmp_path):
    sim = small_sod(tmp_path).run(until=0.05)
    single = tmp_path / "snapshot_0001.hdf5"
    whole = load(single)
    # split it the way a code writing one file per rank does: snapshot_0001.R.hdf5
    with h5py.File(single) as f:
        n = whole.n
        cut = n // 3
        for k, rows in enumerate((slice(0, cut), slice(cut, n))):
            with h5py.File(tmp_path / f"part_0001.{k}.hdf5", "w") as g:
                f.copy("Header", g)
                f.copy("Parameters", g)
                g["Header"].attrs["NumFilesPerSnapshot"] = 2
                counts = np.zeros(6, dtype=np.int32)
                counts[0] = rows.stop - rows.start
                g["Header"].attrs["NumPart_ThisFile"] = counts
                for name, data in f["PartType0"].items():
                    g.create_dataset(f"PartType0/{name}", data=data[rows])
    parts = load(tmp_path / "part_0001.1.hdf5")
    assert parts.n == whole.n
    for name in whole.raw:
        assert np.array_equal(parts.raw[name], whole.raw[name]), name
    del sim


def test_a_rank_of_a_restart_reads_only_its_own_rows(tmp_path):
    """particle_fields(rank, size) is rows [n rank / size, n (rank + 1) / size) of the whole set,
    read from the files without loading the rest (a restart on many ranks: no rank holds all)."""
    sim = small_sod(tmp_path).run(until=0.05)
    path = tmp_path / "snapshot_0001.hdf5"
    share = load(path).particle_fields(1, 3)
    snap = load(path)
    part = snap.particle_fields(2, 3)
    assert snap._loaded == {}            # nothing was read whole
    whole = load(path)
    n = whole.n
    ids = np.asarray(whole.raw["ParticleIDs"])
    assert np.array_equal(share["ids"], ids[n // 3:2 * n // 3])
    assert np.array_equal(part["ids"], ids[2 * n // 3:])
    assert np.array_equal(part["rho"], np.asarray(whole.raw["Density"])[2 * n // 3:])
    del sim
