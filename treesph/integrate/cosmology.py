"""Comoving integration: the background from astropy.cosmology, the drift and kick factors,
linear growth, and GADGET's code units.

Units of cosmological runs are GADGET's: comoving Mpc/h, km/s, 1e10 Msun/h
(so H0 = 100 and yt and pynbody read the snapshots as they read GADGET's).
Positions are comoving, velocities canonical momenta per unit mass
p = a^2 dx/dt (Springel 2005), so

    dx/dt = p / a^2,      dp/dt = -grad(phi) / a + f_hydro,

phi the comoving potential of the density contrast (grad^2 phi = 4 pi G
(rho - rho_bar) in comoving units) and f_hydro the SPH force computed with
comoving positions and densities.  A KDK step in the time variable
tau = a^alpha (Owen et al.'s p = a^alpha; alpha = 1 by default) drifts by
int dt / a^2 and kicks gravity by int dt / a and hydrodynamics by int dt,
each tabulated once per run on a fine grid in ln a.
"""
import math

import astropy.units as u
import numpy as np
from astropy import constants as const
from astropy import cosmology as acosmo

#: G in (Mpc/h) (km/s)^2 / (1e10 Msun/h): h cancels
G_CODE = float(const.G.to(u.Mpc * u.km ** 2 / u.s ** 2 / u.Msun).value * 1e10)
H0_CODE = 100.0            # km/s per Mpc/h
UNIT_LENGTH_CM = float((1 * u.Mpc).to(u.cm).value)
UNIT_MASS_G = float((1e10 * u.Msun).to(u.g).value)
UNIT_VELOCITY_CM_S = 1e5
PROTON_MASS_G = float(const.m_p.to(u.g).value)
BOLTZMANN_ERG_K = float(const.k_B.to(u.erg / u.K).value)


def make_background(section):
    """An astropy FLRW model from the scene's [cosmology] section."""
    model = section["model"]
    h = section["hubble"]
    om, ol = section["omega_matter"], section["omega_lambda"]
    if model == "eds":
        return acosmo.FlatLambdaCDM(H0=100 * h, Om0=1.0, Tcmb0=0)
    if model == "flat_lcdm":
        return acosmo.FlatLambdaCDM(H0=100 * h, Om0=om, Tcmb0=0)
    if model == "lcdm":
        return acosmo.LambdaCDM(H0=100 * h, Om0=om, Ode0=ol, Tcmb0=0)
    # a named realisation from astropy (Planck18, WMAP9, ...), radiation switched off as GADGET does
    return getattr(acosmo, model).clone(Tcmb0=0 * u.K)


class Timeline:
    """Newtonian runs: the time variable is t and every factor is the interval."""

    cosmological = False

    def a(self, tau):
        return np.ones_like(np.asarray(tau, dtype=np.float64)) if np.ndim(tau) else 1.0

    def hubble(self, tau):
        return 0.0

    def drift(self, tau1, tau2):
        return np.asarray(tau2) - np.asarray(tau1)

    kick_hydro = drift
    kick_gravity = drift

    def dtau_dt(self, tau):
        return 1.0


class CosmologicalTimeline(Timeline):
    """tau = a^alpha - a_start^alpha (so runs start at tau = 0); factors tabulated in ln a."""

    cosmological = True

    def __init__(self, background, a_start, a_end, alpha=1.0, samples=20001):
        self.background = background
        self.alpha = float(alpha)
        self.a_start, self.a_end = float(a_start), float(a_end)
        # a little beyond both ends so interpolation never extrapolates
        ln_a = np.linspace(math.log(a_start) - 0.01, math.log(a_end) + 0.01, samples)
        a = np.exp(ln_a)
        H = H0_CODE * background.efunc(1.0 / a - 1.0)        # km/s per Mpc/h
        self._ln_a = ln_a
        self._H = H
        # dt = d ln a / H; cumulative integrals (trapezoid on a fine grid: relative errors ~1e-9)
        def cumulative(f):
            y = f / H
            return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(ln_a))])
        self._t = cumulative(np.ones_like(a))
        self._drift = cumulative(a ** -2.0)
        self._kick_g = cumulative(a ** -1.0)
        self.tau_end = self.tau_of_a(a_end)

    def a(self, tau):
        tau = np.asarray(tau, dtype=np.float64)
        return (tau + self.a_start ** self.alpha) ** (1.0 / self.alpha)

    def tau_of_a(self, a):
        return float(a) ** self.alpha - self.a_start ** self.alpha

    def hubble(self, tau):
        return float(np.interp(math.log(float(self.a(tau))), self._ln_a, self._H))

    def _cum(self, table, tau):
        return np.interp(np.log(self.a(tau)), self._ln_a, table)

    def drift(self, tau1, tau2):
        """int dt / a^2 over [tau1, tau2]."""
        return self._cum(self._drift, tau2) - self._cum(self._drift, tau1)

    def kick_gravity(self, tau1, tau2):
        """int dt / a."""
        return self._cum(self._kick_g, tau2) - self._cum(self._kick_g, tau1)

    def kick_hydro(self, tau1, tau2):
        """int dt."""
        return self._cum(self._t, tau2) - self._cum(self._t, tau1)

    def dtau_dt(self, tau):
        a = float(self.a(tau))
        return self.alpha * a ** self.alpha * self.hubble(tau)


def growth_factor(background, a):
    """Linear growth D(a) of matter + Lambda (+ curvature) models, normalised to D = a early on:
    D = (5 Om / 2) E(a) int_0^a da' / (a' E(a'))^3 (Heath 1977).  Returns D and f = dlnD/dlna."""
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    om = background.Om0
    out_d, out_f = [], []
    for ai in a:
        x = np.linspace(1e-8, ai, 20001)
        e = background.efunc(1.0 / x - 1.0)
        integral = np.trapezoid(1.0 / (x * e) ** 3, x)
        ei = background.efunc(1.0 / ai - 1.0)
        d = 2.5 * om * ei * integral
        # f = dlnD/dlna = dlnE/dlna + 1 / (a^2 E^3 integral)
        eps = 1e-5
        dlne = (math.log(background.efunc(1.0 / (ai * (1 + eps)) - 1.0)) -
                math.log(background.efunc(1.0 / (ai * (1 - eps)) - 1.0))) / (2 * eps)
        out_d.append(d)
        out_f.append(dlne + 1.0 / (ai ** 2 * ei ** 3 * integral))
    return np.array(out_d), np.array(out_f)


def temperature(u_code, gamma, mu=1.0):
    """Kelvin from specific internal energy in (km/s)^2: T = (gamma - 1) mu m_p u / k_B."""
    return (gamma - 1.0) * mu * PROTON_MASS_G * (np.asarray(u_code) * 1e10) / BOLTZMANN_ERG_K


def internal_energy(temperature_k, gamma, mu=1.0):
    """(km/s)^2 from kelvin."""
    return np.asarray(temperature_k) * BOLTZMANN_ERG_K / ((gamma - 1.0) * mu * PROTON_MASS_G) / 1e10


def mean_matter_density(background):
    """Comoving mean matter density in (1e10 Msun/h) / (Mpc/h)^3."""
    return background.Om0 * 3.0 * H0_CODE ** 2 / (8.0 * math.pi * G_CODE)
