"""Periodic gravity: Ewald sums, the TreePM split, the mesh alone and 1D sheets, against exact results."""
import math

import numpy as np
import pytest

from treesph.exact.ewald import CUBIC_LATTICE_CONSTANT, ewald_gravity
from treesph.gravity.periodic import PeriodicGravity


def clustered(rng, n, dim):
    """Half uniform, half in a Gaussian clump of width 0.05 L: a field with near and far forces."""
    x = rng.random((n, dim))
    x[: n // 2] = np.mod(0.5 + 0.05 * rng.normal(size=(n // 2, dim)), 1.0)
    return x, rng.random(n) + 0.5


def pad3(x):
    out = np.zeros((len(x), 3))
    out[:, : x.shape[1]] = x
    return out


def relative_errors(acc, exact):
    return np.linalg.norm(acc - exact, axis=1) / np.linalg.norm(exact, axis=1)


@pytest.fixture(scope="module")
def fields():
    rng = np.random.default_rng(11)
    out = {}
    for dim in (2, 3):
        x, m = clustered(rng, 1000, dim)
        out[dim] = (x, m) + ewald_gravity(x, m, 1.0)
    return out


def test_ewald_cubic_lattice_constant():
    # one particle per box: its images and the neutralising background (Hernquist et al. 1991)
    acc, pot = ewald_gravity(np.array([[0.3, 0.2, 0.7]]), [2.0], 1.0, G=1.5)
    assert pot[0] == pytest.approx(1.5 * 2.0 * CUBIC_LATTICE_CONSTANT, rel=1e-9)
    assert np.abs(acc).max() < 1e-12
    # eight particles at spacing 1 in a box of side 2 are the same lattice: phi is unchanged
    q = np.array([[i, j, k] for i in range(2) for j in range(2) for k in range(2)], dtype=float) + 0.25
    _, pot8 = ewald_gravity(q, 2.0, 2.0, G=1.5)
    assert np.allclose(pot8, pot[0], rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_ewald_does_not_depend_on_the_split(fields, dim):
    x, m, acc, pot = fields[dim]
    acc2, pot2 = ewald_gravity(x, m, 1.0, alpha=6.0)
    assert np.abs(acc2 - acc).max() < 1e-9 * np.abs(acc).max()
    assert np.abs(pot2 - pot).max() < 1e-9 * np.abs(pot).max()


def test_ewald_2d_rods_against_a_sheet():
    # rods uniform along y at spacing L/64 approach a sheet: 2 pi G sigma (1 - 2 x / L) between sheets
    n = 64
    y = (np.arange(n) + 0.5) / n
    x = np.concatenate([np.column_stack([np.full(n, 0.0), y]), np.column_stack([np.full(n, 0.3), y])])
    acc, _ = ewald_gravity(x, 1.0 / n, 1.0, targets=np.array([0, n]))
    sigma = 1.0
    # sheet at 0 and 0.3 (periodic): force on the first from the second, d = 0.3, toward +x
    expected = 2.0 * math.pi * sigma * (1.0 - 2.0 * 0.3)
    assert acc[0, 0] == pytest.approx(expected, rel=1e-9)
    assert acc[1, 0] == pytest.approx(-expected, rel=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_treepm_matches_ewald(fields, dim):
    x, m, exact, pot_exact = fields[dim]
    solver = PeriodicGravity(dim, [1.0] * dim, 1.0, mesh=32, tolerance=1e-4)
    acc, pot = solver.accelerations(pad3(x), m)
    err = relative_errors(acc[:, :dim], exact)
    # the target is 1e-3 at the 99th percentile; measured 2e-4 (3D), 4e-4 (2D)
    assert np.percentile(err, 99) < 1e-3, np.percentile(err, 99)
    assert np.median(err) < 2e-4
    # the potential follows Ewald's convention (own images, mean density subtracted)
    assert np.percentile(np.abs(pot - pot_exact), 99) < 1e-3 * np.abs(pot_exact).mean()


@pytest.mark.parametrize("dim", [2, 3])
def test_treepm_error_falls_with_the_walk_tolerance_and_alone_the_mesh_is_worse(fields, dim):
    x, m, exact, _ = fields[dim]
    p99 = {}
    for label, kw in (("loose", dict(tolerance=3e-2)), ("tight", dict(tolerance=1e-4)),
                      ("cic", dict(tolerance=1e-4, assignment="cic", interlace=False)),
                      ("pm", dict(method="pm"))):
        acc, _ = PeriodicGravity(dim, [1.0] * dim, 1.0, mesh=32, **kw).accelerations(pad3(x), m)
        p99[label] = np.percentile(relative_errors(acc[:, :dim], exact), 99)
    assert p99["tight"] < p99["loose"]
    # measured: CIC without interlacing 1.4e-2 / 1.3e-2; the mesh alone smooths the clump: > 10%
    assert p99["cic"] > 3 * p99["tight"]
    assert p99["pm"] > 0.1


@pytest.mark.parametrize("dim", [2, 3])
def test_exact_short_range_walk_plus_mesh(fields, dim):
    # the short-range walk with an exact (theta = 0) criterion plus the mesh: no worse than the default
    x, m, exact, _ = fields[dim]
    acc, _ = PeriodicGravity(dim, [1.0] * dim, 1.0, mesh=32, criterion="bh", theta=0.0).accelerations(pad3(x), m)
    assert np.percentile(relative_errors(acc[:, :dim], exact), 99) < 1e-3


@pytest.mark.parametrize("dim", [2, 3])
def test_a_lattice_feels_no_force(dim):
    n = 8
    q = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) / n] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    acc, _ = PeriodicGravity(dim, [1.0] * dim, 1.0).accelerations(pad3(q), np.ones(len(q)))
    assert np.abs(acc).max() < 1e-12 * 4.0 * math.pi * n ** dim


def test_sheets_1d_against_direct_periodic_sum(rng):
    x = rng.random(300)
    m = rng.random(300)
    acc, pot = PeriodicGravity(1, [1.0], 2.0).accelerations(pad3(x[:, None]), m)
    d = x[None, :] - x[:, None]
    d -= np.round(d)
    # the periodic sheet force with a neutralising background: 2 pi G m (sign d - 2 d / L)
    direct = 2.0 * math.pi * 2.0 * np.sum(m[None, :] * (np.sign(d) - 2.0 * d), axis=1)
    assert np.abs(acc[:, 0] - direct).max() < 1e-10 * np.abs(direct).max()


def test_tilted_plane_wave_of_rods():
    # Zeldovich: grad^2 phi = 4 pi G rho_bar delta and delta = -div psi give a = 4 pi G rho_bar psi for
    # a continuous medium; rods on a lattice add their discreteness, which Ewald sums include
    errors = []
    for n in (32, 64):
        q = np.stack(np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij"),
                     axis=-1).reshape(-1, 2)
        k = 2 * np.pi * np.array([2.0, 1.0])
        psi = -0.3 * np.outer(np.sin(q @ k), k / (k @ k))
        x = np.mod(q + psi, 1.0)
        mass = np.full(len(q), 1.0 / len(q))
        acc, _ = PeriodicGravity(2, [1.0, 1.0], 1.0).accelerations(pad3(x), mass)
        targets = np.arange(0, len(q), 7)
        exact, _ = ewald_gravity(x, mass, 1.0, targets=targets)
        scale = 4.0 * math.pi * np.abs(psi).max()
        # measured: 1.5e-4 and 7.5e-5 of the largest force
        assert np.percentile(np.linalg.norm(acc[targets, :2] - exact, axis=1), 99) < 1e-3 * scale
        errors.append(np.percentile(np.linalg.norm(exact - 4.0 * math.pi * psi[targets], axis=1), 99) / scale)
    # the lattice's discreteness fades at second order: measured 1.1e-2 -> 2.9e-3
    assert errors[0] < 0.02 and errors[1] < errors[0] / 3.0


def test_exponential_integral_against_scipy():
    from scipy.special import exp1

    from treesph.gravity.shortrange import exponential_integral_e1

    x = np.concatenate([np.geomspace(1e-8, 1.0, 200), np.linspace(1.0, 60.0, 400)])
    assert np.allclose(exponential_integral_e1(x), exp1(x), rtol=1e-13, atol=0.0)


def test_bad_short_range_arguments():
    with pytest.raises(ValueError, match="must be below half the mesh"):
        PeriodicGravity(3, [1.0] * 3, 1.0, mesh=8, split_cells=2.0)   # r_cut = 12 cells > 8 / 2
    from treesph.gravity.shortrange import short_range_gravity
    from treesph.tree.hot import HashedOctTree

    tree = HashedOctTree(np.random.default_rng(0).random((20, 3)), np.ones(20), 3, np.zeros(3), np.ones(3),
                         np.ones(3), 8)
    with pytest.raises(ValueError, match="r_cut < L/2"):
        short_range_gravity(tree, np.zeros(20), None, 1.0, 0.1, 0.6, 0.5, "bh", 0.0, None, 32)
    with pytest.raises(ValueError, match="assignment must be"):
        PeriodicGravity(3, [1.0] * 3, 1.0, assignment="ngp")


def test_tree_gravity_in_a_periodic_box_is_treepm(fields):
    # the public Tree in a periodic box: TreePM against Ewald sums, the same accuracy as the solver's
    from treesph import Tree

    x, m, exact, pot = fields[3]
    acc, phi = Tree(x, m, box=1.0).gravity(criterion="sw", tolerance=1e-5)
    assert acc.shape == (len(m), 3)
    assert np.percentile(relative_errors(acc, exact), 99) < 1e-3
    assert np.abs(phi - pot).max() < 1e-2 * np.abs(pot).max()
    with pytest.raises(ValueError, match="mixes them"):
        Tree(x, m, box=[1.0, None, 1.0]).gravity()
