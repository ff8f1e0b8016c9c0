import numpy as np
import pytest

from treesph import Tree, direct_gravity


@pytest.mark.parametrize("pos,match", [
    (np.zeros((0, 3)), "no particles"),
    (np.zeros(5), "shape"),
    (np.zeros((5, 4)), "dimension must be 1, 2 or 3"),
    (np.zeros((2, 3, 1)), "shape"),
    ([[0.0, np.nan, 0.0]], "not finite"),
    ([[0.0, 0.0, np.inf]], "not finite"),
    ("abc", "numeric"),
])
def test_bad_positions(pos, match):
    with pytest.raises(ValueError, match=match):
        Tree(pos, 1.0)
    with pytest.raises(ValueError, match=match):
        direct_gravity(pos, 1.0)


def test_bad_masses_and_parameters():
    pos = np.random.default_rng(0).uniform(0, 1, (10, 3))
    with pytest.raises(ValueError, match=r"mass\[3\] = -1.0 must be >= 0"):
        Tree(pos, np.where(np.arange(10) == 3, -1.0, 1.0))
    with pytest.raises(ValueError, match=r"shape \(10,\)"):
        Tree(pos, np.ones(9))
    with pytest.raises(ValueError, match="leaf_size"):
        Tree(pos, 1.0, leaf_size=0)
    tree = Tree(pos, 1.0)
    with pytest.raises(ValueError, match="theta"):
        tree.gravity(theta=-0.1)
    with pytest.raises(ValueError, match="softening"):
        tree.gravity(softening=-1.0)
    with pytest.raises(ValueError, match="criterion"):
        tree.gravity(criterion="xyz")
    with pytest.raises(ValueError, match="tolerance"):
        tree.gravity(criterion="sw")
    with pytest.raises(ValueError, match=r"radius\[0\] = 0.0 must be > 0"):
        tree.neighbors(0.0)
    with pytest.raises(ValueError, match="mode"):
        tree.neighbors(0.1, mode="scatter")
    with pytest.raises(ValueError, match="targets"):
        direct_gravity(pos, 1.0, targets=[20])


def test_periodic_box_checks():
    pos = np.array([[0.5, 0.5], [1.5, 0.2]])
    with pytest.raises(ValueError, match=r"pos\[1, 0\] = 1.5 lies outside the periodic box"):
        Tree(pos, 1.0, box=1.0)
    with pytest.raises(ValueError, match="box"):
        Tree(pos, 1.0, box=[1.0, -2.0])
    with pytest.raises(ValueError, match="2 lengths"):
        Tree(pos, 1.0, box=[2.0, 2.0, 2.0])
    tree = Tree(pos, 1.0, box=2.0)
    with pytest.raises(ValueError, match="half the smallest period"):
        tree.neighbors(1.5)
    with pytest.raises(ValueError, match="softening must be one number"):
        tree.gravity(softening=[0.1, 0.2])
    with pytest.raises(ValueError, match="mixes them"):
        Tree(pos, 1.0, box=[2.0, None]).gravity()
