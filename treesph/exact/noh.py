"""Noh's (1987) implosion: analytic solution for a cold ideal gas streaming in at speed v0.

Shock radius R = (gamma - 1) v0 t / 2.  Inside: rho = rho0 ((gamma+1)/(gamma-1))^d,
u = 0, e = v0^2 / 2, p = (gamma - 1) rho e.  Outside: rho = rho0 (1 + v0 t / r)^(d-1),
u = -v0, p = 0 (Noh 1987, J. Comput. Phys. 72, 78).
"""
import numpy as np


def profile(r, t, gamma, dimension, density=1.0, inflow_speed=1.0):
    r = np.asarray(r, dtype=np.float64)
    R = 0.5 * (gamma - 1.0) * inflow_speed * t
    inside = r < R
    rho_in = density * ((gamma + 1.0) / (gamma - 1.0)) ** dimension
    with np.errstate(divide="ignore"):
        rho_out = density * (1.0 + inflow_speed * t / r) ** (dimension - 1)
    rho = np.where(inside, rho_in, rho_out)
    u = np.where(inside, 0.0, -inflow_speed)
    e = np.where(inside, 0.5 * inflow_speed ** 2, 0.0)
    p = (gamma - 1.0) * rho * e
    return rho, u, p, e


def shock_radius(t, gamma, inflow_speed=1.0):
    return 0.5 * (gamma - 1.0) * inflow_speed * t
