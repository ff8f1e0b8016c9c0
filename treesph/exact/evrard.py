"""The Evrard (1988) collapse by a 1D spherical Lagrangian hydro code: the reference its 3D runs
are compared with.

The problem is spherically symmetric, so a converged 1D solution is the reference the field uses:
Steinmetz & Mueller (1993) ran it with 1D PPM, and SPH papers since (Springel 2005, GADGET-2
fig. 11; Wadsley et al. 2017) plot their 3D profiles at t = 0.8 against that run.  Its data are
not published in machine-readable form, so treesph computes its own: a staggered-mesh Lagrangian
scheme (velocities on shell boundaries, density and energy in shells; von Neumann & Richtmyer
1950 quadratic viscosity plus a linear term, as in Bowers & Wilson 1991 ch. 4), kick-drift-kick in
time with the internal energy updated by a time-centred p dV (implicit in the new pressure for an
ideal gas), so that total energy is conserved to the time-step error.  Gravity is exact for
spherical shells: g = -G m(<r) / r^2.

Initial state (Evrard 1988): total mass M, radius R, rho = M / (2 pi R^2 r) (so m(<r) = M r^2 /
R^2), at rest, specific internal energy u = 0.05 G M / R, gamma = 5/3.  Shells are equally wide in
radius, so the centre (where the bounce happens) gets the smallest masses.
"""
import numpy as np


def evrard_density(r, mass=1.0, radius=1.0):
    """Evrard's initial density, M / (2 pi R^2 r) inside R."""
    return np.where(r < radius, mass / (2.0 * np.pi * radius ** 2 * np.maximum(r, 1e-300)), 0.0)


class EvrardReference:
    """The 1D solution: `run(times)` returns the shells' state at each requested time and the
    energies on the way.  `n_shells` = 2000 converges the profiles at t = 0.8 to well under the
    3D runs' noise (compare with 1000: `analysis/evrard.py --reference-check`)."""

    def __init__(self, n_shells=2000, gamma=5.0 / 3.0, u0=0.05, G=1.0, mass=1.0, radius=1.0, courant=0.25,
                 q_quadratic=2.0, q_linear=0.25):
        if n_shells < 10:
            raise ValueError(f"n_shells = {n_shells}: need at least 10 shells")
        self.gamma, self.G, self.courant = gamma, G, courant
        self.q_quadratic, self.q_linear = q_quadratic, q_linear
        self.edges = np.linspace(0.0, radius, n_shells + 1)              # shell boundaries r_i
        enclosed = mass * (self.edges / radius) ** 2
        self.dm = np.diff(enclosed)                                       # shell masses
        self.m_edge = enclosed[1:]                                        # mass inside each outer boundary
        # a boundary's mass: half of each shell beside it (the outermost has one)
        self.m_node = 0.5 * (self.dm + np.append(self.dm[1:], 0.0))
        self.v = np.zeros(n_shells)                                       # velocity of boundaries 1..N
        self.u = np.full(n_shells, u0 * G * mass / radius)
        self.rho = self._density(self.edges)
        self.q = np.zeros(n_shells)
        self.time = 0.0
        self.acc = self._acceleration()

    def _density(self, edges):
        return self.dm / (4.0 * np.pi / 3.0 * np.diff(edges ** 3))

    def pressure(self):
        return (self.gamma - 1.0) * self.rho * self.u

    def _acceleration(self):
        r = self.edges[1:]
        stress = self.pressure() + self.q
        # the pressure jump across boundary i (vacuum outside the last shell)
        jump = np.append(stress[1:], 0.0) - stress
        return -4.0 * np.pi * r ** 2 * jump / self.m_node - self.G * self.m_edge / r ** 2

    def _timestep(self):
        width = np.diff(self.edges)
        sound = np.sqrt(self.gamma * (self.gamma - 1.0) * self.u)
        dv = np.abs(np.diff(np.concatenate([[0.0], self.v])))
        courant = np.min(width / (sound + 2.0 * self.q_quadratic * dv + 1e-300))
        # free fall of the innermost boundary across its own shell
        fall = np.sqrt(width[0] / max(abs(self.acc[0]), 1e-300))
        return self.courant * min(courant, fall)

    def step(self, dt):
        gm1 = self.gamma - 1.0
        v_half = self.v + 0.5 * dt * self.acc
        edges = self.edges.copy()
        edges[1:] += dt * v_half
        if np.any(np.diff(edges) <= 0.0):
            raise RuntimeError(f"t = {self.time:.5g}: a shell turned inside out (dt = {dt:.3g} too long)")
        rho_new = self._density(edges)
        rho_mid = 0.5 * (self.rho + rho_new)
        dv = np.diff(np.concatenate([[0.0], v_half]))
        sound = np.sqrt(self.gamma * gm1 * self.u)
        compressing = dv < 0.0
        # von Neumann-Richtmyer quadratic term plus a linear one, in compression only
        q_old = self.q
        self.q = np.where(compressing, rho_mid * (self.q_quadratic * dv ** 2 + self.q_linear * sound * np.abs(dv)),
                          0.0)
        dvol = 1.0 / rho_new - 1.0 / self.rho
        # du = -(P + q)_mid dV, both stresses averaged over the step's ends as the two half kicks
        # apply them (so heating matches the work done); P_new = (gamma - 1) rho_new u_new
        stress = 0.5 * (self.pressure() + q_old + self.q)
        self.u = (self.u - stress * dvol) / (1.0 + 0.5 * gm1 * rho_new * dvol)
        self.rho, self.edges = rho_new, edges
        self.acc = self._acceleration()
        self.v = v_half + 0.5 * dt * self.acc
        self.time += dt

    def energies(self):
        """(kinetic, thermal, potential) of the shells: the kinetic energy of each boundary's mass
        and the potential whose gradient is the scheme's gravity, -G sum m(<r_i) m_i / r_i over the
        boundaries (so the scheme conserves their sum to its time-step error)."""
        kinetic = 0.5 * np.sum(self.m_node * self.v ** 2)
        thermal = np.sum(self.dm * self.u)
        potential = -self.G * np.sum(self.m_edge * self.m_node / self.edges[1:])
        return kinetic, thermal, potential

    def profiles(self):
        """Per shell: mid-shell radius, density, velocity (mean of its boundaries), pressure,
        entropy P / rho^gamma."""
        r_mid = 0.5 * (self.edges[1:] + self.edges[:-1])
        v_mid = 0.5 * (self.v + np.concatenate([[0.0], self.v[:-1]]))
        pressure = self.pressure()
        return {"r": r_mid, "rho": self.rho.copy(), "v": v_mid, "P": pressure,
                "entropy": pressure / self.rho ** self.gamma}

    def run(self, times, energy_interval=0.01):
        """Advance through the sorted `times`; returns ({time: profiles}, energy history as an
        array of rows (t, kinetic, thermal, potential))."""
        snapshots, history = {}, [(self.time, *self.energies())]
        next_energy = self.time + energy_interval
        for target in sorted(times):
            while self.time < target - 1e-12:
                dt = min(self._timestep(), target - self.time, max(next_energy - self.time, 1e-12))
                self.step(dt)
                if self.time >= next_energy - 1e-12:
                    history.append((self.time, *self.energies()))
                    next_energy += energy_interval
            snapshots[target] = self.profiles()
        return snapshots, np.asarray(history)
