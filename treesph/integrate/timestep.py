"""The longest step each active particle may take: every component's criterion, combined.

As SWIFT's `timestep.h` combines each module's `*_compute_timestep`, the
step of a particle is the smallest of

* each component's own criterion (`component.timestep(state, active)`): the
  hydro driver's Courant and flow-time limits (`treesph/hydro/scheme.py`),
  the external potential's orbit about the hole (`treesph/gravity/external.py`);
* the kinematic criterion dt = f sqrt(L / |a|) on the total acceleration, L the
  smoothing length of gas (physical, a h), else the softening support, else a
  twentieth of the mean spacing of a periodic box (mesh gravity has no softening);
* for unsoftened gravity in open space, which has no length, dt = f sqrt(|phi|) / |a|
  on the potentials of the components that have one (eta T / 2 pi on a Kepler orbit);

then converted to the time variable (dtau/dt), limited to a step in ln a of
cosmology.max_dln_a in comoving runs, and capped at dt_max.  A zero or NaN
step (a particle on the hole: phi = a = 0) is returned as 0: a collapse.
"""
import numpy as np

from treesph.particles import GAS
from treesph.tree.api import SPLINE_SUPPORT_PER_EPS


#: particles per block of a large active set (as the kicks')
BLOCK = 65536


class TimestepCriteria:
    def __init__(self, scene, components, stepper, periods, dim, hydro):
        self.factor = scene["integrator"]["acceleration_factor"]
        self.components = [c for c in components if hasattr(c, "timestep")]
        # the potentials of the fields the kicks carry (a Kepler split's hole is in the drift instead)
        self.potentials = [c for c in components if hasattr(c, "potential") and getattr(c, "kicks", True)]
        self.stepper = stepper
        self.timeline = stepper.timeline
        self.hydro = hydro
        self.dim = dim
        finite = periods[np.isfinite(periods)]
        self.box_side = float(np.min(finite, initial=np.inf))
        self.softening_support = SPLINE_SUPPORT_PER_EPS * scene["gravity"]["softening"]
        self.max_dln_a = scene["cosmology"]["max_dln_a"]

    def __call__(self, state, active):
        """(n_active,) longest steps in the time variable.  A large active set (global steps, a
        synchronisation) is taken in blocks of BLOCK particles, so the criteria's temporaries stay
        a few MB instead of ~70 bytes per particle of the set."""
        p = state.particles
        tau = float(self.stepper.tau(self.stepper.time_ticks))
        a = float(self.timeline.a(tau))
        spacing = self.box_side
        if np.isfinite(spacing):
            spacing /= state.comm.allreduce(p.n) ** (1.0 / self.dim)      # (collective: once, not per block)
        rows = np.flatnonzero(active)
        if rows.size <= BLOCK:
            return self._steps(state, active, tau, a, spacing)
        out = np.empty(rows.size)
        mask = np.zeros(p.n, dtype=bool)
        for start in range(0, rows.size, BLOCK):
            block = rows[start:start + BLOCK]
            mask[block] = True
            out[start:start + BLOCK] = self._steps(state, mask, tau, a, spacing)
            mask[block] = False
        return out

    def _steps(self, state, active, tau, a, spacing):
        p = state.particles
        n_active = int(active.sum())
        dt = np.full(n_active, np.inf)
        for component in self.components:
            dt = np.minimum(dt, component.timestep(state, active))
        gas = p.ptype[active] == GAS
        # physical acceleration: dp/dt / a, plus gravity's -grad(phi) / a^2 in comoving runs
        amag = np.linalg.norm(p.acc[active], axis=1) / a
        if self.stepper.split_gravity:
            amag = amag + np.linalg.norm(p.acc_grav[active], axis=1) / (a * a)
        soft = self.softening_support
        fallback = soft if soft > 0 else (0.05 * spacing if np.isfinite(spacing) else 0.0)
        length = np.where(gas, p.h[active] if self.hydro else fallback, fallback) * a
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(length > 0, np.minimum(dt, self.factor * np.sqrt(length / amag)), dt)
            if fallback == 0.0 and self.potentials:
                phi = np.zeros(n_active)
                for component in self.potentials:
                    phi = phi + component.potential(p, active)
                by_potential = self.factor * np.sqrt(np.abs(phi)) / amag
                dt = np.where(gas & self.hydro, dt, np.minimum(dt, by_potential))
        # to the time variable (tau = a^alpha in comoving runs), capped at dt_max and the expansion limit
        dt = dt * self.timeline.dtau_dt(tau)
        if self.timeline.cosmological:
            dt = np.minimum(dt, self.max_dln_a * self.timeline.alpha * a ** self.timeline.alpha)
        dt = np.minimum(dt, self.stepper.dt_max)
        # a zero or NaN step (a particle on the hole, phi = a = 0) is a collapse, not a free pass
        return np.where(dt > 0.0, dt, 0.0)
