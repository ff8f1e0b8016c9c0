import os
import pathlib

import numpy as np
import pytest

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"


def plummer(n, rng, scale=1.0):
    """Positions of a Plummer sphere (Aarseth, Henon & Wielen 1974 inverse-CDF sampling)."""
    x = rng.uniform(0.0, 1.0, n)
    r = scale / np.sqrt(x ** (-2.0 / 3.0) - 1.0)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return r[:, None] * v


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def _shared_directory(tmp_path_factory, name):
    """A directory shared by every pytest-xdist worker of this run (their base temporary directories'
    parent), or the run's own when there are no workers."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    path = base / name
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="session")
def seed_star_glass(tmp_path_factory):
    """seed(cache, scene, sets): put the glass the star of `scene` (with `sets`) starts from into the
    star cache directory `cache`, made once for the whole run.  A star's 16^3 glass takes ~35 s, and
    half a dozen tests each relax a star in their own empty cache (the cold-cache, fault and MPI
    tests need the star itself uncached, not its glass).  The glass is made under a file lock in a
    directory all workers share, so one worker makes it and the others wait for it."""
    import fcntl
    import shutil

    from treesph.config import load_scene
    from treesph.scenes import glass

    shared = _shared_directory(tmp_path_factory, "star_glasses")

    def seed(cache, scene, sets=()):
        config = load_scene(scene, sets=sets)
        ic = config["initial_conditions"]
        # a relaxed star's relaxation starts from relax_start (the encounter's star too), an
        # unrelaxed one is built from start
        start = ic.get("relax_start", "glass") if ic.get("relaxed", True) else ic.get("start", "glass")
        if start != "glass":
            return None
        side = glass.glass_side(ic["n_particles"])
        with open(shared / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            made = glass.glass_file(config["hydro"], side, str(shared))
        cache = pathlib.Path(cache)
        cache.mkdir(parents=True, exist_ok=True)
        shutil.copy2(made, cache / pathlib.Path(made).name)
        return cache / pathlib.Path(made).name

    return seed


@pytest.fixture(scope="session")
def star_cache(tmp_path_factory, seed_star_glass):
    """One cache of relaxed stars per test process (a 500-particle star takes ~45 s to relax): the
    encounter and the reader tests ask for the same star (under pytest-xdist each worker has its
    own), seeded with the glass of the main job's star."""
    cache = tmp_path_factory.mktemp("stars")
    seed_star_glass(cache, RUNS / "tde.toml")
    return str(cache)


@pytest.fixture(scope="session")
def glass_cache(tmp_path_factory):
    """One cache of SPH glasses for the whole test run: a 16^3 glass takes ~30 s to make, and the
    glass, Evrard and Sedov tests share them as runs share out/glass."""
    return tmp_path_factory.mktemp("glasses")
