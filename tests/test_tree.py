import numpy as np
import pytest

from treesph import Tree
from treesph.tree.keys import keys_to_coords, max_level
from conftest import RUNS, plummer


def _invariants(tree, pos, mass):
    hot = tree.hot
    dim = tree.dim
    n = len(mass)
    leaves = hot.leaves()
    # every particle in exactly one leaf
    cover = np.zeros(n, dtype=int)
    for c in leaves:
        cover[hot.cell_start[c]:hot.cell_start[c] + hot.cell_count[c]] += 1
    assert np.all(cover == 1)
    assert hot.cell_count[0] == n and hot.cell_start[0] == 0
    # each cell's particles share its key prefix and lie in its bounding box
    levels, _ = keys_to_coords(hot.cell_key, dim)
    bits = max_level(dim)
    spos = pos[tree.order]
    for c in range(hot.n_cells):
        s, k = hot.cell_start[c], hot.cell_count[c]
        shift = np.uint64(dim * (bits - levels[c]))
        assert np.all((hot.keys[s:s + k] >> shift) == hot.cell_key[c])
        assert np.all(spos[s:s + k] >= hot.cell_lo[c, :dim]) and np.all(spos[s:s + k] <= hot.cell_hi[c, :dim])
    # children by key arithmetic through the hash table: contiguous ranges summing to the parent
    internal = np.flatnonzero(hot.cell_childmask)
    for c in internal:
        kids = [o for o in range(2 ** dim) if hot.cell_childmask[c] & (1 << o)]
        idx = hot.find((hot.cell_key[c] << np.uint64(dim)) | np.array(kids, dtype=np.uint64))
        assert np.all(idx >= 0)
        assert hot.cell_count[idx].sum() == hot.cell_count[c]
        assert hot.cell_start[idx[0]] == hot.cell_start[c]
        assert np.all(np.diff(hot.cell_start[idx]) == hot.cell_count[idx[:-1]])
    missing = [o for o in range(2 ** dim) if not hot.cell_childmask[internal[0]] & (1 << o)]
    if missing:
        key = (hot.cell_key[internal[0]] << np.uint64(dim)) | np.uint64(missing[0])
        assert hot.find([key])[0] == -1
    assert np.array_equal(hot.find(hot.cell_key), np.arange(hot.n_cells))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_tree_invariants_and_moments(dim, rng):
    n = 3000
    pos = plummer(n, rng)[:, :dim]
    mass = rng.uniform(0.5, 1.5, n)
    tree = Tree(pos, mass, leaf_size=6)
    _invariants(tree, pos, mass)
    hot = tree.hot
    assert not hot.has_moments
    hot.build_moments()
    spos = np.zeros((n, 3))
    spos[:, :dim] = pos[tree.order]
    smass = mass[tree.order]
    for c in rng.choice(hot.n_cells, 200, replace=False):
        s, k = hot.cell_start[c], hot.cell_count[c]
        m = smass[s:s + k]
        x = spos[s:s + k]
        com = (m[:, None] * x).sum(0) / m.sum()
        assert np.isclose(hot.cell_mass[c], m.sum(), rtol=1e-13)
        assert np.allclose(hot.cell_com[c], com, rtol=1e-12, atol=1e-12 * np.abs(x).max())
        d = x - com
        r2 = (d ** 2).sum(1)
        q = np.einsum("i,ij,ik->jk", m, 3 * d, d) - np.eye(3) * (m * r2).sum()
        qref = q[np.triu_indices(3)]
        assert np.allclose(hot.cell_quad[c], qref, rtol=1e-9, atol=1e-10 * np.abs(qref).max() + 1e-300)
        assert np.isclose(hot.cell_bmax[c], np.sqrt(r2.max()), rtol=1e-12)
        assert np.isclose(hot.cell_b3[c], (m * r2 ** 1.5).sum(), rtol=1e-12)
        assert np.isclose(hot.cell_b4[c], (m * r2 ** 2).sum(), rtol=1e-12)
    # the masses of the leaves sum to the total
    assert np.isclose(hot.cell_mass[hot.leaves()].sum(), mass.sum(), rtol=1e-13)


def test_periodic_box_and_mixed_axes(rng):
    pos = rng.uniform(0, 1, (2000, 3)) * [2.0, 1.0, 3.0]
    tree = Tree(pos, 1.0, box=[2.0, 1.0, None])
    _invariants(tree, pos, np.ones(2000))
    lo, size, period = tree.hot.root
    assert np.allclose(period, [2.0, 1.0, 0.0])
    assert np.allclose(size[:2], [2.0, 1.0]) and lo[0] == 0.0


def test_coincident_particles_stop_at_depth_limit(rng):
    pos = np.vstack([np.zeros((500, 3)), rng.uniform(-1, 1, (100, 3))])
    tree = Tree(pos, 1.0, leaf_size=4)
    _invariants(tree, pos, np.ones(600))
    leaves = tree.hot.leaves()
    assert tree.hot.cell_count[leaves].max() >= 500  # one deep leaf holds them all


def test_single_particle_and_line():
    tree = Tree([[1.0, 2.0, 3.0]], [2.0])
    assert tree.n_cells == 1
    x = np.linspace(0, 1, 1000)
    line = np.stack([x, 2 * x, -x], axis=1)
    tree = Tree(line, 1.0)
    _invariants(tree, line, np.ones(1000))


def test_memory_per_particle_is_bounded(rng):
    n = 20000
    tree = Tree(plummer(n, rng), 1.0)
    tree.hot.build_moments()
    assert tree.memory_bytes() / n < 200


def test_adopted_arrays_move_with_the_particles_and_refit_without_a_copy():
    # the run's tree shares the particles' key-ordered positions and masses (no copies); after the
    # particles move in place, a refit with that same array gives what a fresh tree gives
    from treesph.tree.hot import HashedOctTree
    from treesph.tree.neighbors import neighbor_search

    rng = np.random.default_rng(5)
    n = 3000
    pos = rng.random((n, 3))
    mass = rng.uniform(0.5, 1.5, n)
    tree = HashedOctTree(pos, mass, 3, np.zeros(3), np.ones(3), np.zeros(3), 16)
    own_pos, own_mass = pos[tree.order].copy(), mass[tree.order].copy()
    with pytest.raises(ValueError, match="own positions"):
        tree.adopt(own_pos + 1e-12, own_mass)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        tree.adopt(own_pos[:, :2].copy(), own_mass)
    tree.adopt(own_pos, own_mass)
    assert tree.pos is own_pos and tree.mass is own_mass
    own_pos += 0.02 * rng.standard_normal((n, 3))       # a drift, in place
    own_pos.clip(0.0, 1.0, out=own_pos)
    tree.refit(own_pos)
    radius = np.full(n, 0.06)
    offsets, index, _ = neighbor_search(tree, radius, False, 32, False)
    d = np.sqrt(((own_pos[:, None, :] - own_pos[None, :, :]) ** 2).sum(axis=2))
    for i in range(0, n, 97):
        expected = np.flatnonzero((d[i] < 0.06) & (np.arange(n) != i))
        assert index[offsets[i]:offsets[i + 1]].tolist() == expected.tolist()


def test_a_run_tree_shares_the_particle_arrays(tmp_path):
    from treesph.simulation import Simulation

    sim = Simulation.from_scene(RUNS / "sedov_3d.toml", quiet=True, initial_conditions={"n_per_axis": 10},
                                run={"output_dir": str(tmp_path)})
    sim.step()
    assert sim.tree.hot.pos is sim.particles.pos and sim.tree.hot.mass is sim.particles.mass


@pytest.mark.parametrize("dim, n, group_size", [(3, 30000, 64), (3, 5000, 16), (2, 20000, 32), (1, 3000, 16), (3, 40, 64)])
def test_the_global_top_forms_the_serial_trees_groups(dim, n, group_size):
    """The domain decomposition's groups (TopTree, from counts of key ranges alone) are the ones
    the serial tree forms (HashedOctTree.groups): the same particle ranges, a clustered and a
    uniform population, every dimension; and their work is the particles' summed.  (A group size
    below the leaf size, 12, is not one the runs use: the serial tree cannot split its leaves.)"""
    from mpi4py import MPI

    from treesph.parallel.decomposition import TopTree
    from treesph.tree.api import DEFAULT_LEAF_SIZE
    from treesph.tree.hot import HashedOctTree

    rng = np.random.default_rng(n + dim)
    pos = np.zeros((n, 3))
    pos[:, :dim] = np.concatenate([rng.normal(0.5, 0.04, (n // 2, dim)), rng.uniform(0, 1, (n - n // 2, dim))]).clip(0, 0.999)
    tree = HashedOctTree(pos, np.ones(n), dim, np.zeros(3), np.ones(3), np.zeros(3), DEFAULT_LEAF_SIZE)
    start, count, _, _ = tree.groups(group_size)
    keys = tree.keys.copy()
    work = rng.uniform(0.5, 2.0, n)
    top = TopTree(MPI.COMM_SELF, keys, work, dim, group_size)
    assert np.array_equal(top.group_count, count)
    assert np.array_equal(np.searchsorted(keys, top.group_lo_key, side="left"), start)
    assert np.array_equal(np.searchsorted(keys, top.group_hi_key, side="right"), start + count)
    assert np.allclose(top.group_work, np.add.reduceat(work, start), rtol=1e-12)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_key_levels_are_the_place_holder_bits_position(dim):
    """A cell key at level L is a place-holder bit 1 << (d L) above d L path bits: key_levels
    recovers L for random keys at every level, the root (key 1) at level 0."""
    from treesph.parallel.decomposition import key_levels

    rng = np.random.default_rng(dim)
    level = rng.integers(0, 63 // dim + 1, 50000)
    bit = np.left_shift(np.uint64(1), (level * dim).astype(np.uint64))
    keys = bit | (rng.integers(0, 2 ** 63, 50000, dtype=np.uint64) & (bit - np.uint64(1)))
    assert np.array_equal(key_levels(keys, dim), level)
    assert key_levels(np.array([1], dtype=np.uint64), dim)[0] == 0
