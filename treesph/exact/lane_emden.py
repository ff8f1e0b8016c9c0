"""Polytropes: the Lane-Emden equation and the star it describes.

    (1/xi^2) d/dxi (xi^2 dtheta/dxi) = -theta^n,   theta(0) = 1, theta'(0) = 0

integrated by classical fourth-order Runge-Kutta from the series
theta = 1 - xi^2/6 + n xi^4/120 - ... (Chandrasekhar 1939, ch. IV) to the first
zero xi_1, located by cubic Hermite interpolation of the last step.  A star
of mass M and radius R then has r = alpha xi with alpha = R / xi_1,
rho = rho_c theta^n, rho_c = M / (4 pi alpha^3 omega_n), omega_n = -xi_1^2
theta'(xi_1), P = K rho^(1 + 1/n) with K = 4 pi G alpha^2 rho_c^(1 - 1/n) / (n + 1).
(Tabulated: xi_1 = 3.65375 for n = 1.5, 6.89685 for n = 3.)
"""
import functools

import numpy as np


def _rhs(xi, theta, dtheta, n):
    # beyond the surface (the last step only): theta^n continued by its limit at the surface
    power = theta ** n if theta > 0 else (1.0 if n == 0 else 0.0)
    return dtheta, -power - 2.0 * dtheta / xi


@functools.lru_cache(maxsize=8)
def _solve(n, step):
    # plain floats, not two-element arrays: ~18 000 steps of four evaluations each (the same
    # arithmetic in the same order as the array form, 10x faster)
    xi = step
    theta, dtheta = 1.0 - xi ** 2 / 6.0 + n * xi ** 4 / 120.0, -xi / 3.0 + n * xi ** 3 / 30.0
    xs, ys = [0.0, xi], [(1.0, 0.0), (theta, dtheta)]
    half = 0.5 * step
    while theta > 0.0:
        a1, b1 = _rhs(xi, theta, dtheta, n)
        a2, b2 = _rhs(xi + half, theta + half * a1, dtheta + half * b1, n)
        a3, b3 = _rhs(xi + half, theta + half * a2, dtheta + half * b2, n)
        a4, b4 = _rhs(xi + step, theta + step * a3, dtheta + step * b3, n)
        theta = theta + step / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        dtheta = dtheta + step / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        xi += step
        xs.append(xi)
        ys.append((theta, dtheta))
        if xi > 50.0:
            raise ValueError(f"the Lane-Emden solution for n = {n} found no surface below xi = 50")
    # the zero of theta between the last two points: cubic Hermite in (theta, theta')
    x0, x1 = xs[-2], xs[-1]
    (t0, d0), (t1, d1) = ys[-2], ys[-1]
    h = x1 - x0
    lo, hi = 0.0, 1.0
    for _ in range(60):
        s = 0.5 * (lo + hi)
        value = ((2 * s ** 3 - 3 * s ** 2 + 1) * t0 + (s ** 3 - 2 * s ** 2 + s) * h * d0
                 + (-2 * s ** 3 + 3 * s ** 2) * t1 + (s ** 3 - s ** 2) * h * d1)
        lo, hi = (s, hi) if value > 0 else (lo, s)
    s = 0.5 * (lo + hi)
    xi1 = x0 + s * h
    d_surface = d0 + s * (d1 - d0)
    xs[-1], ys[-1] = xi1, (0.0, d_surface)
    ys = np.array(ys)
    return np.array(xs), ys[:, 0], ys[:, 1]


def solve(n, step=2e-4):
    """(xi, theta, dtheta/dxi) on a grid from ~0 to the surface xi_1 (last point), n in [0, 5);
    solved once per (n, step) in a process (a run builds its polytrope more than once)."""
    if not (0.0 <= n < 5.0):
        raise ValueError(f"polytropic index n = {n!r}: a finite polytrope needs 0 <= n < 5")
    return tuple(column.copy() for column in _solve(float(n), float(step)))


class Polytrope:
    """A polytropic star of index n, mass M, radius R, in units with gravitational constant G."""

    def __init__(self, n, mass, radius, G=1.0):
        self.n, self.mass, self.radius, self.G = float(n), float(mass), float(radius), float(G)
        self.xi, self.theta, self.dtheta = solve(self.n)
        self.xi1 = self.xi[-1]
        self.alpha = self.radius / self.xi1
        self.omega = -self.xi1 ** 2 * self.dtheta[-1]
        self.rho_c = self.mass / (4.0 * np.pi * self.alpha ** 3 * self.omega)
        self.K = 4.0 * np.pi * self.G * self.alpha ** 2 * self.rho_c ** (1.0 - 1.0 / self.n) / (self.n + 1.0)
        self.gamma = 1.0 + 1.0 / self.n
        # enclosed mass fraction m(xi) = -xi^2 theta'(xi) / omega, monotone from 0 to 1
        self.mass_fraction = -self.xi ** 2 * self.dtheta / self.omega
        self.mass_fraction[0] = 0.0

    def density(self, r):
        xi = np.asarray(r, dtype=np.float64) / self.alpha
        theta = np.interp(xi, self.xi, self.theta, right=0.0)
        return self.rho_c * np.clip(theta, 0.0, None) ** self.n

    def pressure(self, r):
        return self.K * self.density(r) ** self.gamma

    def internal_energy(self, rho, gamma):
        """u = P / ((gamma - 1) rho) = K rho^(1/n) / (gamma - 1) at density rho, for gas of its own
        gamma (which need not be 1 + 1/n)."""
        return self.K * np.asarray(rho, dtype=np.float64) ** (1.0 / self.n) / (gamma - 1.0)

    def enclosed_mass(self, r):
        return self.mass * np.interp(np.asarray(r, dtype=np.float64) / self.alpha, self.xi, self.mass_fraction,
                                     right=1.0)

    def kernel_averaged_density(self, kernel, h, points=4000):
        """The density averaged by an SPH kernel of smoothing length h centred on the star's
        centre, int W(r, h) rho(r) d^3r / int W d^3r: what a particle at the centre of a perfect
        SPH star of this profile measures, the polytrope's central density at resolution h (its
        deficit against rho_c grows as h^2 while the support is inside the star)."""
        from treesph.hydro.sph import evaluate_kernel, support_factor

        radius = np.linspace(0.0, support_factor(kernel) * h, points + 1)[1:]
        weight = 4.0 * np.pi * radius ** 2 * evaluate_kernel(kernel, 3, radius / h, h)[0]
        return float(np.trapezoid(weight * self.density(radius), radius) / np.trapezoid(weight, radius))

    def radius_of_mass(self, fraction):
        """The radius enclosing `fraction` of the mass (the stretch map's inverse)."""
        return self.alpha * np.interp(fraction, self.mass_fraction, self.xi)

    @property
    def dynamical_time(self):
        """sqrt(R^3 / (G M))."""
        return np.sqrt(self.radius ** 3 / (self.G * self.mass))

    @property
    def binding_energy(self):
        """Gravitational energy -3/(5 - n) G M^2 / R (Chandrasekhar 1939)."""
        return -3.0 / (5.0 - self.n) * self.G * self.mass ** 2 / self.radius
