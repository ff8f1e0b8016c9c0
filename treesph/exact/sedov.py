"""The Sedov-Taylor point-explosion similarity solution (Sedov 1959; Taylor 1950) for a
uniform medium in planar (j = 1), cylindrical (j = 2) or spherical (j = 3) geometry.

With R(t) = xi0 (E t^2 / rho0)^(1/(j+2)), U = dR/dt = delta R / t, delta = 2/(j+2),
and lambda = r / R, the flow is u = U f(lambda), rho = rho0 g(lambda),
p = rho0 U^2 h(lambda).  The Euler equations become three linear equations
for f', g', h' (continuity, momentum, entropy), integrated here by RK4 in
ln(lambda) from the strong-shock Rankine-Hugoniot state at lambda = 1,
f = 2/(gamma+1), g = (gamma+1)/(gamma-1), h = 2/(gamma+1).  The energy
integral E = sigma_j rho0 U^2 R^j int (g f^2/2 + h/(gamma-1)) lambda^(j-1)
dlambda fixes xi0 (sigma = 2, 2 pi, 4 pi; j = 1 counts both sides).
"""
import math

import numpy as np


class SedovSolution:
    def __init__(self, gamma, dimension, steps=20000, lambda_min=1e-6):
        self.gamma = g = float(gamma)
        self.j = j = int(dimension)
        self.delta = delta = 2.0 / (j + 2.0)
        c = (delta - 1.0) / delta

        def rhs(lam, y):
            f, gg, h = y
            a = f - lam
            df = (-2.0 * c + (gg / h) * a * c * f - g * (j - 1) * f / lam) / (g - a * a * gg / h)
            dg = -gg * (df + (j - 1) * f / lam) / a
            dh = -gg * (c * f + a * df)
            return np.array([df, dg, dh])

        # integrate in s = ln(lambda): dy/ds = lambda dy/dlambda
        s_grid = np.linspace(0.0, math.log(lambda_min), steps + 1)
        ds = s_grid[1] - s_grid[0]
        y = np.array([2.0 / (g + 1.0), (g + 1.0) / (g - 1.0), 2.0 / (g + 1.0)])
        ys = np.empty((steps + 1, 3))
        ys[0] = y
        integral = 0.0

        def integrand(lam, y):
            return (0.5 * y[1] * y[0] ** 2 + y[2] / (g - 1.0)) * lam ** j

        for k in range(steps):
            s = s_grid[k]
            lam = math.exp(s)
            k1 = lam * rhs(lam, y)
            l2 = math.exp(s + 0.5 * ds)
            k2 = l2 * rhs(l2, y + 0.5 * ds * k1)
            k3 = l2 * rhs(l2, y + 0.5 * ds * k2)
            l4 = math.exp(s + ds)
            k4 = l4 * rhs(l4, y + ds * k3)
            y_new = y + ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            # trapezoid in s for the energy integral (ds < 0: integrating inward)
            integral -= 0.5 * ds * (integrand(lam, y) + integrand(l4, y_new))
            y = y_new
            ys[k + 1] = y
        sigma = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}[j]
        self.energy_integral = integral
        self.xi0 = (sigma * delta ** 2 * integral) ** (-1.0 / (j + 2.0))
        self._lam = np.exp(s_grid)[::-1]
        self._f, self._g, self._h = (ys[::-1, k] for k in range(3))

    def shock_radius(self, energy, density, t):
        return self.xi0 * (energy * t ** 2 / density) ** (1.0 / (self.j + 2.0))

    def profile(self, r, energy, density, t):
        """(rho, u, p, e) at radii r (arrays); ambient (cold, at rest) beyond the shock."""
        r = np.asarray(r, dtype=np.float64)
        R = self.shock_radius(energy, density, t)
        U = self.delta * R / t
        lam = r / R
        inside = lam < 1.0
        lam_c = np.clip(lam, self._lam[0], 1.0)
        f = np.interp(lam_c, self._lam, self._f)
        g = np.interp(lam_c, self._lam, self._g)
        h = np.interp(lam_c, self._lam, self._h)
        rho = np.where(inside, density * g, density)
        u = np.where(inside, U * f, 0.0)
        p = np.where(inside, density * U ** 2 * h, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.where(rho > 0, p / ((self.gamma - 1.0) * rho), 0.0)
        return rho, u, p, e
