"""A normal (non-editable) install works: the package, its compiled extensions and its shipped
scenes come from the installed wheel, not from the source tree (issue: `treesph stability` died
from a `pip install .` because it looked for runs/ next to the sources)."""
import pathlib
import subprocess
import sys
import sysconfig

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _source_with_built_extensions(tmp):
    """A copy of the source tree (the files git tracks, the generated C and the compiled
    extensions), with each extension also where setuptools' build_ext looks for it (build/lib.*):
    built without build isolation (Cython is in the test extra), cythonize and build_ext then find
    them up to date and the wheel is packed from them instead of compiling them all again (three
    minutes of CI; an isolated build installs a fresh Cython, whose headers are newer than any C).
    The compilation itself is what the suite's own install did."""
    import shutil

    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False)
    if listed.returncode != 0:
        return ROOT                       # not a git checkout: build from the tree itself
    source = tmp / "source"
    built = source / "build" / f"lib.{sysconfig.get_platform()}-{sys.implementation.cache_tag}"
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    generated = []
    for name in listed.stdout.split("\n"):
        if name and (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
            if name.startswith("treesph/") and name.endswith(".pyx"):
                generated.append(name[:-len(".pyx")])
    # dated now, after the sources and Cython's own headers (copy, not copy2): the C after them,
    # the extensions after the C
    for stem in generated:
        if (ROOT / (stem + ".c")).is_file():
            shutil.copy(ROOT / (stem + ".c"), source / (stem + ".c"))
    for stem in generated:
        extension = ROOT / (stem + suffix)
        if extension.is_file():
            (built / stem).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(extension, built / (stem + suffix))
    return source


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh environment holding treesph from its wheel, with the test environment's other
    packages visible (numpy, h5py, ... are not reinstalled)."""
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    import importlib.util

    # the test environment has the build requirements only if someone installed them (an editable
    # install builds in an isolated environment): otherwise pip fetches them, as for any user
    isolation = ["--no-build-isolation"] if importlib.util.find_spec("Cython") else []
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w", str(wheels),
                    str(_source_with_built_extensions(tmp))], check=True, cwd=tmp, timeout=900)
    env_dir = tmp / "env"
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True, timeout=300)
    python = env_dir / "bin" / "python"
    wheel = next(wheels.glob("treesph-*.whl"))
    # the new environment's own pip: a `pip install --prefix` from the test environment would also
    # uninstall the test environment's treesph
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-compile", "--no-index", "-q", str(wheel)],
                   check=True, timeout=600)
    site = pathlib.Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                       check=True, capture_output=True, text=True).stdout.strip())
    # the dependencies from the test environment (after the install, so its pip never saw them)
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = tmp / "work"
    work.mkdir()
    return python, env_dir, work


def _treesph(installed, *args):
    python, env_dir, work = installed
    return subprocess.run([str(python), "-m", "treesph", *args], capture_output=True, text=True, cwd=work,
                          timeout=600, check=False)


def test_the_installed_package_is_not_the_source_tree(installed):
    python, env_dir, work = installed
    where = subprocess.run([str(python), "-c", "import treesph, treesph.tree.hot as h; print(treesph.__file__); "
                            "print(h.__file__)"], capture_output=True, text=True, cwd=work, check=True).stdout
    for line in where.split():
        assert pathlib.Path(line).resolve().is_relative_to(env_dir.resolve()), where


def test_the_cli_from_a_normal_install(installed):
    python, env_dir, work = installed
    res = _treesph(installed, "list")
    assert res.returncode == 0, res.stderr
    assert str(env_dir / "share" / "treesph" / "runs") in res.stdout
    assert {line.split()[0] for line in res.stdout.splitlines()[1:]} == {p.stem for p in (ROOT / "runs").glob("*.toml")}
    res = _treesph(installed, "run", "sod_1d", "--out", "out", "--quiet")
    assert res.returncode == 0 and res.stdout.startswith("done: "), res.stderr
    snapshots = sorted((work / "out").glob("snapshot_*.hdf5"))
    assert len(snapshots) == 5          # t = 0 and every 0.05 to 0.2 (runs/sod_1d.toml)
    res = _treesph(installed, "info", str(snapshots[-1]))
    assert res.returncode == 0 and "sod_1d" in res.stdout, res.stderr
    res = _treesph(installed, "schema", "run")
    assert res.returncode == 0 and "end_time" in res.stdout, res.stderr
