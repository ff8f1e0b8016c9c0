import numpy as np
import pytest

from treesph.tree.keys import coords_to_keys, keys_to_coords, max_level, parent_keys, positions_to_keys


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_round_trip_full_depth(dim, rng):
    bits = max_level(dim)
    coords = rng.integers(0, 2 ** bits, size=(5000, dim), dtype=np.uint64)
    coords[0] = 0
    coords[1] = 2 ** bits - 1
    keys = coords_to_keys(coords, dim)
    levels, back = keys_to_coords(keys, dim)
    assert np.all(levels == bits)
    assert np.array_equal(back, coords)
    # the place-holder bit: 1 + d * bits significant bits
    assert np.all(keys >> np.uint64(dim * bits) == 1)


def test_bits_per_axis():
    assert [max_level(d) for d in (1, 2, 3)] == [63, 31, 21]
    with pytest.raises(ValueError, match="dim"):
        max_level(4)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_parent_key_arithmetic(dim, rng):
    bits = max_level(dim)
    coords = rng.integers(0, 2 ** bits, size=(1000, dim), dtype=np.uint64)
    keys = coords_to_keys(coords, dim)
    for up in (1, 5, bits):
        parents = parent_keys(keys, dim, up)
        levels, pc = keys_to_coords(parents, dim)
        assert np.all(levels == bits - up)
        assert np.array_equal(pc, coords >> np.uint64(up))
    assert np.all(parent_keys(keys, dim, bits) == 1)  # the root


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_morton_order_is_z_order(dim):
    # Keys of the 2**d children of the root cell at level 1 follow the digit order,
    # axis 0 most significant.
    side = 2
    grid = np.stack(np.meshgrid(*[np.arange(side)] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    bits = max_level(dim)
    keys = coords_to_keys((grid << (bits - 1)).astype(np.uint64), dim)
    octant = (keys >> np.uint64(dim * (bits - 1))) & np.uint64(2 ** dim - 1)
    expected = sum(grid[:, a] << (dim - 1 - a) for a in range(dim))
    assert np.array_equal(octant.astype(int), expected)


def test_positions_clamped_into_root(rng):
    pos = np.array([[-1.0, 0.5, 0.5], [2.0, 0.5, 0.5], [1.0, 1.0, 1.0]])
    keys = positions_to_keys(pos, np.zeros(3), np.ones(3), 3)
    _, coords = keys_to_coords(keys, 3)
    top = 2 ** 21 - 1
    assert coords[0, 0] == 0 and coords[1, 0] == top and np.all(coords[2] == top)
