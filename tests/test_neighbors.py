import numpy as np
import pytest
from scipy.spatial import cKDTree

from treesph import Tree
from conftest import plummer


def brute_force(pos, radius, box, mode):
    """Neighbour sets by direct distance computation (minimum image on periodic axes)."""
    n, dim = pos.shape
    out = []
    for i in range(n):
        d = pos - pos[i]
        for a in range(dim):
            if np.isfinite(box[a]):
                d[:, a] -= box[a] * np.round(d[:, a] / box[a])
        r = np.sqrt((d ** 2).sum(1))
        reach = radius[i] if mode == "gather" else np.maximum(radius[i], radius)
        hits = set(np.flatnonzero(r < reach).tolist())
        hits.discard(i)
        out.append(hits)
    return out


def as_sets(offsets, index):
    return [set(index[offsets[i]:offsets[i + 1]].tolist()) for i in range(len(offsets) - 1)]


CASES = []
for dim in (1, 2, 3):
    for periodic in (False, True):
        for layout in ("uniform", "clustered"):
            for mode in ("gather", "symmetric"):
                CASES.append((dim, periodic, layout, mode))


@pytest.mark.parametrize("dim,periodic,layout,mode", CASES)
def test_equal_to_brute_force(dim, periodic, layout, mode, rng):
    n = 1500
    if layout == "uniform":
        pos = rng.uniform(0, 1, (n, dim))
    else:
        pos = np.mod(0.5 + 0.08 * plummer(n, rng)[:, :dim], 1.0)
    box = np.full(dim, 1.0 if periodic else np.inf)
    # variable radius, larger where particles are sparse, as SPH smoothing lengths are
    base = {1: 8.0, 2: 30.0, 3: 50.0}[dim]
    counts = cKDTree(pos).query(pos, k=12)[0][:, -1]
    radius = np.minimum(counts * rng.uniform(0.8, 1.6, n), 0.45)
    tree = Tree(pos, 1.0, box=1.0 if periodic else None)
    offsets, index = tree.neighbors(radius, mode=mode)
    assert offsets.shape == (n + 1,) and offsets[-1] == index.size
    assert as_sets(offsets, index) == brute_force(pos, radius, box, mode)
    del base


def test_periodic_images_across_faces_and_mixed_axes(rng):
    # particles hugging the faces: every neighbour is through a periodic image
    n = 600
    pos = rng.uniform(0, 1, (n, 3)) * [1.0, 2.0, 0.5]
    pos[:, 0] = np.where(rng.uniform(size=n) < 0.5, pos[:, 0] * 0.05, 1 - pos[:, 0] * 0.05)
    box = [1.0, 2.0, None]
    radius = np.full(n, 0.12)
    tree = Tree(pos, 1.0, box=box)
    offsets, index = tree.neighbors(radius)
    assert as_sets(offsets, index) == brute_force(pos, radius, np.array([1.0, 2.0, np.inf]), "gather")


def test_small_periodic_box_tests_every_image(rng):
    # few particles per period: groups wider than L - 2r take the pair-by-pair minimum image
    pos = rng.uniform(0, 1, (40, 2))
    radius = rng.uniform(0.2, 0.49, 40)
    tree = Tree(pos, 1.0, box=1.0, leaf_size=64)
    offsets, index = tree.neighbors(radius, mode="symmetric")
    assert as_sets(offsets, index) == brute_force(pos, radius, np.ones(2), "symmetric")


def test_matches_ckdtree_query_pairs(rng):
    n = 20000
    pos = rng.uniform(0, 1, (n, 3))
    r = 0.04
    offsets, index = Tree(pos, 1.0, box=1.0).neighbors(r)
    pairs = cKDTree(pos, boxsize=1.0).query_pairs(r, output_type="ndarray")
    assert index.size == 2 * len(pairs)
    rows = np.repeat(np.arange(n), np.diff(offsets))
    mine = np.sort(rows[rows < index] * n + index[rows < index])
    theirs = np.sort(pairs[:, 0].astype(np.int64) * n + pairs[:, 1])
    assert np.array_equal(mine, theirs)


def test_degenerate_inputs(rng):
    offsets, index = Tree([[0.5, 0.5]], 1.0).neighbors(0.1)
    assert offsets.tolist() == [0, 0] and index.size == 0
    pos = np.zeros((30, 3))
    offsets, index = Tree(pos, 1.0).neighbors(1e-3)
    assert np.all(np.diff(offsets) == 29)
    # extreme clustering over 10 decades in radius
    r = 10 ** rng.uniform(-10, 0, 1500)
    v = rng.normal(size=(1500, 3))
    pos = r[:, None] * v / np.linalg.norm(v, axis=1)[:, None]
    radius = np.maximum(0.3 * r, 1e-11)
    offsets, index = Tree(pos, 1.0).neighbors(radius, mode="symmetric")
    assert as_sets(offsets, index) == brute_force(pos, radius, np.full(3, np.inf), "symmetric")


def test_neighbour_search_builds_no_multipoles(rng):
    # physics a scene does not switch on costs nothing: no moments for a pure neighbour search
    tree = Tree(rng.uniform(0, 1, (500, 3)), 1.0)
    tree.neighbors(0.1)
    assert not tree.hot.has_moments and tree.hot.moment_builds == 0
    tree.gravity()
    tree.gravity()
    assert tree.hot.moment_builds == 1


@pytest.mark.parametrize("dim,periodic", [(1, True), (2, False), (3, False), (3, True)])
def test_cross_search_appends_the_other_trees_particles_as_brute_force_finds_them(dim, periodic, rng):
    """The MPI halo's search (treesph.hydro.driver.HaloTrees): a rank's active particles find their
    ghosts in the ghosts' own tree; each row keeps its own list first, then the ghosts within
    max(h_i, h_j) (minimum image), ascending, as rows after the rank's; dark-matter ghosts excluded."""
    from treesph.tree.hot import HashedOctTree
    from treesph.tree.neighbors import cross_neighbor_search, neighbor_search

    box = np.where(np.arange(3) < dim, 1.0, 0.0) if periodic else np.zeros(3)
    n_own, n_ghost = 1200, 500
    own, ghosts = (np.hstack([rng.random((m, dim)), np.zeros((m, 3 - dim))]) for m in (n_own, n_ghost))
    radius = {1: 0.01, 2: 0.08, 3: 0.15}[dim]
    r_own, r_ghost = (rng.uniform(0.5, 1.5, m) * radius for m in (n_own, n_ghost))
    trees = [HashedOctTree(x, np.ones(len(x)), dim, np.zeros(3), np.ones(3), box, 8) for x in (own, ghosts)]
    own, ghosts = trees[0].pos, trees[1].pos              # key order, as the particles are kept
    r_own, r_ghost = r_own[trees[0].order], r_ghost[trees[1].order]
    active = (rng.random(n_own) < 0.4).astype(np.uint8)
    gas = (rng.random(n_ghost) < 0.8).astype(np.uint8)
    offsets, index, _ = neighbor_search(trees[0], r_own, True, 32, False, active)
    n_rows = n_own + n_ghost + 7                           # rows beyond the ghosts stay empty too
    out_offsets, out_index = cross_neighbor_search(trees[0], r_own, active, trees[1], r_ghost, offsets, index,
                                                   n_own, n_rows, gas)
    assert out_offsets.shape == (n_rows + 1,) and out_offsets[-1] == len(out_index)
    assert np.all(np.diff(out_offsets[n_own:]) == 0)
    periods = np.where(box > 0, box, np.inf)
    found = 0
    for i in range(n_own):
        row = out_index[out_offsets[i]:out_offsets[i + 1]]
        first = index[offsets[i]:offsets[i + 1]]
        assert np.array_equal(row[:len(first)], first)
        d = ghosts - own[i]
        wrap = np.isfinite(periods)
        d[:, wrap] -= periods[wrap] * np.round(d[:, wrap] / periods[wrap])
        within = np.sqrt((d ** 2).sum(1)) < np.maximum(r_own[i], r_ghost)
        expected = n_own + np.flatnonzero(within & gas.astype(bool)) if active[i] else np.zeros(0, dtype=int)
        assert np.array_equal(row[len(first):], expected), i
        found += len(expected)
    assert found > 3 * n_own * active.mean()           # the test has ghosts to find


def test_cross_search_refuses_mismatched_arrays(rng):
    from treesph.tree.hot import HashedOctTree
    from treesph.tree.neighbors import cross_neighbor_search

    x = rng.random((50, 3))
    tree = HashedOctTree(x, np.ones(50), 3, np.zeros(3), np.ones(3), np.zeros(3), 8)
    offsets, index = np.zeros(51, dtype=np.int64), np.zeros(0, dtype=np.int32)
    r, act = np.full(50, 0.1), np.ones(50, dtype=np.uint8)
    with pytest.raises(ValueError, match="50 queries"):
        cross_neighbor_search(tree, r[:49], act, tree, r, offsets, index, 50, 100)
    with pytest.raises(ValueError, match="50 sources need 50 radii"):
        cross_neighbor_search(tree, r, act, tree, r[:10], offsets, index, 50, 100)
    with pytest.raises(ValueError, match="do not hold"):
        cross_neighbor_search(tree, r, act, tree, r, offsets, index, 50, 60)
    with pytest.raises(ValueError, match="source_candidates"):
        cross_neighbor_search(tree, r, act, tree, r, offsets, index, 50, 100, np.ones(3, dtype=np.uint8))
    with pytest.raises(ValueError, match="index holds"):
        cross_neighbor_search(tree, r, act, tree, r, np.arange(51, dtype=np.int64), index, 50, 100)


def test_cross_search_without_ghosts_keeps_the_own_lists(rng):
    from treesph.tree.hot import HashedOctTree
    from treesph.tree.neighbors import cross_neighbor_search, neighbor_search

    x = rng.random((300, 3))
    tree = HashedOctTree(x, np.ones(300), 3, np.zeros(3), np.ones(3), np.zeros(3), 8)
    r = np.full(300, 0.15)
    act = (rng.random(300) < 0.5).astype(np.uint8)
    offsets, index, _ = neighbor_search(tree, r, True, 32, False, act)
    empty = HashedOctTree(np.zeros((0, 3)), np.zeros(0), 3, np.zeros(3), np.ones(3), np.zeros(3), 8)
    out_offsets, out_index = cross_neighbor_search(tree, r, act, empty, np.zeros(0), offsets, index, 300, 310)
    assert np.array_equal(out_offsets[:301], offsets) and np.all(out_offsets[300:] == offsets[-1])
    assert np.array_equal(out_index, index) and len(index) > 300
