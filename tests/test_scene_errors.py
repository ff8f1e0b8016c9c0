"""Bad scene files and arguments: a clear error naming the key, the value and what is allowed."""
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from treesph.config import SceneError, load_scene, parse_set
from treesph.simulation import Simulation

GOOD = """
[scene]
dimension = 1
initial_conditions = "shocktube"
[physics]
boundary = "periodic"
[hydro]
gamma = 1.4
[run]
end_time = 0.1
"""


def scene_file(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_good_scene_fills_defaults(tmp_path):
    scene = load_scene(scene_file(tmp_path, GOOD))
    assert scene["hydro"]["kernel"] == "m4" and scene["hydro"]["eta"] == 1.2
    assert scene["run"]["output_interval"] == pytest.approx(0.01)
    assert scene["initial_conditions"]["n_left"] == 200


@pytest.mark.parametrize("edit,message", [
    (("[hydro]", "[hydro]\nkernal = 'm4'"), r"unknown key 'kernal'; allowed keys: .*kernel"),
    (("[hydro]", "[hydro]\nkernel = 'm5'"), r"hydro.kernel = 'm5' is not allowed; choose one of 'm4', 'm6'"),
    (("[hydro]", "[hydro]\neta = 'big'"), r"hydro.eta = 'big' must be a number"),
    (("[hydro]", "[hydro]\ncourant = 0.3"), r"unknown key 'courant'"),
    (("end_time = 0.1", "end_time = -1.0"), r"run.end_time = -1.0 must be >= 0"),
    (("end_time = 0.1", ""), r"run.end_time is required"),
    (("dimension = 1", "dimension = 4"), r"scene.dimension = 4 is not allowed; choose one of 1, 2, 3"),
    (("\"shocktube\"", "\"shock_tube\""), r"initial_conditions = 'shock_tube' is not allowed; choose one of .*'sedov'"),
    (("boundary = \"periodic\"", "boundary = \"open\""), r"needs physics.boundary = 'periodic'"),
    (("[physics]", "[physics]\ngravity = 'tree'"), r"physics.gravity = 'tree' with physics.boundary = 'periodic'"),
    (("[scene]", "[cosmology]\nenabled = true\nz_start = 1.0\nz_end = 2.0\n[scene]"), r"cosmology.z_end = 2.0 must be below"),
    (("[physics]", "[gravity]\nmesh = 8\n[physics]\ngravity = 'treepm'"), r"gravity.mesh = 8: the short-range reach"),
    (("[hydro]", "[gravity]\nassignment = 'ngp'\n[hydro]"),
     r"gravity.assignment = 'ngp' is not allowed; choose one of 'cic', 'tsc'"),
    (("[scene]", "[initial_conditions]\nn_left = 2.5\n[scene]"), r"initial_conditions.n_left = 2.5 must be an integer"),
    (("[scene]", "[viscosity]\nswitch = 'cullen'\n[scene]"), r"viscosity.switch = 'cullen' is not allowed"),
])
def test_bad_scene_names_key_value_and_allowed(tmp_path, edit, message):
    old, new = edit
    path = scene_file(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(SceneError, match=message):
        load_scene(path)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(scene_file(tmp_path, "[scene\ndimension = 1"))
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope.toml")


def test_overrides(tmp_path):
    path = scene_file(tmp_path, GOOD)
    assert parse_set("hydro.kernel=m6") == (["hydro", "kernel"], "m6")
    assert parse_set("run.end_time=0.5") == (["run", "end_time"], 0.5)
    scene = load_scene(path, sets=["hydro.kernel=wendland_c4"], overrides={"run": {"end_time": 0.2}})
    assert scene["hydro"]["kernel"] == "wendland_c4" and scene["hydro"]["eta"] == 1.5
    assert scene["run"]["end_time"] == 0.2
    with pytest.raises(SceneError, match="hydro.kernel = 'xyz' is not allowed"):
        load_scene(path, sets=["hydro.kernel=xyz"])
    with pytest.raises(SceneError, match="expected section.key=value"):
        load_scene(path, sets=["kernel"])
    with pytest.raises(SceneError, match="must be a whole number"):
        Simulation.from_scene(path, quiet=True, run={"end_time": 0.1, "output_interval": 0.03})


def test_cli_reports_scene_errors_before_running(tmp_path):
    path = scene_file(tmp_path, GOOD.replace("[hydro]", "[hydro]\nkernel = 'm5'"))
    res = subprocess.run([sys.executable, "-m", "treesph", "run", str(path), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "hydro.kernel = 'm5' is not allowed" in res.stderr
    assert not (tmp_path / "out").exists()


def test_cli_states_its_version():
    import treesph

    res = subprocess.run([sys.executable, "-m", "treesph", "--version"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == f"treesph {treesph.__version__}"


def _small_run(tmp_path, *extra):
    return subprocess.run([sys.executable, "-m", "treesph", "run", "runs/sod_1d.toml", "--out", str(tmp_path / "out"),
                           "--set", "run.progress_interval=1e-6", *extra], capture_output=True, text=True,
                          timeout=300, cwd=pathlib.Path(__file__).resolve().parents[1])


def test_log_writes_json_lines_a_script_can_follow(tmp_path):
    """--log: one JSON object per line; start, progress, output and done events whose numbers agree
    with the snapshots written and the summary printed."""
    import json
    import re

    log = tmp_path / "run.jsonl"
    res = _small_run(tmp_path, "--log", str(log))
    assert res.returncode == 0, res.stderr
    records = [json.loads(line) for line in log.read_text().splitlines()]
    events = [r["event"] for r in records]
    assert events[0] == "start" and events[-1] == "done" and "progress" in events
    outputs = [r for r in records if r["event"] == "output"]
    assert sorted(pathlib.Path(r["path"]).name for r in outputs) == sorted(
        p.name for p in (tmp_path / "out").glob("snapshot_*.hdf5"))
    progress = [r for r in records if r["event"] == "progress"]
    end = records[0]["end_time"]
    for r in progress:
        assert 0.0 < r["fraction"] <= 1.0 and abs(r["fraction"] - r["time"] / end) < 1e-12
        assert r["eta_s"] is None or r["eta_s"] >= 0.0
        assert r["dt_min"] <= r["dt_max"]
    assert [r["step"] for r in progress] == sorted(r["step"] for r in progress)
    done = records[-1]
    printed = re.search(r"(\d+) steps, (\d+) particle updates", res.stdout)
    assert (done["step"], done["updates"]) == (int(printed.group(1)), int(printed.group(2)))
    assert abs(done["time"] - end) < 1e-12 and done["summary"] in res.stdout
    assert "% of end" in res.stdout and "ETA" in res.stdout and "dE/E = (E - E0) / |E0|" in res.stdout


def test_progress_shows_physical_time_where_the_scene_has_it():
    """A solar-units scene's clock reads in code time and in the unit that suits its end time: the
    main job's time unit is sqrt(R_sun^3 / (G M_sun)) = 1593 s (astropy); a code-unit scene shows
    code time only."""
    from types import SimpleNamespace

    from astropy import constants, units as u

    from treesph.diagnostics import Diagnostics

    def clock(scene, end):
        stepper = SimpleNamespace(time=1.0, end_ticks=end, tick=1.0, timeline=SimpleNamespace(cosmological=False))
        return Diagnostics(SimpleNamespace(scene=scene, stepper=stepper, components=[])).clock()

    scene = load_scene(ROOT / "runs" / "tde.toml")
    unit = np.sqrt(constants.R_sun ** 3 / (constants.G * constants.M_sun)).to(u.s).value
    assert clock(scene, 4) == f"t = 1 = {unit / 60:.4g} min"          # a run to 106 minutes
    assert clock(scene, 24) == f"t = 1 = {unit / 3600:.4g} h"         # the main job: 10.6 hours
    assert clock(load_scene(ROOT / "runs" / "sod_1d.toml"), 1) == "t = 1"


def test_a_quiet_preparatory_run_still_reports_its_progress(tmp_path, capsys):
    """A star's relaxation or a glass runs quiet before the main run; with a label it prints one
    short line per progress interval (how far, how long at most), and nothing else."""
    sim = Simulation.from_scene(ROOT / "runs" / "sod_1d.toml", quiet=True,
                                run={"output_dir": str(tmp_path / "out"), "progress_interval": 1e-6})
    sim.progress_label = "the glass"
    sim.run()
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines and all(line.startswith("treesph:   the glass: ") and "% of its end time" in line for line in lines)
    percentages = [float(line.split(": ")[2].split("%")[0]) for line in lines]
    assert percentages == sorted(percentages) and 0 <= percentages[0] and percentages[-1] <= 100


def test_quiet_prints_only_the_summary(tmp_path):
    res = _small_run(tmp_path, "--quiet")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("done: "), res.stdout


ROOT = pathlib.Path(__file__).resolve().parents[1]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "treesph", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd or ROOT)


def test_list_shows_every_shipped_scene():
    res = _cli("list")
    assert res.returncode == 0, res.stderr
    listed = {line.split()[0] for line in res.stdout.splitlines()[1:]}
    assert listed == {p.stem for p in (ROOT / "runs").glob("*.toml")}
    assert "does not load" not in res.stdout


def test_run_finds_a_shipped_scene_by_name_from_anywhere(tmp_path):
    from treesph.io.snapshot import Snapshot

    res = _cli("run", "sod_1d", "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    snap = Snapshot(sorted((tmp_path / "out").glob("snapshot_*.hdf5"))[-1])
    assert snap.scene["scene"]["name"] == "sod_1d"
    res = _cli("run", "no_such_scene", cwd=tmp_path)
    assert res.returncode == 2 and "no_such_scene" in res.stderr


def test_shipped_scenes_are_found_under_an_install_prefix(tmp_path, monkeypatch):
    """A normal install has no runs/ next to the package: setup.py puts the files under
    <prefix>/share/treesph/runs, which the lookup searches."""
    from treesph.scenes import shipped

    share = tmp_path / "share" / "treesph" / "runs"
    share.mkdir(parents=True)
    (share / "only_installed.toml").write_text((ROOT / "runs" / "sod_1d.toml").read_text())
    monkeypatch.setattr(sys, "prefix", str(tmp_path))
    assert shipped.find("only_installed") == share / "only_installed.toml"
    assert shipped.find("only_installed.toml") == share / "only_installed.toml"
    assert shipped.find("runs/only_installed") is None
    with pytest.raises(FileNotFoundError, match="nothing_like_it"):
        shipped.path_of("nothing_like_it")


def test_schema_prints_every_key_with_its_default():
    from treesph.config import SCHEMA
    from treesph.scenes import GENERATORS

    res = _cli("schema", "hydro")
    assert res.returncode == 0, res.stderr
    for key, field in SCHEMA["hydro"].items():
        assert f"  {key} ({field.kind}, default {field.default!r}" in res.stdout
    res = _cli("schema", "initial_conditions.sedov")
    assert all(f"  {key} (" in res.stdout for key in GENERATORS["sedov"].PARAMETERS)
    res = _cli("schema", "hydr")
    assert res.returncode == 2 and "'hydr'" in res.stderr and "hydro" in res.stderr


def test_without_an_mpi_library_runs_are_serial_unless_a_launcher_started_them(monkeypatch):
    """A plain `pip install` has mpi4py but may have no libmpi (mpi4py then raises RuntimeError on
    import): serial runs work; under mpiexec it is an error naming the launcher's variable."""
    import builtins

    from treesph.parallel import comm as comm_module

    real_import = builtins.__import__

    def no_libmpi(name, *args, **kwargs):
        if name.startswith("mpi4py"):
            raise RuntimeError("cannot load MPI library\nlibmpi.so: cannot open shared object file")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_libmpi)
    for key in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "SLURM_NTASKS"):
        monkeypatch.delenv(key, raising=False)
    assert not comm_module.world().parallel
    monkeypatch.setenv("PMI_SIZE", "2")
    with pytest.raises(RuntimeError, match="PMI_SIZE=2.*cannot load MPI"):
        comm_module.world()


def test_info_shows_every_particle_type_with_units(tmp_path):
    """treesph info lists the black hole of [external] (PartType5) next to the gas, and each
    field's code unit; the units printed are the file's own (read here with h5py)."""
    import h5py

    res = _cli("run", "kerr_orbit", "--out", str(tmp_path / "out"), "--quiet", "--set", "run.end_time=40.0",
               cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    snapshot = sorted((tmp_path / "out").glob("snapshot_*.hdf5"))[-1]
    res = _cli("info", str(snapshot))
    assert res.returncode == 0, res.stderr
    with h5py.File(snapshot) as f:
        length_cm = float(f["Parameters"].attrs["UnitLength_in_cm"])
        mass_g = float(f["Parameters"].attrs["UnitMass_in_g"])
        counts = {group: len(f[group]["ParticleIDs"]) for group in f if group.startswith("PartType")}
        spin = float(f["PartType5/BH_Spin"][0])
    labels = {"PartType0": "gas", "PartType1": "dark matter", "PartType5": "black hole of [external]"}
    assert counts and "PartType5" in counts
    for group, n in counts.items():
        assert f"{group} ({labels[group]}): {n} particle" in res.stdout
    assert "PartType5 (black hole of [external]): 1 particle" in res.stdout
    lines = {line.split()[0]: line for line in res.stdout.splitlines() if line.startswith("  ") and len(line.split()) > 4}
    assert f"{mass_g:.4g} g" in lines["BH_Mass"] and f"{length_cm:.4g} cm" in lines["Coordinates"]
    assert f"{spin:.5g}" in lines["BH_Spin"]
    assert "scene 'kerr_orbit'" in res.stdout and "external kerr" not in res.stdout  # physics lists the switches
