"""The bad-input and fault audit, re-runnable: what a demanding cluster user tries, and how treesph answers.

    python analysis/fault_audit.py [--docs] [--only NAME ...]

Each case runs the `treesph` command (serial, or `mpiexec -n 2`) in a scratch directory and is
judged from the outside: "clear error" (a non-zero exit below 128, a message naming what is wrong,
no traceback, no signal death), "ok" (the run did what it should, checked where it matters: files kept, the
answer bit for bit), or BAD (a traceback, a crash, a hang, a wrong answer, lost data).  The disk-full
cases need a small tmpfs (root and mount); without one they are reported as not run.  They meet
the free-space check made before each write; an ENOSPC in the middle of a write (a disk filled by
someone else) is exercised in tests/test_faults.py by a writer made to fail half way.
"""
import argparse
import hashlib
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs"
PY = [sys.executable, "-m", "treesph"]
SMALL = ["--set", "initial_conditions.n_left=64", "--set", "run.end_time=0.1", "--set", "run.output_interval=0.05"]


def mpiexec():
    here = pathlib.Path(sys.executable).parent / "mpiexec"
    return [str(here) if here.exists() else "mpiexec", "-n", "2", sys.executable, "-m", "treesph"]


def run(cmd, cwd, timeout=300):
    """Run a command in its own process group, so that a hang is killed with all its children
    (mpiexec's ranks included) rather than left running behind the audit."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:       # children in groups of their own still hold the pipes
            proc.kill()
        return {"code": None, "out": "", "err": "timeout", "wall": time.perf_counter() - t0}
    return {"code": proc.returncode, "out": out, "err": err, "wall": time.perf_counter() - t0}


def same_particles(a, b):
    """None if two snapshots hold the same particle data bit for bit, else what differs."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        differ = [k for k in fa["PartType0"] if not np.array_equal(fa["PartType0"][k][...], fb["PartType0"][k][...])]
    return f"{pathlib.Path(b).name} differs from the straight run in {differ}" if differ else None


def digests(directory):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(pathlib.Path(directory).glob("*.hdf5"))}


def expect_error(res, *needles):
    """Judge a run that must stop with a clear message."""
    text = res["out"] + res["err"]
    if res["code"] is None:
        return "BAD: hangs"
    if res["code"] < 0 or res["code"] >= 128:
        return f"BAD: killed by a signal (exit {res['code']})"
    if "Traceback" in text:
        return "BAD: traceback"
    if res["code"] == 0:
        return "BAD: exit 0 (nothing refused)"
    missing = [n for n in needles if n not in text]
    return "clear error" if not missing else f"BAD: message lacks {missing[0]!r}"


def expect_ok(res, check=None):
    if res["code"] != 0 or "Traceback" in res["err"]:
        return f"BAD: exit {res['code']}" + (" with a traceback" if "Traceback" in res["err"] else "")
    if check is not None:
        problem = check()
        if problem:
            return f"BAD: {problem}"
    return "ok"


def small_run(d, name="run"):
    res = run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", str(d / name)] + SMALL, d)
    assert res["code"] == 0, res["err"]
    return d / name


def damaged_copy(src, dst, damage):
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as f:
        damage(f)
    return dst


CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


# -- scene files and arguments ----------------------------------------------------------------
@case
def missing_scene_file(d):
    return expect_error(run(PY + ["run", str(d / "nope.toml")], d), "does not exist")


@case
def binary_scene_file(d):
    (d / "bin.toml").write_bytes(bytes(range(256)))
    return expect_error(run(PY + ["run", str(d / "bin.toml")], d), "bin.toml", "not a text file")


@case
def unknown_section(d):
    (d / "s.toml").write_text((RUNS / "sod_1d.toml").read_text() + "\n[foo]\nbar = 1\n")
    return expect_error(run(PY + ["run", str(d / "s.toml")], d), "unknown section [foo]")


@case
def unknown_key(d):
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--set", "hydro.kernal=m4"], d), "kernal")


@case
def nan_in_a_list(d):
    return expect_error(run(PY + ["run", str(RUNS / "tde.toml"), "--set", "external.position=[nan, 0, 0]"], d),
                        "external.position[0] = nan")


@case
def impossible_particle_count(d):
    return expect_error(run(PY + ["run", str(RUNS / "sedov_3d.toml"), "--set", "initial_conditions.n_per_axis=100000"],
                            d), "GiB available")


@case
def tiny_output_interval(d):
    return expect_error(run(PY + ["run", str(RUNS / "sedov_3d.toml"), "--set", "run.output_interval=1e-7"], d),
                        "run.max_outputs")


@case
def cosmology_with_a_shock_tube(d):
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--set", "cosmology.enabled=true",
                                  "--set", "cosmology.z_start=10.0"], d), "not a comoving field")


@case
def asph_in_1d(d):
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--set", "physics.hydro=asph"], d), "in 1D is SPH")


@case
def pericentre_inside_accretion_radius(d):
    return expect_error(run(PY + ["run", str(RUNS / "tde.toml"), "--set", "initial_conditions.beta=12"], d),
                        "external.accretion_radius")


@case
def direct_gravity_under_mpi(d):
    return expect_error(run(mpiexec() + ["run", str(RUNS / "triple_nbody.toml"), "--out", str(d / "o")], d),
                        "runs on one rank only")


@case
def bad_scene_under_mpi(d):
    res = run(mpiexec() + ["run", str(RUNS / "sod_1d.toml"), "--set", "hydro.kernel=m5"], d)
    verdict = expect_error(res, "hydro.kernel = 'm5'")
    if verdict == "clear error" and res["err"].count("hydro.kernel") != 1:
        return "BAD: the message is printed by every rank"
    return verdict


# -- output directories ------------------------------------------------------------------------
@case
def output_under_a_file(d):
    (d / "f").write_text("x")
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", str(d / "f" / "o")], d), "cannot be used")


@case
def output_in_proc(d):
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", "/proc/treesph_x"], d), "cannot be used")


@case
def output_holding_another_run(d):
    out = small_run(d)
    before = digests(out)
    verdict = expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", str(out)] + SMALL, d), "--overwrite")
    return verdict if digests(out) == before else "BAD: the other run's snapshots changed"


@case
def overwrite_replaces_all(d):
    out = small_run(d)
    shutil.copyfile(out / "snapshot_0001.hdf5", out / "snapshot_0005.hdf5")
    res = run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", str(out), "--overwrite"] + SMALL, d)
    return expect_ok(res, lambda: None if not (out / "snapshot_0005.hdf5").exists() else "a stale snapshot lingers")


@case
def restart_into_its_own_directory(d):
    out = small_run(d)
    before = digests(out)
    res = run(PY + ["run", "--restart", str(out / "snapshot_0001.hdf5")], d)

    def kept():
        aside = list(out.glob("superseded-*"))
        if not aside or digests(aside[0]).get("snapshot_0002.hdf5") != before["snapshot_0002.hdf5"]:
            return "the later snapshot was not kept aside"
        return None
    return expect_ok(res, kept)


@case
def stale_temporary_file(d):
    (d / "o").mkdir()
    (d / "o" / ".snapshot_0003.hdf5.tmp").write_bytes(b"half")
    res = run(PY + ["run", str(RUNS / "sod_1d.toml"), "--out", str(d / "o")] + SMALL, d)
    return expect_ok(res, lambda: "the stale file stayed" if list((d / "o").glob(".*.tmp")) else None)


def tmpfs(d, size="2500k"):
    mount = d / "tiny"
    mount.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)], check=False, capture_output=True)
    return mount if res.returncode == 0 else None


def umount(mount):
    if subprocess.run(["umount", str(mount)], check=False, capture_output=True).returncode != 0:
        subprocess.run(["umount", "-l", str(mount)], check=False, capture_output=True)   # still busy: detach


@case
def disk_full(d):
    mount = tmpfs(d)
    if mount is None:
        return "not run (no tmpfs)"
    try:
        res = run(PY + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(mount / "o"),
                        "--set", "initial_conditions.n_per_axis=16"], d)
        verdict = expect_error(res, "not enough disk space")
        if verdict == "clear error" and list((mount / "o").glob(".*.tmp")):
            verdict = "BAD: the temporary file stayed"
        return verdict
    finally:
        umount(mount)


@case
def disk_full_under_mpi(d):
    mount = tmpfs(d)
    if mount is None:
        return "not run (no tmpfs)"
    try:
        res = run(mpiexec() + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(mount / "o"),
                               "--set", "initial_conditions.n_per_axis=16"], d)
        return expect_error(res, "not enough disk space")
    finally:
        umount(mount)


# -- snapshots and restarts --------------------------------------------------------------------
@case
def scene_file_with_restart(d):
    out = small_run(d)
    return expect_error(run(PY + ["run", str(RUNS / "sod_1d.toml"), "--restart", str(out / "snapshot_0001.hdf5")], d),
                        "not both")


@case
def restart_changing_the_dimension(d):
    out = small_run(d)
    return expect_error(run(PY + ["run", "--restart", str(out / "snapshot_0001.hdf5"), "--out", str(d / "o"),
                                  "--set", "scene.dimension=2"], d), "cannot change scene.dimension")


@case
def restart_ending_before_its_snapshot(d):
    out = small_run(d)
    return expect_error(run(PY + ["run", "--restart", str(out / "snapshot_0001.hdf5"), "--out", str(d / "o"),
                                  "--set", "run.end_time=0.05"], d), "is not after the snapshot's time")


DAMAGE = {
    "no_header": (lambda f: f.__delitem__("Header"), "no Header group"),
    "no_scene_json": (lambda f: f["Parameters"].attrs.__delitem__("scene_json"), "no Parameters/scene_json"),
    "corrupt_scene_json": (lambda f: f["Parameters"].attrs.__setitem__("scene_json", np.bytes_(b"{x")), "corrupt"),
    "no_restart_state": (lambda f: f["Header"].attrs.__delitem__("treesph_tick"), "lacks treesph_tick"),
    "duplicate_ids": (lambda f: f["PartType0/ParticleIDs"].__setitem__(1, 0), "appears 2 times"),
    "outside_the_box": (lambda f: f["PartType0/Coordinates"].__setitem__((5, 0), 7.5), "outside the periodic box"),
    "negative_mass": (lambda f: f["PartType0/Masses"].__setitem__(3, -1.0), "has mass -1.0"),
    "missing_density": (lambda f: f["PartType0"].__delitem__("Density"), "lacks Density"),
}


def _damaged(name):
    damage, needle = DAMAGE[name]

    def fn(d):
        out = small_run(d)
        bad = damaged_copy(out / "snapshot_0001.hdf5", d / f"{name}.hdf5", damage)
        return expect_error(run(PY + ["run", "--restart", str(bad), "--out", str(d / "o")], d), needle, str(bad))
    fn.__name__ = f"restart_from_{name}"
    return fn


for _name in DAMAGE:
    case(_damaged(_name))


@case
def info_of_a_text_file(d):
    (d / "x.hdf5").write_text("not hdf5")
    return expect_error(run(PY + ["info", str(d / "x.hdf5")], d), "cannot read")


@case
def single_file_named_like_a_part(d):
    out = small_run(d)
    shutil.copyfile(out / "snapshot_0000.hdf5", d / "pair.0.hdf5")
    shutil.copyfile(out / "snapshot_0002.hdf5", d / "pair.1.hdf5")
    res = run(PY + ["info", str(d / "pair.1.hdf5")], d)
    return expect_ok(res, lambda: None if "Header/Time = 0.1" in res["out"] else "read the wrong file")


def _signal(sig, mpi=False):
    """A batch system's warning signal mid-run: a checkpoint, a clean exit, and a restart from the
    checkpoint (on the same launcher) that ends bit for bit where the uninterrupted run ends."""
    def fn(d):
        launcher = mpiexec() if mpi else PY
        scene = [str(RUNS / "sod_1d.toml"), "--set", "initial_conditions.n_left=400", "--set", "run.end_time=0.4",
                 "--set", "run.output_interval=0.02"]
        straight = run(launcher + ["run"] + scene + ["--out", str(d / "a")], d)
        assert straight["code"] == 0, straight["err"]
        proc = subprocess.Popen(launcher + ["run"] + scene + ["--out", str(d / "o")], cwd=d, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        for line in proc.stdout:
            if "output snapshot_0001" in line:
                os.killpg(proc.pid, sig) if mpi else proc.send_signal(sig)
                break
        out, err = proc.communicate(timeout=300)
        checkpoints = list((d / "o").glob("checkpoint_*.hdf5"))
        if proc.returncode != 0 or "Traceback" in err:
            return f"BAD: exit {proc.returncode}" + (" with a traceback" if "Traceback" in err else "")
        if len(checkpoints) != 1 or "--restart" not in out:
            return "BAD: no checkpoint"
        final = max((d / "a").glob("snapshot_*.hdf5")).name
        return expect_ok(run(launcher + ["run", "--restart", str(checkpoints[0])], d),
                         lambda: same_particles(d / "a" / final, d / "o" / final))
    fn.__name__ = f"{signal.Signals(sig).name.lower()}{'_under_mpi' if mpi else ''}"
    return fn


for _sig in (signal.SIGTERM, signal.SIGUSR1, signal.SIGINT, signal.SIGHUP):
    case(_signal(_sig))
case(_signal(signal.SIGTERM, mpi=True))


@case
def sigkill_and_restart_at_32_cubed(d):
    """SIGKILL the shipped 3D Sedov blast mid-run, restart from its last snapshot: bit for bit."""
    straight = run(PY + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(d / "a")], d, timeout=600)
    assert straight["code"] == 0, straight["err"]
    proc = subprocess.Popen(PY + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(d / "b")], cwd=d,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if "output snapshot_0002" in line:
            time.sleep(0.5)
            proc.kill()
            break
    proc.wait()
    last = max((d / "b").glob("snapshot_*.hdf5"))
    res = run(PY + ["run", "--restart", str(last)], d, timeout=600)

    return expect_ok(res, lambda: same_particles(d / "a" / "snapshot_0005.hdf5", d / "b" / "snapshot_0005.hdf5"))


def _readable(path):
    """A snapshot is whole if every particle field reads back with the Header's count."""
    try:
        with h5py.File(path, "r") as f:
            count = int(f["Header"].attrs["NumPart_ThisFile"][0])
            return all(f["PartType0"][k].shape[0] == count and np.isfinite(f["PartType0"][k][...]).all()
                       for k in f["PartType0"])
    except (OSError, KeyError):
        return False


@case
def sigkill_at_random_points_during_writes(d, kills=12, seed=2026):
    """SIGKILL a run that writes often (Sedov 16^3 to t = 0.2, a snapshot every 8e-4) twelve times,
    restarting it from its newest snapshot each time (the restart is killed in turn).  Every other
    kill lands at a random moment; the others wait for a snapshot's temporary file to appear and kill
    while it is being written.  Every file carrying a snapshot's name must read back whole, no
    snapshot may change or vanish, and the run finished after the last kill must equal the straight
    run bit for bit."""
    scene = ["--set", "initial_conditions.n_per_axis=16", "--set", "run.end_time=0.2",
             "--set", "run.output_interval=0.0008"]       # ~12 s of stepping here, 250 snapshots
    straight = run(PY + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(d / "a")] + scene, d, timeout=600)
    assert straight["code"] == 0, straight["err"]
    rng = np.random.default_rng(seed)
    out, seen, during_write, killed = d / "b", {}, 0, 0
    cmd = PY + ["run", str(RUNS / "sedov_3d.toml"), "--out", str(out)] + scene
    for attempt in range(kills):
        started = time.time()
        proc = subprocess.Popen(cmd, cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(1.0, 2.0))          # start-up is ~1 s; a 16^3 snapshot is written every ~0.05 s
        if attempt % 2:                            # targeted: wait for a write to begin
            deadline = time.time() + 3.0
            while time.time() < deadline and proc.poll() is None and not _writing(out, started):
                time.sleep(0.002)
        if proc.poll() is not None:                # finished before the kill: nothing left to interrupt
            break
        proc.kill()
        proc.wait()
        killed += 1
        during_write += _writing(out, started)
        now = digests(out)
        broken = [name for name in now if name.startswith("snapshot_") and not _readable(out / name)]
        if broken:
            return f"BAD: {broken[0]} is not whole after a SIGKILL"
        lost = [name for name in seen if name not in now]
        if lost:
            return f"BAD: {lost[0]} vanished after a restart"
        changed = [name for name, digest in seen.items() if now[name] != digest]
        if changed:
            return f"BAD: {changed[0]} changed after a restart"
        seen.update(now)
        snapshots = sorted(out.glob("snapshot_*.hdf5"))
        if snapshots:
            cmd = PY + ["run", "--restart", str(snapshots[-1])]
    if killed < kills:
        return f"BAD: the run finished after {killed} of {kills} kills (too fast to test)"
    if during_write == 0:
        return "BAD: no kill landed during a write (the test did not test it)"
    final = max((d / "a").glob("snapshot_*.hdf5")).name
    # the last kill may land after the final snapshot was written: then there is nothing to finish
    res = run(cmd, d, timeout=600) if not (out / final).exists() else {"code": 0, "out": "", "err": ""}
    return (expect_ok(res, lambda: same_particles(d / "a" / final, out / final)),
            f"{killed} kills, {during_write} while a snapshot was being written")


def _writing(out, since):
    """Whether a snapshot's temporary file has been started by the current process."""
    for tmp in out.glob(".*.tmp"):
        try:
            if tmp.stat().st_mtime >= since:
                return True
        except FileNotFoundError:                  # renamed between the listing and the stat
            pass
    return False


@case
def a_nan_on_one_rank_stops_both(d):
    res = run(mpiexec()[:-2] + [str(ROOT / "tests" / "mpi" / "fail_rank.py"), "nan", str(d / "o")], d, timeout=120)
    return expect_error(res, "non-finite")


@case
def an_exception_on_one_rank_aborts_both(d):
    res = run(mpiexec()[:-2] + [str(ROOT / "tests" / "mpi" / "fail_rank.py"), "raise", str(d / "o")], d, timeout=120)
    if res["code"] is None:
        return "BAD: hangs"
    return "clear error" if res["code"] != 0 and "rank 1 of 2 failed" in res["err"] else f"BAD: exit {res['code']}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+")
    ap.add_argument("--docs", action="store_true", help="write the table to docs/validation/faults.md")
    args = ap.parse_args()
    unknown = sorted(set(args.only or ()) - set(CASES))
    if unknown:
        ap.error(f"--only: no case named {unknown[0]!r}; the cases are: {', '.join(CASES)}")
    rows = []
    for name, fn in CASES.items():
        if args.only and name not in args.only:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            try:
                verdict = fn(pathlib.Path(tmp))
            except Exception as exc:  # noqa: BLE001 - the audit itself broke: a bad case
                verdict = f"BAD: the case raised {type(exc).__name__}: {exc}"
            verdict, note = verdict if isinstance(verdict, tuple) else (verdict, "")
            rows.append({"case": name.replace("_", " "), "verdict": verdict, "note": note,
                         "wall": time.perf_counter() - t0})
            print(f"{name:42s} {verdict} {note} ({rows[-1]['wall']:.1f} s)", flush=True)
    bad = sum(r["verdict"].startswith("BAD") for r in rows)
    errors = sum(r["verdict"] == "clear error" for r in rows)
    ok = sum(r["verdict"] == "ok" for r in rows)
    print(f"\n{len(rows)} cases: {errors} clear errors, {ok} ok, {bad} bad, {len(rows) - errors - ok - bad} not run")
    if args.docs:
        from report import table, write_page

        write_page("faults", "Bad input and faults", (
            "The bad-input and fault audit (`analysis/fault_audit.py`): each case runs the `treesph` command "
            "(serial or `mpiexec -n 2`) and is judged from outside — a clear error (a non-zero exit below 128, "
            "the key, value or file named, no traceback), ok (checked: files kept, the answer bit for bit), or BAD.  "
            f"**{len(rows)} cases: {errors} clear errors, {ok} ok, {bad} bad.**  The fast classes are also tests "
            "(`tests/test_faults.py`).  The disk-full cases meet the free-space check made before each write; "
            "a write that fails half way (ENOSPC from a disk someone else filled) is tested there with a writer "
            "made to fail.  What treesph does in each situation: "
            "[running long jobs](../long-jobs.md).\n\n"
            + table(rows, [("case", "case"), ("verdict", "verdict"), ("note", "measured"), ("wall", "wall [s]")], {"wall": ".1f"})))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
