"""Lattices for initial conditions."""
import numpy as np

from treesph.particles import ParticleSet


def cubic(counts, spacings, origin):
    """Cell-centred rectangular lattice: counts[a] points along axis a, spacing spacings[a]."""
    axes = [origin[a] + (np.arange(counts[a]) + 0.5) * spacings[a] for a in range(len(counts))]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def share(n, rank, size):
    """The index range [start, stop) of rank `rank` of `size` over n particles (contiguous blocks,
    sizes differing by at most one)."""
    return n * rank // size, n * (rank + 1) // size


def cubic_rows(counts, spacings, origin, start, stop):
    """Rows [start, stop) of `cubic(counts, spacings, origin)` (the same points in the same order,
    C order over the axes), without building the others: a rank's share of a lattice."""
    index = np.arange(start, stop, dtype=np.int64)
    out = np.empty((stop - start, len(counts)))
    for a in range(len(counts) - 1, -1, -1):     # the last axis varies fastest
        out[:, a] = origin[a] + (index % counts[a] + 0.5) * spacings[a]
        index //= counts[a]
    return out


def gas(positions, mass, density, u, dim, eta, velocity=None):
    """A ParticleSet of gas particles at `positions` (N, dim) with scalar or per-particle fields."""
    n = len(positions)
    p = ParticleSet(n, dim)
    p.pos[:, :dim] = positions
    if velocity is not None:
        p.vel[:, :dim] = velocity
    p.mass[:] = mass
    p.rho[:] = density
    p.u[:] = u
    p.h[:] = eta * (p.mass / p.rho) ** (1.0 / dim)
    return p
