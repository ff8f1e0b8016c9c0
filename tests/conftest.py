import numpy as np
import pytest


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


@pytest.fixture(scope="session")
def star_cache(tmp_path_factory):
    """One cache of relaxed stars per test process (a 500-particle star takes ~45 s to relax): the
    encounter and the reader tests ask for the same star (under pytest-xdist each worker has its
    own)."""
    return str(tmp_path_factory.mktemp("stars"))


@pytest.fixture(scope="session")
def glass_cache(tmp_path_factory):
    """One cache of SPH glasses for the whole test run: a 16^3 glass takes ~30 s to make, and the
    glass, Evrard and Sedov tests share them as runs share out/glass."""
    return tmp_path_factory.mktemp("glasses")
