"""Direct Ewald sums: the exact periodic gravity of N point masses (3D) or rods (2D).

The reference for the periodic solvers (treesph.gravity.periodic).  The
periodic Green's function with the mean density subtracted is split at
1/(2 alpha) (Ewald 1921; Hernquist, Bouchet & Suto 1991, eqs. 2.8-2.11, for
3D) into a real-space image sum and a Fourier sum, both converged here to
round-off; the result does not depend on alpha (a check the tests make).
Per unit G, for a source of mass m at displacement r (images r_n = r + n L):

3D: psi = sum_n erfc(alpha r_n) / r_n
          + (4 pi / V) sum_{k != 0} exp(-k^2 / 4 alpha^2) cos(k.r) / k^2 - pi / (alpha^2 V)
2D: psi = sum_n E1(alpha^2 r_n^2)
          + (4 pi / A) sum_{k != 0} exp(-k^2 / 4 alpha^2) cos(k.r) / k^2 - pi / (alpha^2 A)

and phi_i = -G sum_j m_j psi(x_i - x_j), a_i = -grad phi_i, where a
particle's own term is its images only (psi - 1/r, resp. psi + 2 ln r, at
r -> 0).  A simple cubic lattice then has phi = +2.837297 G m / L (the
Madelung-like constant of the cubic lattice with a neutralising background).

O(N^2): meant for a few thousand particles.  The 2D sum uses
scipy.special.exp1 (scipy is a reference dependency, in the "test" extra).
"""
import itertools
import math

import numpy as np

#: -psi_self * L for one particle per cubic box (Ewald's constant of the simple cubic lattice)
CUBIC_LATTICE_CONSTANT = 2.837297479


def ewald_gravity(pos, mass, box, G=1.0, alpha=None, targets=None, chunk=256):
    """Accelerations (n_targets, d) and potentials (n_targets,) by Ewald summation.

    pos (N, d) with d = 2 (rods, mass per unit length) or 3; box: the period
    (one number, a cube); alpha defaults to 4 / L, with real-space images
    |n| <= 1 beyond the minimum image and |k| <= 2 pi 7 / L, so both sums
    converge to about 1e-14 relative."""
    from scipy.special import erfc, exp1

    pos = np.asarray(pos, dtype=np.float64)
    n, dim = pos.shape
    if dim not in (2, 3):
        raise ValueError(f"Ewald sums are for 2D and 3D, got dimension {dim}")
    mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), (n,))
    L = float(box)
    alpha = 4.0 / L if alpha is None else float(alpha)
    targets = np.arange(n) if targets is None else np.asarray(targets)
    volume = L ** dim
    acc = np.zeros((len(targets), dim))
    pot = np.zeros(len(targets))
    images = np.array(list(itertools.product((-1, 0, 1), repeat=dim)), dtype=np.float64) * L
    # real space, in chunks of targets
    for c0 in range(0, len(targets), chunk):
        t = targets[c0:c0 + chunk]
        d0 = pos[None, :, :] - pos[t, None, :]
        d0 -= L * np.round(d0 / L)
        is_self = t[:, None] == np.arange(n)[None, :]
        for shift in images:
            d = d0 + shift
            r2 = np.einsum("ijk,ijk->ij", d, d)
            origin = is_self & (r2 == 0.0)
            r2s = np.where(origin, 1.0, r2)
            if dim == 3:
                r = np.sqrt(r2s)
                f = (erfc(alpha * r) + 2.0 * alpha * r / math.sqrt(math.pi) * np.exp(-alpha * alpha * r2s)) / (r2s * r)
                psi = erfc(alpha * r) / r
                psi = np.where(origin, -2.0 * alpha / math.sqrt(math.pi), psi)
            else:
                f = 2.0 * np.exp(-alpha * alpha * r2s) / r2s
                psi = exp1(alpha * alpha * r2s)
                psi = np.where(origin, -np.euler_gamma - 2.0 * math.log(alpha), psi)
            f = np.where(origin, 0.0, f)
            acc[c0:c0 + chunk] += np.einsum("ij,ijk->ik", mass[None, :] * f, d)
            pot[c0:c0 + chunk] -= psi @ mass
    # Fourier space: structure factors S(k) = sum_j m_j exp(i k.x_j)
    nmax = 7
    modes = np.array([m for m in itertools.product(range(-nmax, nmax + 1), repeat=dim) if any(m)], dtype=np.float64)
    k = 2.0 * math.pi * modes / L
    k2 = np.einsum("ij,ij->i", k, k)
    weight = 4.0 * math.pi / volume * np.exp(-k2 / (4.0 * alpha * alpha)) / k2
    for c0 in range(0, len(k), 512):
        kc, wc = k[c0:c0 + 512], weight[c0:c0 + 512]
        phase_src = pos @ kc.T                              # (N, nk)
        s_cos = mass @ np.cos(phase_src)
        s_sin = mass @ np.sin(phase_src)
        phase_t = phase_src[targets]
        ct, st = np.cos(phase_t), np.sin(phase_t)
        # sum_j m_j cos(k.(x_i - x_j)) = cos_i S_cos + sin_i S_sin; sin(k.(x_j - x_i)) = cos_i S_sin - sin_i S_cos
        pot -= (ct * s_cos + st * s_sin) @ wc
        acc += ((ct * s_sin - st * s_cos) * wc) @ kc
    pot += math.pi / (alpha * alpha * volume) * mass.sum()
    return G * acc, G * pot
