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
