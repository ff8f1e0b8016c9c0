"""Gravity: the multipole tree walk (walk.pyx), direct summation (direct.pyx), spline softening."""
import numpy as np

from treesph import validate
from treesph.tree.api import SPLINE_SUPPORT_PER_EPS


def direct_gravity(pos, mass, softening=0.0, *, G=1.0, targets=None):
    """Accelerations and potentials by direct O(N^2) summation, the reference for the tree.

    Same spline softening law as `Tree.gravity` (Plummer-equivalent eps, support
    2.8 eps, a pair uses the larger eps).  `targets` (indices) restricts the
    sums to a subset of particles, e.g. 1000 random ones to check a large N.
    Returns acc (len(targets) or N, d) and pot.
    """
    from treesph.gravity.direct import direct_sum

    pos = validate.positions(pos)
    n, dim = pos.shape
    mass = validate.per_particle(mass, n, "mass", minimum=0.0)
    eps = validate.per_particle(softening, n, "softening", minimum=0.0)
    G = validate.number(G, "G")
    if targets is None:
        targets = np.arange(n, dtype=np.int64)
    else:
        targets = np.asarray(targets)
        if targets.ndim != 1 or not np.issubdtype(targets.dtype, np.integer):
            raise ValueError(f"targets must be a 1D array of integer indices, got {targets.dtype} shape {targets.shape}")
        if targets.size and (targets.min() < 0 or targets.max() >= n):
            raise ValueError(f"targets must lie in [0, {n}), got range [{targets.min()}, {targets.max()}]")
        targets = np.ascontiguousarray(targets, dtype=np.int64)
    pos3 = np.zeros((n, 3))
    pos3[:, :dim] = pos
    acc, pot = direct_sum(pos3, mass, SPLINE_SUPPORT_PER_EPS * eps, targets, G)
    return np.ascontiguousarray(acc[:, :dim]), pot


__all__ = ["direct_gravity"]
