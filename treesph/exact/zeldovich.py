"""The Zeldovich (1970) solution of a plane wave, exact in 1D until shell crossing.

A particle at Lagrangian position q moves to (comoving)

    x = q - (D(a) / D(a_c)) (k / k^2) sin(k . q),

D the linear growth factor, a_c the caustic (shell crossing where
k . q = 0 mod 2 pi).  Its canonical momentum is p = a^2 dx/dt
= -a^2 H f (D/D_c) (k / k^2) sin(k . q) (f = dlnD/dlna), its density
rho = rho_bar / (1 - (D/D_c) cos(k . q)), and an adiabatic gas that started at
T_i at a_i (mean density) has T = T_i (a_i / a)^2 (rho / rho_bar)^(2/3)
(Springel 2010, eqs. 127-130, with D = a in Einstein-de Sitter).  Several
waves (the triaxial case) add their displacements.
"""
import numpy as np

from treesph.integrate.cosmology import growth_factor


class PlaneWaves:
    def __init__(self, background, box, waves):
        """box: (d,) comoving lengths; waves: list of (integer mode vector n, z_caustic, phase)."""
        self.background = background
        self.box = np.asarray(box, dtype=np.float64)
        self.k = [2.0 * np.pi * np.asarray(n, dtype=np.float64) / self.box for n, _, _ in waves]
        self.a_caustic = [1.0 / (1.0 + zc) for _, zc, _ in waves]
        self.phase = [ph for _, _, ph in waves]
        self.d_caustic = [float(growth_factor(background, ac)[0][0]) for ac in self.a_caustic]

    def growth(self, a):
        d, f = growth_factor(self.background, a)
        return float(d[0]), float(f[0])

    def displacement(self, q, a):
        """x - q (N, d) and the amplitudes D/D_c of each wave."""
        d, _ = self.growth(a)
        psi = np.zeros_like(q)
        for k, dc, ph in zip(self.k, self.d_caustic, self.phase):
            psi -= (d / dc) * np.outer(np.sin(q @ k + ph), k / (k @ k))
        return psi

    def positions(self, q, a):
        return q + self.displacement(q, a)

    def momenta(self, q, a, hubble):
        """Canonical momenta p = a^2 dx/dt (hubble: H(a) in code units)."""
        _, f = self.growth(a)
        return a * a * hubble * f * self.displacement(q, a)

    def peculiar_velocity(self, q, a, hubble):
        """v = a dx/dt."""
        return self.momenta(q, a, hubble) / a

    def overdensity(self, q, a):
        """rho / rho_bar at the particles: 1 / det(dx/dq)."""
        d, _ = self.growth(a)
        dim = q.shape[1]
        jac = np.tile(np.eye(dim), (len(q), 1, 1))
        for k, dc, ph in zip(self.k, self.d_caustic, self.phase):
            c = np.cos(q @ k + ph)
            jac -= (d / dc) * c[:, None, None] * np.outer(k, k)[None] / (k @ k)
        return 1.0 / np.linalg.det(jac)

    def temperature(self, q, a, a_start, t_start):
        return t_start * (a_start / a) ** 2 * self.overdensity(q, a) ** (2.0 / 3.0)
