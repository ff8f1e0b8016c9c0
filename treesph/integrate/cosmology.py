"""Comoving integration: the background from astropy.cosmology, the drift and kick factors,
linear growth, and GADGET's code units.

Units of cosmological runs are h-scaled as GADGET's: by default comoving
Mpc/h, km/s and 1e10 Msun/h (so H0 = 100 and G = 43.0092), or any length,
velocity and mass unit astropy parses (`CodeUnits`; scene keys
cosmology.length_unit, velocity_unit, mass_unit); the snapshots record them
(Parameters/UnitLength_in_cm etc., in cm, g and cm/s without the 1/h).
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

PROTON_MASS_G = float(const.m_p.to(u.g).value)
BOLTZMANN_ERG_K = float(const.k_B.to(u.erg / u.K).value)


class CodeUnits:
    """h-scaled code units of a comoving run: lengths in `length`/h, masses in `mass`/h,
    velocities in `velocity` (astropy unit strings, e.g. "Mpc", "kpc", "1e10 Msun", "km/s").

    G and H0 (= 100 h km/s/Mpc, i.e. 100 km/s per Mpc/h) in these units: the
    factors of h cancel in G and give H0 without h."""

    def __init__(self, length="Mpc", mass="1e10 Msun", velocity="km/s"):
        self.names = {"length": length, "mass": mass, "velocity": velocity}
        self.length = u.Quantity(1.0, u.Unit(length))
        self.mass = u.Quantity(1.0, u.Unit(mass))
        self.velocity = u.Quantity(1.0, u.Unit(velocity))
        self.length_cm = float(self.length.to(u.cm).value)
        self.mass_g = float(self.mass.to(u.g).value)
        self.velocity_cm_s = float(self.velocity.to(u.cm / u.s).value)
        self.G = float((const.G * self.mass / (self.length * self.velocity ** 2)).decompose().value)
        self.H0 = float((100.0 * u.km / u.s / u.Mpc * self.length / self.velocity).decompose().value)

    @classmethod
    def from_scene(cls, cosmology_section):
        c = cosmology_section
        return cls(c.get("length_unit", "Mpc"), c.get("mass_unit", "1e10 Msun"), c.get("velocity_unit", "km/s"))

    def temperature(self, u_code, gamma, mu=1.0):
        """Kelvin from the specific internal energy in code units: T = (gamma - 1) mu m_p u / k_B."""
        return (gamma - 1.0) * mu * PROTON_MASS_G * (np.asarray(u_code) * self.velocity_cm_s ** 2) / BOLTZMANN_ERG_K

    def internal_energy(self, temperature_k, gamma, mu=1.0):
        return (np.asarray(temperature_k) * BOLTZMANN_ERG_K / ((gamma - 1.0) * mu * PROTON_MASS_G)
                / self.velocity_cm_s ** 2)

    def mean_matter_density(self, background):
        """Comoving mean matter density, 3 Om H0^2 / (8 pi G), in code units."""
        return background.Om0 * 3.0 * self.H0 ** 2 / (8.0 * math.pi * self.G)


#: GADGET's units (the default)
GADGET_UNITS = CodeUnits()
G_CODE = GADGET_UNITS.G
H0_CODE = GADGET_UNITS.H0


def make_background(section):
    """An astropy FLRW model from the scene's [cosmology] section."""
    # imported here: astropy.cosmology (and the scipy it loads) takes ~2.5 s, paid only by comoving runs
    from astropy import cosmology as acosmo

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

    def __init__(self, background, a_start, a_end, alpha=1.0, samples=20001, units=GADGET_UNITS):
        self.background = background
        self.units = units
        self.alpha = float(alpha)
        self.a_start, self.a_end = float(a_start), float(a_end)
        # a little beyond both ends so interpolation never extrapolates
        ln_a = np.linspace(math.log(a_start) - 0.01, math.log(a_end) + 0.01, samples)
        a = np.exp(ln_a)
        H = units.H0 * background.efunc(1.0 / a - 1.0)        # code units (km/s per Mpc/h by default)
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


def make_timeline(scene):
    """Newtonian time, or the comoving timeline in tau = a^alpha of a cosmological scene."""
    cosmo = scene.get("cosmology", {})
    if not cosmo.get("enabled"):
        return Timeline()
    return CosmologicalTimeline(make_background(cosmo), 1.0 / (1.0 + cosmo["z_start"]),
                                1.0 / (1.0 + cosmo["z_end"]), cosmo["alpha"], units=CodeUnits.from_scene(cosmo))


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


def temperature(u_code, gamma, mu=1.0, units=GADGET_UNITS):
    """Kelvin from specific internal energy in code units ((km/s)^2 by default)."""
    return units.temperature(u_code, gamma, mu)


def internal_energy(temperature_k, gamma, mu=1.0, units=GADGET_UNITS):
    """Code units ((km/s)^2 by default) from kelvin."""
    return units.internal_energy(temperature_k, gamma, mu)


def mean_matter_density(background, units=GADGET_UNITS):
    """Comoving mean matter density ((1e10 Msun/h) / (Mpc/h)^3 by default)."""
    return units.mean_matter_density(background)
