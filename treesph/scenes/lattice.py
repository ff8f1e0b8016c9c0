"""Lattices for initial conditions."""
import numpy as np

from treesph.particles import ParticleSet


def cubic(counts, spacings, origin):
    """Cell-centred rectangular lattice: counts[a] points along axis a, spacing spacings[a]."""
    axes = [origin[a] + (np.arange(counts[a]) + 0.5) * spacings[a] for a in range(len(counts))]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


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
